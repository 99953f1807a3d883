// Farm coordinator benchmark: job dispatch rate and result ingestion rate (store rows/s) with many
// workers.
//
// Every measurement starts a real coordinator (`gpsfarm coordinator`) on a fresh store in a
// temporary directory, connects W simulated workers to it and submits a synthetic sweep with
// `gpsfarm submit`. The workers live in this process: one DEALER socket with one slot each, all
// driven by one zmq::poll loop, speaking proto/farm.proto as worker/farm_worker does (Hello ->
// Welcome; Heartbeat every heartbeat_ms; on Assign the job's iterations as Results, at most 16 per
// message; Finished once every iteration is acked; free again on the Ack of Finished). They do no
// training: an iteration is a realistic IterationResult (M=4 conditions x N=5 samples, 8 held-out
// conditions, distance curves of 80 steps, 9 phases) sent the moment the job is assigned, so the
// coordinator and its store are the only thing measured. Wall time runs from the first Assign to
// the last acknowledged Finished.
//   dispatch:  many 1-iteration jobs   -> jobs/s the coordinator hands out and closes
//   ingestion: fewer 50-iteration jobs -> iterations/s and rows/s it stores
// each with W = 1, 8 and 32 workers. Afterwards the store is opened read-only and its rows are
// counted; a count that differs from what the workers sent is an error (exit status 1), so the
// benchmark doubles as a consistency check.
//
// With --dashboard every measurement is made twice, without and with the coordinator serving the
// web dashboard (--http) while a thread of this process polls it every second as an open page does
// (live, sweeps, matrix and the three figures of the sweep's figure group, running jobs included):
// the ingestion rate a dashboard costs. --repeat N repeats every measurement.
//
// Run (Release build, GPS_BUILD_BENCHMARKS=ON):
//   ./build/tests/bench/farm_bench [--gpsfarm PATH] [--workers 1,8,32] [--dashboard] [--help]
// Extra columns: CPU seconds of the coordinator process and of this process in the timed window
// (coordinator CPU well below wall time means it waits, e.g. on fsync: the store commits with
// synchronous=FULL).

#include <unistd.h>

#include <httplib.h>
#include <CLI/CLI.hpp>
#include <zmq.hpp>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <fstream>
#include <optional>
#include <random>
#include <set>
#include <sstream>
#include <stdexcept>
#include <string>
#include <thread>
#include <tuple>
#include <vector>

#include "farm_bench_support.h"
#include "gps/farm/poll.h"
#include "gps/farm/wire.h"
#include "proto/farm.pb.h"

#ifndef GPS_GPSFARM_BINARY
#define GPS_GPSFARM_BINARY "gpsfarm"
#endif

namespace {

namespace farm = gps::farm;
using namespace gps::bench;  // NOLINT: the benchmarks' shared helpers

// An open dashboard page, simulated: every `period` the requests the page makes while a sweep runs
// (whether anything changed, then the sweep list, the matrix and the open figure group's three
// figures with running jobs included). Counts the polls and keeps each poll's duration.
class DashboardPoller {
 public:
  DashboardPoller(const std::string& url, milliseconds period) : period_(period) {
    const std::size_t colon = url.rfind(':');
    const int port = std::stoi(url.substr(colon + 1));
    thread_ = std::thread([this, port] { Poll(port); });
  }
  ~DashboardPoller() {
    stop_.store(true);
    if (thread_.joinable()) thread_.join();
  }
  DashboardPoller(const DashboardPoller&) = delete;
  DashboardPoller& operator=(const DashboardPoller&) = delete;

  // Stops polling; the polls made and the median seconds one took.
  std::pair<int, double> Finish() {
    stop_.store(true);
    if (thread_.joinable()) thread_.join();
    if (failures_.load() > 0) {
      throw std::runtime_error(std::to_string(failures_.load()) + " dashboard requests failed");
    }
    std::vector<double> sorted = seconds_;
    std::sort(sorted.begin(), sorted.end());
    return {static_cast<int>(sorted.size()), sorted.empty() ? 0.0 : sorted[sorted.size() / 2]};
  }

 private:
  void Poll(int port) {
    httplib::Client client("127.0.0.1", port);
    client.set_read_timeout(30, 0);
    const char* paths[] = {"/api/live",
                           "/api/sweeps",
                           "/api/matrix?sweep=bench",
                           "/api/figure.svg?sweep=bench&group=g&kind=cost&runs=all",
                           "/api/figure.svg?sweep=bench&group=g&kind=unstable&runs=all",
                           "/api/figure.svg?sweep=bench&group=g&kind=distance&runs=all"};
    // The page is opened once the sweep is in the store (submitted just before).
    while (!stop_.load()) {
      const httplib::Result r = client.Get("/api/matrix?sweep=bench");
      if (r && r->status == 200) break;
      std::this_thread::sleep_for(milliseconds(10));
    }
    Clock::time_point next = Clock::now();
    while (!stop_.load()) {
      const Clock::time_point start = Clock::now();
      for (const char* path : paths) {
        const httplib::Result r = client.Get(path);
        if (!r || r->status != 200) {
          failures_.fetch_add(1);
          std::fprintf(
              stderr, "farm_bench: dashboard %s: %s\n", path,
              r ? std::to_string(r->status).c_str() : httplib::to_string(r.error()).c_str());
        }
      }
      seconds_.push_back(Seconds(Clock::now() - start));
      next += period_;
      while (!stop_.load() && Clock::now() < next) std::this_thread::sleep_for(milliseconds(10));
    }
  }

  milliseconds period_;
  std::atomic<bool> stop_{false};
  std::atomic<int> failures_{0};
  std::vector<double> seconds_;  // written by the poll thread only, read after join
  std::thread thread_;
};

// ---- the synthetic sweep and its results --------------------------------------------------------

// The shape of one iteration: the defaults of proto/experiment.proto.
const IterationShape kShape;
// Iterations per Results message, as the real worker sends them (worker.cc).
constexpr int kIterationsPerMessage = 16;

std::int64_t RowsPerIterationTotal() {
  std::int64_t rows = 0;
  for (std::int64_t n : RowsPerIteration(kShape)) rows += n;
  return rows;
}

// The most seeds (at most 10) that divide `jobs` evenly; the rest are experiments.
int SeedsFor(int jobs) {
  for (int seeds = std::min(jobs, 10); seeds > 1; --seeds) {
    if (jobs % seeds == 0) return seeds;
  }
  return 1;
}

// A sweep of exactly `jobs` jobs of `iterations` iterations (format: sweeps/README.md). Each
// experiment differs in policy.iterations, so all resolved configurations (and job ids) differ.
// One figure group of the first (up to) six experiments, as the thesis's largest: what an open
// dashboard draws.
std::string SweepText(int jobs, int iterations) {
  const int seeds = SeedsFor(jobs);
  std::string text = "name: bench\nseeds: " + std::to_string(seeds) +
                     "\ndefaults:\n  iterations: " + std::to_string(iterations) +
                     "\nexperiments:\n";
  std::string group;
  for (int e = 0; e < jobs / seeds; ++e) {
    text += "  E" + std::to_string(e) + ":\n    set: {policy.iterations: " + std::to_string(e + 1) +
            "}\n";
    if (e < 6) group += (e ? ", E" : "E") + std::to_string(e);
  }
  text += "figures:\n  g:\n    kind: [cost, unstable, distance]\n    experiments: [" + group +
          "]\n    iterations: [1, " + std::to_string(iterations) + "]\n";
  return text;
}

// ---- the simulated workers ----------------------------------------------------------------------

// The attempt a simulated worker runs.
struct Job {
  std::string id;
  int attempt = 0;
  int iterations = 0;
  std::set<int> unacked;  // iterations sent but not yet acknowledged
  bool finished_sent = false;
};

// One simulated worker: a DEALER socket and one slot.
struct Worker {
  Worker(zmq::context_t& context, std::string worker_name)
      : name(std::move(worker_name)), socket(context, zmq::socket_type::dealer) {}

  std::string name;
  zmq::socket_t socket;
  bool welcomed = false;
  Clock::time_point last_heartbeat;
  std::optional<Job> job;
};

// W workers driven by one poll loop. Anything a correct coordinator would not send (a Cancel, an
// Error, an Assign to a busy worker, an Ack of an unknown job) ends the run with an exception.
class SimulatedFarm {
 public:
  SimulatedFarm(const std::string& endpoint, int workers, int iterations_per_job)
      : iterations_per_job_(iterations_per_job) {
    std::mt19937 rng(20240601);
    template_ = SyntheticIteration(rng, kShape);
    char host[256] = {};
    gethostname(host, sizeof host - 1);
    workers_.reserve(static_cast<std::size_t>(workers));
    for (int w = 0; w < workers; ++w) {
      Worker& worker = workers_.emplace_back(context_, "bench-" + std::to_string(w));
      worker.socket.set(zmq::sockopt::linger, 0);
      worker.socket.connect(endpoint);
      items_.push_back({worker.socket.handle(), 0, ZMQ_POLLIN, 0});
      farm::Envelope e;
      farm::Hello* hello = e.mutable_hello();
      hello->set_worker(worker.name);
      hello->set_host(host);
      hello->set_slots(1);
      hello->set_software_version("farm_bench");
      Send(worker, std::move(e));
    }
  }

  // Polls until every worker has its Welcome.
  void WaitUntilWelcomed(milliseconds timeout) {
    const Clock::time_point deadline = Clock::now() + timeout;
    auto welcomed = [this] {
      return std::all_of(workers_.begin(), workers_.end(),
                         [](const Worker& w) { return w.welcomed; });
    };
    while (!welcomed()) {
      ThrowIfInterrupted();
      if (Clock::now() > deadline) throw std::runtime_error("not every worker was welcomed");
      PollOnce(milliseconds(20));
    }
  }

  // One poll of every socket (at most `timeout`), the messages that arrived, and due heartbeats.
  void PollOnce(milliseconds timeout) {
    gps::farm::PollIgnoringSignals(items_, timeout);
    for (std::size_t w = 0; w < workers_.size(); ++w) {
      if (items_[w].revents & ZMQ_POLLIN) Drain(workers_[w]);
    }
    SendDueHeartbeats();
  }

  int finished_jobs() const { return finished_jobs_; }
  std::int64_t iterations_sent() const { return iterations_sent_; }
  const std::optional<Clock::time_point>& first_assign() const { return first_assign_; }
  const std::optional<Clock::time_point>& last_finished() const { return last_finished_; }

 private:
  void Send(Worker& worker, farm::Envelope envelope) {
    const std::string bytes = gps::farm::Encode(std::move(envelope));
    if (!worker.socket.send(zmq::buffer(bytes), zmq::send_flags::dontwait)) {
      throw std::runtime_error(worker.name + ": send would block (the coordinator does not read)");
    }
  }

  void Drain(Worker& worker) {
    zmq::message_t message;
    while (worker.socket.recv(message, zmq::recv_flags::dontwait)) {
      farm::Envelope envelope;
      const gps::farm::DecodeResult decoded =
          gps::farm::Decode(message.data(), message.size(), &envelope);
      if (!decoded.ok) throw std::runtime_error(worker.name + ": " + decoded.message);
      Handle(worker, envelope);
    }
  }

  void Handle(Worker& worker, const farm::Envelope& envelope) {
    switch (envelope.body_case()) {
      case farm::Envelope::kWelcome:
        worker.welcomed = true;
        worker.last_heartbeat = Clock::now();
        heartbeat_period_ = milliseconds(envelope.welcome().heartbeat_ms());
        return;
      case farm::Envelope::kHeartbeatAck: return;
      case farm::Envelope::kAssign: return OnAssign(worker, envelope.assign());
      case farm::Envelope::kAck: return OnAck(worker, envelope.ack());
      case farm::Envelope::kCancel:
        throw std::runtime_error(worker.name + ": job " + envelope.cancel().job_id() +
                                 " cancelled: " + envelope.cancel().reason());
      case farm::Envelope::kError:
        throw std::runtime_error(worker.name +
                                 ": coordinator error: " + envelope.error().message());
      default:
        throw std::runtime_error(worker.name + ": unexpected message " +
                                 gps::farm::BodyName(envelope));
    }
  }

  // Streams every iteration of the job at once, in Results of at most kIterationsPerMessage.
  void OnAssign(Worker& worker, const farm::Assign& assign) {
    if (!first_assign_) first_assign_ = Clock::now();
    if (worker.job) throw std::runtime_error(worker.name + ": assigned a job while busy");
    const int iterations = assign.config().iterations();
    if (iterations != iterations_per_job_) {
      throw std::runtime_error(worker.name + ": job " + assign.job_id() + " has " +
                               std::to_string(iterations) + " iterations, the sweep " +
                               std::to_string(iterations_per_job_));
    }
    Job& job = worker.job.emplace(Job{assign.job_id(), assign.attempt(), iterations, {}, false});
    for (int first = 1; first <= iterations; first += kIterationsPerMessage) {
      farm::Envelope e;
      farm::Results* results = e.mutable_results();
      results->set_job_id(job.id);
      results->set_attempt(job.attempt);
      for (int i = first; i < first + kIterationsPerMessage && i <= iterations; ++i) {
        farm::IterationResult* r = results->add_iterations();
        *r = template_;
        r->set_iteration(i);
        job.unacked.insert(i);
      }
      Send(worker, std::move(e));
    }
    iterations_sent_ += iterations;
  }

  // Results acked: Finished once nothing is unacked. Finished acked: the slot is free.
  void OnAck(Worker& worker, const farm::Ack& ack) {
    if (!worker.job || worker.job->id != ack.job_id() || worker.job->attempt != ack.attempt()) {
      throw std::runtime_error(worker.name + ": ack of a job it does not run: " + ack.job_id());
    }
    Job& job = *worker.job;
    if (ack.closed()) {
      if (!ack.finished()) throw std::runtime_error(worker.name + ": job closed unfinished");
      worker.job.reset();
      ++finished_jobs_;
      last_finished_ = Clock::now();
      return;
    }
    for (int iteration : ack.iterations()) job.unacked.erase(iteration);
    if (job.unacked.empty() && !job.finished_sent) {
      farm::Envelope e;
      e.mutable_finished()->set_job_id(job.id);
      e.mutable_finished()->set_attempt(job.attempt);
      e.mutable_finished()->set_iterations(job.iterations);
      Send(worker, std::move(e));
      job.finished_sent = true;
    }
  }

  // As the real worker: free slots, and the progress of the running job (all iterations done).
  void SendDueHeartbeats() {
    const Clock::time_point now = Clock::now();
    for (Worker& worker : workers_) {
      if (!worker.welcomed || now - worker.last_heartbeat < heartbeat_period_) continue;
      worker.last_heartbeat = now;
      farm::Envelope e;
      farm::Heartbeat* heartbeat = e.mutable_heartbeat();
      heartbeat->set_free_slots(worker.job ? 0 : 1);
      if (worker.job) {
        farm::JobProgress* progress = heartbeat->add_progress();
        progress->set_job_id(worker.job->id);
        progress->set_attempt(worker.job->attempt);
        progress->set_iteration(worker.job->iterations);
      }
      Send(worker, std::move(e));
    }
  }

  int iterations_per_job_;
  farm::IterationResult template_;
  zmq::context_t context_{1};  // before the sockets: destroyed after them
  std::vector<Worker> workers_;
  std::vector<zmq::pollitem_t> items_;  // items_[w] polls workers_[w]
  milliseconds heartbeat_period_{1'000};
  int finished_jobs_ = 0;
  std::int64_t iterations_sent_ = 0;
  std::optional<Clock::time_point> first_assign_;
  std::optional<Clock::time_point> last_finished_;
};

// ---- the store ---------------------------------------------------------------------------------

// Checks that the store holds exactly what the workers sent; returns the result rows it holds.
std::int64_t CheckStore(const fs::path& db, int jobs, std::int64_t iterations) {
  StoreReader store(db);
  std::string errors;
  const std::int64_t done = store.Count("jobs", "state = 'done'");
  if (done != jobs) {
    errors += "\n  jobs done: " + std::to_string(done) + ", expected " + std::to_string(jobs);
  }
  std::int64_t rows = 0;
  const std::vector<std::int64_t> per_iteration = RowsPerIteration(kShape);
  for (std::size_t t = 0; t < per_iteration.size(); ++t) {
    const std::int64_t count = store.Count(kResultTables[t]);
    const std::int64_t expected = iterations * per_iteration[t];
    if (count != expected) {
      errors += "\n  " + std::string(kResultTables[t]) + ": " + std::to_string(count) +
                " rows, expected " + std::to_string(expected);
    }
    rows += count;
  }
  if (!errors.empty()) throw std::runtime_error("the store does not hold what was sent:" + errors);
  return rows;
}

// ---- measurements -------------------------------------------------------------------------------

struct Options {
  std::string gpsfarm = GPS_GPSFARM_BINARY;
  std::vector<int> workers = {1, 8, 32};
  int dispatch_jobs = 400;
  int dispatch_iterations = 1;
  int ingest_jobs = 40;
  int ingest_iterations = 50;
  std::string tmpdir = fs::temp_directory_path().string();
  int timeout_s = 60;
  bool keep = false;
  bool dashboard = false;  // each measurement also with a polled dashboard
  int repeat = 1;
};

struct Scenario {
  const char* name;
  int jobs;
  int iterations;
};

struct Measurement {
  double wall_s = 0;
  std::int64_t rows = 0;
  double coordinator_cpu_s = 0;
  double bench_cpu_s = 0;
  int dashboard_polls = -1;       // -1: no dashboard
  double dashboard_poll_s = 0.0;  // median duration of one poll (six requests)
};

// Runs the farm until every job of the sweep is finished; `submit` is the `gpsfarm submit` child.
Measurement RunFarm(const Options& options, const Scenario& scenario, Coordinator& coordinator,
                    SimulatedFarm& farm, ChildProcess& submit) {
  Measurement m;
  std::optional<double> coordinator_cpu_start, bench_cpu_start;
  int finished = 0;
  Clock::time_point stall_deadline = Clock::now() + std::chrono::seconds(options.timeout_s);
  while (farm.finished_jobs() < scenario.jobs) {
    ThrowIfInterrupted();
    farm.PollOnce(milliseconds(20));
    if (farm.first_assign() && !coordinator_cpu_start) {
      coordinator_cpu_start = coordinator.CpuSeconds();
      bench_cpu_start = ProcessCpuSeconds();
    }
    if (const auto status = submit.Poll(); status && *status != 0) {
      throw std::runtime_error("gpsfarm submit exited with status " + std::to_string(*status));
    }
    if (farm.finished_jobs() != finished) {
      finished = farm.finished_jobs();
      stall_deadline = Clock::now() + std::chrono::seconds(options.timeout_s);
    } else if (Clock::now() > stall_deadline) {
      throw std::runtime_error("no job finished for " + std::to_string(options.timeout_s) + " s (" +
                               std::to_string(finished) + " of " + std::to_string(scenario.jobs) +
                               " done)");
    }
  }
  m.coordinator_cpu_s = coordinator.CpuSeconds() - coordinator_cpu_start.value_or(0.0);
  m.bench_cpu_s = ProcessCpuSeconds() - bench_cpu_start.value_or(0.0);
  m.wall_s = Seconds(*farm.last_finished() - *farm.first_assign());
  if (const auto status = submit.Wait(milliseconds(10'000)); status != 0) {
    throw std::runtime_error("gpsfarm submit did not exit with status 0");
  }
  return m;
}

// One measurement: a fresh coordinator and store, `workers` simulated workers, one sweep; with
// `dashboard` the coordinator serves it and a page polls it every second.
Measurement MeasureOnce(const Options& options, const Scenario& scenario, int workers,
                        bool dashboard = false) {
  TempDir dir(options.tmpdir, options.keep);
  Coordinator coordinator(options.gpsfarm, dir.path(), dashboard);
  try {
    SimulatedFarm farm(coordinator.endpoint(), workers, scenario.iterations);
    farm.WaitUntilWelcomed(milliseconds(10'000));
    const fs::path sweep = dir.path() / "bench.yaml";
    std::ofstream(sweep) << SweepText(scenario.jobs, scenario.iterations);
    ChildProcess submit(
        {options.gpsfarm, "submit", sweep.string(), "--coordinator", coordinator.endpoint()},
        dir.path() / "submit.log");
    std::optional<DashboardPoller> poller;
    if (dashboard) poller.emplace(coordinator.dashboard_url(), milliseconds(1'000));
    Measurement m = RunFarm(options, scenario, coordinator, farm, submit);
    if (poller) std::tie(m.dashboard_polls, m.dashboard_poll_s) = poller->Finish();
    if (farm.iterations_sent() != std::int64_t{scenario.jobs} * scenario.iterations) {
      throw std::runtime_error("the workers ran " + std::to_string(farm.iterations_sent()) +
                               " iterations, the sweep has " +
                               std::to_string(std::int64_t{scenario.jobs} * scenario.iterations));
    }
    m.rows = CheckStore(coordinator.db(), scenario.jobs, farm.iterations_sent());
    coordinator.Stop();
    return m;
  } catch (const std::exception& e) {
    throw std::runtime_error(std::string(e.what()) + "\ncoordinator log (last lines):\n" +
                             coordinator.LogTail());
  }
}

void PrintHeader(bool dashboard) {
  std::printf("%-10s %7s %6s %8s %8s %10s %10s %11s %11s %11s", "scenario", "workers", "jobs",
              "iter/job", "wall_s", "jobs/s", "iter/s", "rows/s", "coord_cpu_s", "bench_cpu_s");
  if (dashboard) std::printf(" %9s %6s %7s", "dashboard", "polls", "poll_ms");
  std::printf("\n");
}

void PrintRow(const Scenario& s, int workers, const Measurement& m) {
  const double iterations = static_cast<double>(s.jobs) * s.iterations;
  std::printf("%-10s %7d %6d %8d %8.2f %10.1f %10.1f %11.0f %11.2f %11.2f", s.name, workers, s.jobs,
              s.iterations, m.wall_s, s.jobs / m.wall_s, iterations / m.wall_s,
              static_cast<double>(m.rows) / m.wall_s, m.coordinator_cpu_s, m.bench_cpu_s);
  if (m.dashboard_polls >= 0) {
    std::printf(" %9s %6d %7.1f", "polled", m.dashboard_polls, 1000.0 * m.dashboard_poll_s);
  }
  std::printf("\n");
  std::fflush(stdout);
}

}  // namespace

int main(int argc, char** argv) {
  Options options;
  CLI::App app{"Coordinator dispatch and ingestion rates with simulated workers (prints a table)"};
  app.add_option("--gpsfarm", options.gpsfarm, "The gpsfarm binary")->capture_default_str();
  app.add_option("--workers", options.workers, "Simulated worker counts, one run each")
      ->delimiter(',')
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  app.add_option("--dispatch-jobs", options.dispatch_jobs, "Jobs of the dispatch scenario")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  app.add_option("--dispatch-iterations", options.dispatch_iterations,
                 "Iterations per job of the dispatch scenario")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  app.add_option("--ingest-jobs", options.ingest_jobs, "Jobs of the ingestion scenario")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  app.add_option("--ingest-iterations", options.ingest_iterations,
                 "Iterations per job of the ingestion scenario")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  app.add_option("--tmpdir", options.tmpdir, "Where the stores and logs go (local disk)")
      ->capture_default_str();
  app.add_option("--timeout-s", options.timeout_s, "Give up when no job finishes for this long")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  app.add_flag("--keep", options.keep, "Keep each run's directory (store, coordinator log)");
  app.add_flag("--dashboard", options.dashboard,
               "Measure each scenario also with the coordinator's dashboard polled every second");
  app.add_option("--repeat", options.repeat, "Measure each row this many times")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  CLI11_PARSE(app, argc, argv);
  if (access(options.gpsfarm.c_str(), X_OK) != 0) {
    std::fprintf(stderr, "farm_bench: %s is not an executable (give --gpsfarm PATH)\n",
                 options.gpsfarm.c_str());
    return 1;
  }

  InstallInterruptHandlers();
  const Scenario scenarios[] = {{"dispatch", options.dispatch_jobs, options.dispatch_iterations},
                                {"ingestion", options.ingest_jobs, options.ingest_iterations}};
  std::printf("farm_bench: coordinator %s, stores in %s; %lld store rows per iteration\n",
              options.gpsfarm.c_str(), options.tmpdir.c_str(),
              static_cast<long long>(RowsPerIterationTotal()));
  PrintHeader(options.dashboard);
  try {
    for (const Scenario& scenario : scenarios) {
      for (int workers : options.workers) {
        // Alternating without and with a dashboard, so that a drift of the machine's load
        // affects both alike.
        for (int r = 0; r < options.repeat; ++r) {
          PrintRow(scenario, workers, MeasureOnce(options, scenario, workers));
          if (options.dashboard) {
            PrintRow(scenario, workers, MeasureOnce(options, scenario, workers, true));
          }
        }
      }
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "farm_bench: error: %s\n", e.what());
    return 1;
  }
  return 0;
}
