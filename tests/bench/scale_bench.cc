// How far one coordinator goes: up to a thousand simulated workers, at the thesis's pace, against
// one real `gpsfarm coordinator` (docs/farm-guide.md, "How far one coordinator goes").
//
// Every measurement starts a real coordinator on a fresh store in a temporary directory, submits a
// synthetic sweep of thesis-sized jobs with `gpsfarm submit` (K = 50 iterations, M = 4 conditions
// of N = 5 samples, 8 held-out conditions, curves of T = 80 steps: the thesis sweep's shape,
// sweeps/thesis.yaml) with enough jobs that no worker runs dry, and connects W simulated workers.
// The workers are spread over a few threads of this process, one DEALER socket and one slot each,
// and speak proto/farm.proto as worker/farm_worker does: Hello -> Welcome; a Heartbeat every
// heartbeat_ms with the job's progress; one iteration every --iteration-s (jittered +-20 %, seeded)
// divided by --compression, each put in the spool and sent at once (if among the spool's first 8
// messages of 16 iterations), everything unacknowledged sent again after 3 s without an Ack,
// doubling per re-send up to 24 s plus jitter (farm::ResendDelayMs); Finished once
// everything is acknowledged, then the next job; a worker the coordinator forgot says Hello again.
// They do no training, so the coordinator is the only thing measured. The workers join at random
// times over --stagger-s (default: one job's duration), so that their jobs do not end in step.
//
// After --warmup-s (default: the stagger and 5 s), a window of --window-s measures, per worker
// count:
//   coordinator CPU        its user + system seconds (/proc/PID/stat) over the window, as a share
//                          of the simulated work it coordinates: CPU / (W x wall x compression),
//                          and as CPU seconds per hour of worker time (goal: <= 1 %, 36 s/h)
//   status latency         StatusRequests through the client library (gps::client::Request, as
//                          `gpsfarm status` sends them) every --status-period-ms, median / p99 /
//                          max; and --cli-status runs of the real `gpsfarm status` (process start
//                          included) (goal: <= 100 ms at 1,000 workers)
//   ingestion              iterations acknowledged per second (= stored: the Ack follows the
//                          commit) and store rows per second, against the rate produced
//   backlog                iterations produced but not acknowledged, at the window's start and
//                          end and its largest; Ack latency (produced -> acknowledged) median and
//                          p99: a coordinator that keeps up holds the backlog flat
// then the lease-expiry detection: --kill-fraction of the workers (at least one), each running a
// job, fall silent at once (a power loss: no message, the connection left open) and the store is
// watched until every one of their attempts is ended as lost; reported is the silence each took
// (from the worker's last message that renewed the lease to the attempt's ended_ms) against the
// lease. Afterwards the store is opened read-only and checked against what was sent and
// acknowledged; a mismatch is an error (exit status 1).
//
// The machine's load average is printed with every row: on a shared machine, numbers taken under
// load are not the machine's (--nice -10, as root, puts the benchmark and its coordinator ahead of
// the other work). A benchmark, never run by ctest.
//
// Run (Release build, GPS_BUILD_BENCHMARKS=ON):
//   ./build/tests/bench/scale_bench [--workers 10,100,300,1000] [--repeat 3] [--iteration-s 0.5]
//       [--compression 1] [--lease-ms 20000] [--window-s 60] [--nice -10] [--help]
// (the numbers and what they show: docs/farm-guide.md, "How far one coordinator goes")

#include <sys/resource.h>

#include <cerrno>
#include <cstring>

#include <CLI/CLI.hpp>
#include <zmq.hpp>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "farm_bench_support.h"
#include "gps/client/client.h"
#include "gps/farm/poll.h"
#include "gps/farm/wire.h"
#include "proto/farm.pb.h"

#ifndef GPS_GPSFARM_BINARY
#define GPS_GPSFARM_BINARY "gpsfarm"
#endif

namespace {

using namespace gps::bench;  // NOLINT: the benchmark's own helpers
namespace farm = gps::farm;

std::int64_t SystemMs() {
  return std::chrono::duration_cast<milliseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

double Quantile(std::vector<double> v, double q) {
  if (v.empty()) return std::nan("");
  std::sort(v.begin(), v.end());
  const double pos = q * static_cast<double>(v.size() - 1);
  const auto lo = static_cast<std::size_t>(std::floor(pos));
  const std::size_t hi = std::min(lo + 1, v.size() - 1);
  return v[lo] + (pos - static_cast<double>(lo)) * (v[hi] - v[lo]);
}

double LoadAverage1() {
  double load = std::nan("");
  if (std::FILE* f = std::fopen("/proc/loadavg", "r")) {
    if (std::fscanf(f, "%lf", &load) != 1) load = std::nan("");
    std::fclose(f);
  }
  return load;
}

struct Options {
  std::string gpsfarm = GPS_GPSFARM_BINARY;
  std::vector<int> workers = {10, 100, 300, 1000};
  int repeat = 1;
  double iteration_s = 0.5;
  double compression = 1.0;
  IterationShape shape;
  int iterations = 50;
  int threads = 2;
  double stagger_s = -1;  // workers join over this long; < 0: one job's duration
  double warmup_s = -1;   // < 0: the stagger and 5 s more
  double window_s = 60;
  std::int64_t lease_ms = 20'000;
  std::int64_t heartbeat_ms = 1'000;
  double kill_fraction = 0.05;
  int status_period_ms = 500;
  int cli_status = 5;
  std::string tmpdir = fs::temp_directory_path().string();
  bool keep = false;
  int nice = 0;
  std::vector<std::string> coordinator_args;
};

// ---- the simulated workers ----------------------------------------------------------------------

// As worker/farm_worker/src/worker.cc.
constexpr int kMaxIterationsPerMessage = 16;
constexpr int kMaxUnackedMessages = 8;
constexpr std::size_t kWindowIterations = kMaxUnackedMessages * kMaxIterationsPerMessage;
constexpr milliseconds kResend{3'000};
constexpr int kMaxResendFactor = 8;
constexpr milliseconds kTick{5};  // the simulation's time step

struct SimJob {
  std::string id;
  int attempt = 0;
  int iterations = 0;
  int done = 0;                                       // iterations produced
  Clock::time_point next_at;                          // when the next iteration is produced
  std::map<int, Clock::time_point> spool;             // unacknowledged: iteration -> produced at
  int sent_through = 0;                               // highest iteration sent
  Clock::time_point last_sent = Clock::time_point{};  // epoch: send now
  milliseconds resend_wait{0};                        // farm::ResendDelayMs after the last send
  int resends = 0;           // re-sends without an acknowledgement since the last one
  bool new_results = false;  // produced in the window, not sent yet
};

struct SimWorker {
  SimWorker(zmq::context_t& context, std::string worker_name, unsigned seed)
      : name(std::move(worker_name)), socket(context, zmq::socket_type::dealer), rng(seed) {}
  std::string name;
  zmq::socket_t socket;
  std::mt19937 rng;
  Clock::time_point hello_at;  // when it joins
  bool hello_sent = false;
  bool hello_pending = false;  // a Hello after an "unknown worker" error, until its Welcome
  bool welcomed = false;
  bool dead = false;
  Clock::time_point last_heartbeat;
  std::int64_t last_renewal_ms = 0;  // system clock: last Heartbeat with progress or Results
  std::optional<SimJob> job;
};

// Totals of every group, read by the main thread while the groups run.
struct Counters {
  std::atomic<std::int64_t> produced{0};       // iterations produced
  std::atomic<std::int64_t> sent_distinct{0};  // iterations sent at least once
  std::atomic<std::int64_t> acked{0};          // iterations acknowledged (first time)
  std::atomic<std::int64_t> unacked{0};        // in spools now (live workers)
  std::atomic<std::int64_t> results_messages{0};
  std::atomic<std::int64_t> resent_iterations{0};
  std::atomic<std::int64_t> jobs_finished{0};
  std::atomic<std::int64_t> cancels{0};
  std::atomic<std::int64_t> errors{0};
  std::atomic<std::int64_t> welcomed{0};
};

// A silenced worker's job: what the coordinator must take away after one lease.
struct Silenced {
  std::string job_id;
  int attempt = 0;
  std::int64_t last_renewal_ms = 0;
};

// Workers driven by one thread: every tick, the messages that arrived, the iterations due, the
// sends due and the heartbeats due.
class WorkerGroup {
 public:
  WorkerGroup(const Options& options, const std::string& endpoint, int first, int count,
              Counters& counters)
      : options_(options), counters_(counters) {
    std::mt19937 rng(20240601);
    farm::IterationResult iteration = SyntheticIteration(rng, options.shape);
    iteration.set_iteration(1);
    template_ = iteration;
    context_.set(zmq::ctxopt::max_sockets, count + 16);
    workers_.reserve(static_cast<std::size_t>(count));
    for (int w = first; w < first + count; ++w) {
      workers_.emplace_back(context_, "sim-" + std::to_string(w), 1000u + static_cast<unsigned>(w));
    }
    endpoint_ = endpoint;
    thread_ = std::thread([this] { Run(); });
  }
  ~WorkerGroup() { Stop(); }
  WorkerGroup(const WorkerGroup&) = delete;
  WorkerGroup& operator=(const WorkerGroup&) = delete;

  void Stop() {
    stop_.store(true);
    if (thread_.joinable()) thread_.join();
  }
  std::string failure() {
    std::lock_guard lock(mutex_);
    return failure_;
  }
  void StartRecording() {
    std::lock_guard lock(mutex_);
    ack_latency_s_.clear();
    recording_.store(true);
  }
  std::vector<double> StopRecording() {
    std::lock_guard lock(mutex_);
    recording_.store(false);
    return std::move(ack_latency_s_);
  }
  // Silences `count` workers that run a job (spread over the group); returns their jobs.
  std::vector<Silenced> Silence(int count) {
    {
      std::lock_guard lock(mutex_);
      silence_request_ = count;
      silenced_.clear();
    }
    while (true) {
      {
        std::lock_guard lock(mutex_);
        if (silence_request_ == 0) return silenced_;
        if (!failure_.empty()) return {};
      }
      std::this_thread::sleep_for(milliseconds(1));
    }
  }
  std::int64_t silenced_unacked() const { return silenced_unacked_.load(); }

 private:
  void Run() {
    try {
      for (SimWorker& w : workers_) {
        w.socket.set(zmq::sockopt::linger, 0);
        w.socket.connect(endpoint_);
        items_.push_back({w.socket.handle(), 0, ZMQ_POLLIN, 0});
      }
      // The workers join at random times over the stagger (a farm's workers do not start in
      // step, and their jobs should not end in step either).
      const Clock::time_point start = Clock::now();
      std::uniform_real_distribution<double> join(0.0, options_.stagger_s);
      for (SimWorker& w : workers_) {
        w.hello_at = start + std::chrono::duration_cast<Clock::duration>(
                                 std::chrono::duration<double>(join(w.rng)));
      }
      Clock::time_point next = Clock::now();
      while (!stop_.load()) {
        farm::PollIgnoringSignals(items_, milliseconds(0));
        for (std::size_t i = 0; i < workers_.size(); ++i) {
          if (!workers_[i].dead && (items_[i].revents & ZMQ_POLLIN)) Drain(workers_[i]);
        }
        const Clock::time_point now = Clock::now();
        for (SimWorker& w : workers_) {
          if (!w.dead) Service(w, now);
        }
        HandleSilenceRequest();
        next += kTick;
        const Clock::time_point after = Clock::now();
        if (next > after) {
          std::this_thread::sleep_until(next);
        } else {
          next = after;  // behind: no catch-up burst
        }
      }
    } catch (const std::exception& e) {
      std::lock_guard lock(mutex_);
      failure_ = e.what();
      silence_request_ = 0;
    }
  }

  void Send(SimWorker& w, const farm::Envelope& e) { SendBytes(w, farm::Encode(e)); }
  void SendHello(SimWorker& w) {
    farm::Envelope e;
    farm::Hello* hello = e.mutable_hello();
    hello->set_worker(w.name);
    hello->set_host("scale-bench");
    hello->set_slots(1);
    hello->set_software_version("scale_bench");
    if (w.job) {  // after a reconnect, as the real worker: the job it still runs
      farm::RunningJob* running = hello->add_running();
      running->set_job_id(w.job->id);
      running->set_attempt(w.job->attempt);
      running->set_iterations_done(w.job->done);
    }
    Send(w, e);
    w.hello_sent = true;
  }
  void SendBytes(SimWorker& w, const std::string& bytes) {
    if (!w.socket.send(zmq::buffer(bytes), zmq::send_flags::dontwait)) {
      throw std::runtime_error(w.name + ": send would block");
    }
  }

  void Drain(SimWorker& w) {
    zmq::message_t message;
    while (w.socket.recv(message, zmq::recv_flags::dontwait)) {
      farm::Envelope envelope;
      const farm::DecodeResult decoded = farm::Decode(message.data(), message.size(), &envelope);
      if (!decoded.ok) throw std::runtime_error(w.name + ": " + decoded.message);
      Handle(w, envelope);
    }
  }

  void Handle(SimWorker& w, const farm::Envelope& e) {
    const Clock::time_point now = Clock::now();
    switch (e.body_case()) {
      case farm::Envelope::kWelcome:
        if (!w.welcomed) counters_.welcomed.fetch_add(1);
        w.welcomed = true;
        w.hello_pending = false;
        w.last_heartbeat = now - milliseconds(w.rng() % 1000);  // spread the heartbeats
        heartbeat_ = milliseconds(e.welcome().heartbeat_ms());
        return;
      case farm::Envelope::kHeartbeatAck: return;
      case farm::Envelope::kAssign: return OnAssign(w, e.assign(), now);
      case farm::Envelope::kAck: return OnAck(w, e.ack(), now);
      case farm::Envelope::kCancel:
        counters_.cancels.fetch_add(1);
        if (w.job && w.job->id == e.cancel().job_id() && w.job->attempt == e.cancel().attempt()) {
          counters_.unacked.fetch_sub(static_cast<std::int64_t>(w.job->spool.size()));
          w.job.reset();
        }
        return;
      case farm::Envelope::kError:
        counters_.errors.fetch_add(1);
        // As the real worker: a coordinator that does not know us (it forgot a silent worker)
        // gets a Hello again; its lease decides whether the job stays ours.
        if (e.error().code() == farm::Error::UNEXPECTED && !w.hello_pending) {
          SendHello(w);
          w.hello_pending = true;
        } else if (e.error().code() != farm::Error::UNEXPECTED) {
          std::fprintf(stderr, "scale_bench: %s: coordinator error: %s\n", w.name.c_str(),
                       e.error().message().c_str());
        }
        return;
      default: throw std::runtime_error(w.name + ": unexpected message " + farm::BodyName(e));
    }
  }

  void OnAssign(SimWorker& w, const farm::Assign& assign, Clock::time_point now) {
    if (w.job) {
      farm::Envelope e;
      e.mutable_hand_back()->set_job_id(assign.job_id());
      e.mutable_hand_back()->set_attempt(assign.attempt());
      e.mutable_hand_back()->set_reason("no free slot");
      Send(w, e);
      return;
    }
    SimJob& job = w.job.emplace();
    job.id = assign.job_id();
    job.attempt = assign.attempt();
    job.iterations = assign.config().iterations();
    job.next_at = now + NextIterationDelay(w);
  }

  Clock::duration NextIterationDelay(SimWorker& w) {
    std::uniform_real_distribution<double> jitter(0.8, 1.2);
    const double s = options_.iteration_s / options_.compression * jitter(w.rng);
    return std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(s));
  }

  void OnAck(SimWorker& w, const farm::Ack& ack, Clock::time_point now) {
    if (!w.job || w.job->id != ack.job_id() || w.job->attempt != ack.attempt()) return;
    SimJob& job = *w.job;
    for (int iteration : ack.iterations()) {
      auto it = job.spool.find(iteration);
      if (it == job.spool.end()) continue;
      job.resends = 0;
      if (recording_.load()) {
        std::lock_guard lock(mutex_);
        ack_latency_s_.push_back(Seconds(now - it->second));
      }
      job.spool.erase(it);
      counters_.acked.fetch_add(1);
      counters_.unacked.fetch_sub(1);
    }
    if (job.spool.empty() || job.spool.begin()->first > job.sent_through) {
      job.last_sent = Clock::time_point{};
    }
    if (ack.closed()) {
      if (ack.finished()) counters_.jobs_finished.fetch_add(1);
      w.job.reset();
    }
  }

  void Service(SimWorker& w, Clock::time_point now) {
    if (!w.hello_sent && now >= w.hello_at) SendHello(w);
    if (!w.welcomed) return;
    if (w.job) {
      SimJob& job = *w.job;
      while (job.done < job.iterations && now >= job.next_at) {
        ++job.done;
        job.spool.emplace(job.done, job.next_at);
        counters_.produced.fetch_add(1);
        counters_.unacked.fetch_add(1);
        if (job.spool.size() <= kWindowIterations) job.new_results = true;
        job.next_at += NextIterationDelay(w);
      }
      const bool due = now - job.last_sent >= job.resend_wait;
      if (!job.spool.empty() && (due || job.new_results)) {
        const bool again = due && job.spool.begin()->first <= job.sent_through;
        SendResults(w, job, again ? 0 : job.sent_through);
        if (again) ++job.resends;
        Sent(w, job, now);
      } else if (job.spool.empty() && job.done == job.iterations && due) {
        farm::Envelope e;
        e.mutable_finished()->set_job_id(job.id);
        e.mutable_finished()->set_attempt(job.attempt);
        e.mutable_finished()->set_iterations(job.done);
        Send(w, e);
        Sent(w, job, now);
      }
    }
    if (now - w.last_heartbeat >= heartbeat_) {
      w.last_heartbeat = now;
      farm::Envelope e;
      farm::Heartbeat* heartbeat = e.mutable_heartbeat();
      heartbeat->set_free_slots(w.job ? 0 : 1);
      if (w.job) {
        farm::JobProgress* progress = heartbeat->add_progress();
        progress->set_job_id(w.job->id);
        progress->set_attempt(w.job->attempt);
        progress->set_iteration(w.job->done);
        w.last_renewal_ms = SystemMs();
      }
      Send(w, e);
    }
  }

  // The spool from its oldest iteration, as the real worker sends it. The message's iterations are
  // kept between sends (copies of the template): only their numbers change.
  void Sent(SimWorker& w, SimJob& job, Clock::time_point now) {
    job.last_sent = now;
    job.new_results = false;
    std::uniform_real_distribution<double> u(0.0, 1.0);
    job.resend_wait = milliseconds(farm::ResendDelayMs(
        kResend.count(), job.resends, kMaxResendFactor * kResend.count(), u(w.rng)));
  }

  void SendResults(SimWorker& w, SimJob& job, int after) {
    const int last =
        std::prev(std::next(job.spool.begin(), static_cast<std::ptrdiff_t>(
                                                   std::min(job.spool.size(), kWindowIterations))))
            ->first;
    auto it = job.spool.upper_bound(after);
    for (int m = 0; m < kMaxUnackedMessages && it != job.spool.end() && it->first <= last; ++m) {
      farm::Envelope& e = results_;
      e.set_protocol_version(farm::kProtocolVersion);
      farm::Results* results = e.mutable_results();
      results->set_job_id(job.id);
      results->set_attempt(job.attempt);
      int n = 0;
      for (auto end = it;
           n < kMaxIterationsPerMessage && end != job.spool.end() && end->first <= last; ++end) {
        ++n;
      }
      auto* iterations = results->mutable_iterations();
      while (iterations->size() > n) iterations->RemoveLast();
      while (iterations->size() < n) *results->add_iterations() = template_;
      for (int i = 0; i < n; ++i, ++it) {
        iterations->Mutable(i)->set_iteration(it->first);
        if (it->first > job.sent_through) {
          job.sent_through = it->first;
          counters_.sent_distinct.fetch_add(1);
        } else {
          counters_.resent_iterations.fetch_add(1);
        }
      }
      SendBytes(w, e.SerializeAsString());
      counters_.results_messages.fetch_add(1);
    }
    w.last_renewal_ms = SystemMs();
  }

  void HandleSilenceRequest() {
    std::lock_guard lock(mutex_);
    if (silence_request_ == 0) return;
    std::vector<SimWorker*> candidates;
    for (SimWorker& w : workers_) {
      // Mid-job, so that the lease is what takes the job away.
      if (!w.dead && w.job && w.job->done + 2 < w.job->iterations) candidates.push_back(&w);
    }
    const int count = std::min<int>(silence_request_, static_cast<int>(candidates.size()));
    for (int k = 0; k < count; ++k) {
      SimWorker& w = *candidates[static_cast<std::size_t>(k) * candidates.size() /
                                 static_cast<std::size_t>(count)];
      w.dead = true;
      silenced_.push_back({w.job->id, w.job->attempt, w.last_renewal_ms});
      counters_.unacked.fetch_sub(static_cast<std::int64_t>(w.job->spool.size()));
      silenced_unacked_.fetch_add(static_cast<std::int64_t>(w.job->spool.size()));
    }
    silence_request_ = 0;
  }

  const Options& options_;
  Counters& counters_;
  std::string endpoint_;
  farm::IterationResult template_;
  farm::Envelope results_;
  milliseconds heartbeat_{1'000};
  zmq::context_t context_{1};  // before the sockets: destroyed after them
  std::vector<SimWorker> workers_;
  std::vector<zmq::pollitem_t> items_;
  std::atomic<bool> stop_{false};
  std::atomic<std::int64_t> silenced_unacked_{0};
  std::atomic<bool> recording_{false};
  std::mutex mutex_;  // guards what follows
  std::string failure_;
  std::vector<double> ack_latency_s_;
  int silence_request_ = 0;
  std::vector<Silenced> silenced_;
  std::thread thread_;
};

// ---- the sweep ----------------------------------------------------------------------------------

// A sweep of at least `jobs` jobs shaped like the thesis's: 10 experiments (differing in the
// S-step's minibatch count, which does not change the results' shape) x enough seeds.
std::string SweepText(const Options& o, int jobs, int* total) {
  constexpr int kExperiments = 10;
  const int seeds = (jobs + kExperiments - 1) / kExperiments;
  *total = seeds * kExperiments;
  std::string text = "name: scale\nseeds: " + std::to_string(seeds) +
                     "\ndefaults:\n  iterations: " + std::to_string(o.iterations) +
                     "\n  samples_per_condition: " + std::to_string(o.shape.samples_per_condition) +
                     "\n  conditions: {training: " + std::to_string(o.shape.conditions) +
                     ", held_out: " + std::to_string(o.shape.held_out) + "}\nexperiments:\n";
  for (int e = 0; e < kExperiments; ++e) {
    text += "  E" + std::to_string(e) +
            ":\n    set: {policy.iterations: " + std::to_string(1000 + e) + "}\n";
  }
  return text;
}

// ---- one measurement ----------------------------------------------------------------------------

struct Row {
  int workers = 0;
  double load_start = 0, load_end = 0;
  double window_s = 0;
  double coordinator_cpu_s = 0;
  double bench_cpu_s = 0;
  double produced_per_s = 0;
  double acked_per_s = 0;
  std::int64_t backlog_start = 0, backlog_end = 0, backlog_max = 0;
  double ack_p50_s = 0, ack_p99_s = 0;
  double status_p50_s = 0, status_p99_s = 0, status_max_s = 0;
  int status_count = 0;
  double cli_status_p50_s = 0;
  int silenced = 0, requeued = 0;
  double silence_median_s = 0, silence_max_s = 0;
  std::int64_t cancels = 0, errors = 0, resent = 0;
};

Row MeasureOnce(const Options& options, int workers) {
  TempDir dir(options.tmpdir, options.keep, "scale_bench");
  std::vector<std::string> extra = {"--lease-ms", std::to_string(options.lease_ms),
                                    "--heartbeat-ms", std::to_string(options.heartbeat_ms)};
  extra.insert(extra.end(), options.coordinator_args.begin(), options.coordinator_args.end());
  Coordinator coordinator(options.gpsfarm, dir.path(), false, extra);
  Row row;
  row.workers = workers;
  try {
    // Jobs for the whole run and one more each, so that no worker runs dry.
    const double job_s = options.iterations * options.iteration_s / options.compression;
    const double run_s = options.warmup_s + options.window_s + options.lease_ms / 1000.0 + 30.0;
    const int jobs = workers * (static_cast<int>(std::ceil(run_s / job_s)) + 1);
    int total_jobs = 0;
    const fs::path sweep = dir.path() / "scale.yaml";
    std::ofstream(sweep) << SweepText(options, jobs, &total_jobs);
    {
      ChildProcess submit(
          {options.gpsfarm, "submit", sweep.string(), "--coordinator", coordinator.endpoint()},
          dir.path() / "submit.log");
      if (submit.Wait(milliseconds(120'000)) != 0) {
        throw std::runtime_error("gpsfarm submit failed:\n" +
                                 LastLines(ReadFile(dir.path() / "submit.log"), 5));
      }
    }

    Counters counters;
    std::vector<std::unique_ptr<WorkerGroup>> groups;
    const int threads = std::max(1, std::min(options.threads, workers));
    for (int t = 0; t < threads; ++t) {
      const int first = workers * t / threads;
      const int count = workers * (t + 1) / threads - first;
      groups.push_back(
          std::make_unique<WorkerGroup>(options, coordinator.endpoint(), first, count, counters));
    }
    auto check = [&] {
      ThrowIfInterrupted();
      for (auto& g : groups) {
        if (std::string f = g->failure(); !f.empty()) throw std::runtime_error(f);
      }
      if (const auto status = coordinator.Poll()) {
        throw std::runtime_error("the coordinator exited with status " + std::to_string(*status));
      }
    };
    // Warm-up: everyone welcomed and running.
    const Clock::time_point warm_end =
        Clock::now() + std::chrono::duration_cast<Clock::duration>(
                           std::chrono::duration<double>(options.warmup_s));
    while (Clock::now() < warm_end) {
      check();
      std::this_thread::sleep_for(milliseconds(50));
    }
    if (counters.welcomed.load() != workers) {
      // A coordinator that cannot keep up welcomes late too (a Hello is a commit of its own):
      // measured anyway, and said.
      std::fprintf(stderr, "scale_bench: only %lld of %d workers welcomed after the warm-up\n",
                   static_cast<long long>(counters.welcomed.load()), workers);
    }

    // ---- the window ----
    for (auto& g : groups) g->StartRecording();
    row.load_start = LoadAverage1();
    const double cpu0 = coordinator.CpuSeconds();
    const double bench_cpu0 = ProcessCpuSeconds();
    const std::int64_t produced0 = counters.produced.load();
    const std::int64_t acked0 = counters.acked.load();
    const std::int64_t resent0 = counters.resent_iterations.load();
    row.backlog_start = counters.unacked.load();
    row.backlog_max = row.backlog_start;
    const Clock::time_point start = Clock::now();
    const Clock::time_point end = start + std::chrono::duration_cast<Clock::duration>(
                                              std::chrono::duration<double>(options.window_s));
    std::vector<double> status_s, cli_status_s;
    farm::Envelope request;
    request.mutable_status();
    Clock::time_point next_status = start;
    const double cli_every_s =
        options.cli_status > 0 ? options.window_s / (options.cli_status + 1) : 0.0;
    Clock::time_point next_cli =
        start + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(
                    cli_every_s > 0 ? cli_every_s : 2 * options.window_s));
    while (Clock::now() < end) {
      check();
      row.backlog_max = std::max(row.backlog_max, counters.unacked.load());
      const Clock::time_point now = Clock::now();
      if (now >= next_status) {
        farm::Envelope reply;
        const Clock::time_point t0 = Clock::now();
        const gps::Status s = gps::client::Request(coordinator.endpoint(), request, 30'000, &reply);
        status_s.push_back(Seconds(Clock::now() - t0));
        if (!s.ok() || !reply.status_reply().ok()) {
          throw std::runtime_error("status: " + s.ToString() + " " + reply.status_reply().error());
        }
        next_status += milliseconds(options.status_period_ms);
      } else if (now >= next_cli) {
        const Clock::time_point t0 = Clock::now();
        ChildProcess status({options.gpsfarm, "status", "--coordinator", coordinator.endpoint()},
                            dir.path() / "status.log");
        if (status.Wait(milliseconds(30'000)) != 0) {
          throw std::runtime_error("gpsfarm status failed:\n" +
                                   LastLines(ReadFile(dir.path() / "status.log"), 5));
        }
        cli_status_s.push_back(Seconds(Clock::now() - t0));
        next_cli +=
            std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(cli_every_s));
      } else {
        std::this_thread::sleep_for(milliseconds(5));
      }
    }
    row.window_s = Seconds(Clock::now() - start);
    row.coordinator_cpu_s = coordinator.CpuSeconds() - cpu0;
    row.bench_cpu_s = ProcessCpuSeconds() - bench_cpu0;
    row.produced_per_s = static_cast<double>(counters.produced.load() - produced0) / row.window_s;
    row.acked_per_s = static_cast<double>(counters.acked.load() - acked0) / row.window_s;
    row.resent = counters.resent_iterations.load() - resent0;
    row.backlog_end = counters.unacked.load();
    row.load_end = LoadAverage1();
    std::vector<double> ack_s;
    for (auto& g : groups) {
      std::vector<double> part = g->StopRecording();
      ack_s.insert(ack_s.end(), part.begin(), part.end());
    }
    row.ack_p50_s = Quantile(ack_s, 0.5);
    row.ack_p99_s = Quantile(ack_s, 0.99);
    row.status_count = static_cast<int>(status_s.size());
    row.status_p50_s = Quantile(status_s, 0.5);
    row.status_p99_s = Quantile(status_s, 0.99);
    row.status_max_s =
        status_s.empty() ? std::nan("") : *std::max_element(status_s.begin(), status_s.end());
    row.cli_status_p50_s = Quantile(cli_status_s, 0.5);

    // ---- lease expiry: silence some workers, watch the store ----
    const int silence = std::max(1, static_cast<int>(std::lround(options.kill_fraction * workers)));
    std::vector<Silenced> silenced;
    for (std::size_t t = 0; t < groups.size(); ++t) {
      const int share = silence * static_cast<int>(t + 1) / static_cast<int>(groups.size()) -
                        silence * static_cast<int>(t) / static_cast<int>(groups.size());
      if (share == 0) continue;
      std::vector<Silenced> part = groups[t]->Silence(share);
      silenced.insert(silenced.end(), part.begin(), part.end());
    }
    check();
    row.silenced = static_cast<int>(silenced.size());
    std::vector<double> silence_s;
    {
      StoreReader store(coordinator.db());
      std::vector<bool> ended(silenced.size(), false);
      const Clock::time_point deadline =
          Clock::now() + milliseconds(options.lease_ms) + std::chrono::seconds(30);
      while (static_cast<int>(silence_s.size()) < row.silenced && Clock::now() < deadline) {
        check();
        for (std::size_t k = 0; k < silenced.size(); ++k) {
          if (ended[k]) continue;
          if (const auto end_of = store.AttemptEnd(silenced[k].job_id, silenced[k].attempt)) {
            ended[k] = true;
            if (end_of->first == "lost") {
              silence_s.push_back(
                  static_cast<double>(end_of->second - silenced[k].last_renewal_ms) / 1000.0);
            } else {
              throw std::runtime_error("a silenced worker's attempt ended as " + end_of->first);
            }
          }
        }
        std::this_thread::sleep_for(milliseconds(200));
      }
    }
    row.requeued = static_cast<int>(silence_s.size());
    row.silence_median_s = Quantile(silence_s, 0.5);
    row.silence_max_s =
        silence_s.empty() ? std::nan("") : *std::max_element(silence_s.begin(), silence_s.end());

    // ---- the end: the store holds what was acknowledged ----
    for (auto& g : groups) g->Stop();
    check();
    row.cancels = counters.cancels.load();
    row.errors = counters.errors.load();
    coordinator.Stop();
    StoreReader store(coordinator.db());
    const std::int64_t stored = store.Count("iterations");
    if (stored < counters.acked.load() || stored > counters.sent_distinct.load()) {
      throw std::runtime_error("the store holds " + std::to_string(stored) +
                               " iterations; acknowledged " +
                               std::to_string(counters.acked.load()) + ", sent " +
                               std::to_string(counters.sent_distinct.load()));
    }
    const std::vector<std::int64_t> per = RowsPerIteration(options.shape);
    for (std::size_t t = 0; t < per.size(); ++t) {
      const std::int64_t count = store.Count(kResultTables[t]);
      if (count != stored * per[t]) {
        throw std::runtime_error(std::string(kResultTables[t]) + ": " + std::to_string(count) +
                                 " rows for " + std::to_string(stored) + " iterations");
      }
    }
    return row;
  } catch (const std::exception& e) {
    throw std::runtime_error(std::string(e.what()) + "\ncoordinator log (last lines):\n" +
                             coordinator.LogTail());
  }
}

void PrintHeader() {
  std::printf("%7s %9s %10s %8s %8s %9s %9s %9s %19s %13s %16s %8s %9s %17s %9s %17s\n", "workers",
              "load1", "coord_cpu%", "%ofwork", "s/w-hour", "cpu_ms/it", "prod_it/s", "ack_it/s",
              "backlog(start>end,max)", "ack_p50/p99ms", "status_p50/p99ms", "stat_max",
              "cli_p50ms", "lease_silence_s", "bench_cpu%", "resent/cancel/err");
}

void PrintRow(const Options& o, const Row& r) {
  const double worker_s = r.workers * r.window_s * o.compression;
  const double share = r.coordinator_cpu_s / worker_s;
  const double stored = r.acked_per_s * r.window_s;
  char backlog[64], ack[32], status[32], silence[48], problems[48];
  std::snprintf(backlog, sizeof backlog, "%lld>%lld,%lld", static_cast<long long>(r.backlog_start),
                static_cast<long long>(r.backlog_end), static_cast<long long>(r.backlog_max));
  std::snprintf(ack, sizeof ack, "%.0f/%.0f", 1e3 * r.ack_p50_s, 1e3 * r.ack_p99_s);
  std::snprintf(status, sizeof status, "%.1f/%.1f", 1e3 * r.status_p50_s, 1e3 * r.status_p99_s);
  std::snprintf(silence, sizeof silence, "%.2f/%.2f %d/%d", r.silence_median_s, r.silence_max_s,
                r.requeued, r.silenced);
  std::snprintf(problems, sizeof problems, "%lld/%lld/%lld", static_cast<long long>(r.resent),
                static_cast<long long>(r.cancels), static_cast<long long>(r.errors));
  std::printf(
      "%7d %4.2f>%4.2f %10.1f %8.3f %8.1f %9.3f %9.0f %9.0f %19s %13s %16s %8.1f %9.1f "
      "%17s %9.1f %17s\n",
      r.workers, r.load_start, r.load_end, 100.0 * r.coordinator_cpu_s / r.window_s, 100.0 * share,
      3600.0 * share, stored > 0 ? 1e3 * r.coordinator_cpu_s / stored : 0.0, r.produced_per_s,
      r.acked_per_s, backlog, ack, status, 1e3 * r.status_max_s, 1e3 * r.cli_status_p50_s, silence,
      100.0 * r.bench_cpu_s / r.window_s, problems);
  std::fflush(stdout);
}

// Each worker is a socket (with its file descriptors) here and a connection in the coordinator.
void RaiseFileLimit() {
  rlimit limit{};
  if (getrlimit(RLIMIT_NOFILE, &limit) == 0 && limit.rlim_cur < limit.rlim_max) {
    limit.rlim_cur = limit.rlim_max;
    setrlimit(RLIMIT_NOFILE, &limit);
  }
}

}  // namespace

int main(int argc, char** argv) {
  Options o;
  CLI::App app{"One coordinator, many simulated workers at the thesis's pace (prints a table)"};
  app.add_option("--gpsfarm", o.gpsfarm, "The gpsfarm binary")->capture_default_str();
  app.add_option("--workers", o.workers, "Simulated worker counts, one measurement each")
      ->delimiter(',')
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  app.add_option("--repeat", o.repeat, "Measure each worker count this many times")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  app.add_option("--iteration-s", o.iteration_s,
                 "Seconds one worker takes per iteration (0.5: the thesis sweep on this machine)")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  app.add_option("--compression", o.compression,
                 "Time compression: iterations come this many times faster (worker time counts "
                 "as this many times the wall time)")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  app.add_option("--iterations", o.iterations, "K, iterations per job")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  app.add_option("--conditions", o.shape.conditions, "M, training conditions")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  app.add_option("--samples", o.shape.samples_per_condition, "N, samples per condition")
      ->check(CLI::Range(2, 100000))
      ->capture_default_str();
  app.add_option("--held-out", o.shape.held_out, "Held-out conditions")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  app.add_option("--steps", o.shape.steps, "T, values per distance curve")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  app.add_option("--threads", o.threads, "Threads that drive the simulated workers")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  app.add_option("--stagger-s", o.stagger_s,
                 "The workers join at random times over this many seconds (default: one job's "
                 "duration, so that jobs do not end in step)");
  app.add_option("--warmup-s", o.warmup_s,
                 "Seconds from the start to the window (default: the stagger and 5 s)");
  app.add_option("--window-s", o.window_s, "Seconds of the measurement window")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  app.add_option("--lease-ms", o.lease_ms, "The coordinator's --lease-ms")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  app.add_option("--heartbeat-ms", o.heartbeat_ms, "The coordinator's --heartbeat-ms")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  app.add_option("--kill-fraction", o.kill_fraction,
                 "Share of the workers silenced after the window (at least one)")
      ->check(CLI::Range(0.0, 1.0))
      ->capture_default_str();
  app.add_option("--status-period-ms", o.status_period_ms, "Status requests during the window")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  app.add_option("--cli-status", o.cli_status, "Runs of `gpsfarm status` during the window")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  app.add_option("--tmpdir", o.tmpdir, "Where the stores and logs go (local disk)")
      ->capture_default_str();
  app.add_flag("--keep", o.keep, "Keep each run's directory (store, coordinator log)");
  app.add_option("--nice", o.nice,
                 "Scheduling priority of this process, its threads and the coordinator (negative: "
                 "ahead of the machine's other work, as if each had its own cores; needs root)")
      ->check(CLI::Range(-20, 19))
      ->capture_default_str();
  app.add_option("--coordinator-arg", o.coordinator_args,
                 "An extra argument of the coordinator (repeatable)");
  CLI11_PARSE(app, argc, argv);
  if (access(o.gpsfarm.c_str(), X_OK) != 0) {
    std::fprintf(stderr, "scale_bench: %s is not an executable (give --gpsfarm PATH)\n",
                 o.gpsfarm.c_str());
    return 1;
  }
  if (o.heartbeat_ms * 3 > o.lease_ms) {
    std::fprintf(stderr, "scale_bench: --heartbeat-ms must be at most a third of --lease-ms\n");
    return 1;
  }
  const double job_s = o.iterations * o.iteration_s / o.compression;
  if (o.stagger_s < 0) o.stagger_s = job_s;
  if (o.warmup_s < 0) o.warmup_s = o.stagger_s + 5.0;
  if (o.warmup_s < o.stagger_s) {
    std::fprintf(stderr, "scale_bench: --warmup-s must not be shorter than --stagger-s\n");
    return 1;
  }
  RaiseFileLimit();
  // Before any thread or child exists: they inherit it.
  if (o.nice != 0 && setpriority(PRIO_PROCESS, 0, o.nice) != 0) {
    std::fprintf(stderr, "scale_bench: --nice %d: %s\n", o.nice, std::strerror(errno));
    return 1;
  }
  InstallInterruptHandlers();
  std::printf(
      "scale_bench: coordinator %s; K=%d iterations of M=%d x N=%d samples, %d held-out, T=%d; "
      "%.3f s per iteration, compression %.1f; lease %lld ms, heartbeat %lld ms; workers join over "
      "%.0f s, window from %.0f s for %.0f s; %d threads, nice %d\n",
      o.gpsfarm.c_str(), o.iterations, o.shape.conditions, o.shape.samples_per_condition,
      o.shape.held_out, o.shape.steps, o.iteration_s, o.compression,
      static_cast<long long>(o.lease_ms), static_cast<long long>(o.heartbeat_ms), o.stagger_s,
      o.warmup_s, o.window_s, o.threads, o.nice);
  PrintHeader();
  try {
    for (int workers : o.workers) {
      for (int r = 0; r < o.repeat; ++r) PrintRow(o, MeasureOnce(o, workers));
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "scale_bench: error: %s\n", e.what());
    return 1;
  }
  return 0;
}
