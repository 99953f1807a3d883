#include "gps/embedded/run.h"

#include <fcntl.h>
#include <sys/file.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <CLI/CLI.hpp>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <memory>
#include <optional>
#include <sstream>
#include <string>
#include <thread>
#include <tuple>
#include <vector>

#include "gps/client/client.h"
#include "gps/config/diagnostics.h"
#include "gps/config/sweep.h"
#include "gps/dashboard/dashboard.h"
#include "summary.h"

namespace gps::embedded {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;
using std::chrono::milliseconds;

// The embedded coordinator's lease: short, because on loopback a silent worker is a dead one, and a
// run resumed after a crash waits this long for jobs the dead workers held.
constexpr const char* kLeaseMs = "10000";
constexpr int kStatusTimeoutMs = 3'000;
constexpr int kStartTimeoutMs = 30'000;
constexpr auto kTick = milliseconds(100);
// The end of the sweep is noticed on a status poll; the poll is one cheap store query.
constexpr auto kStatusPeriod = milliseconds(250);
constexpr auto kPlainProgressPeriod = milliseconds(5'000);  // progress lines when not on a TTY
// With a dashboard the coordinator outlives the sweep by two of the page's poll periods (1 s), so
// that an open page fetches the final state.
constexpr auto kDashboardLinger = milliseconds(2'000);
constexpr const char* kDefaultDashboard = "127.0.0.1:8080";

std::atomic<int> g_stop_signal{0};
void OnRunStopSignal(int signal) { g_stop_signal.store(signal); }

// SIGINT and SIGTERM set g_stop_signal while this object lives (no SA_RESTART: sleeps wake up).
class StopSignals {
 public:
  StopSignals() {
    g_stop_signal.store(0);
    struct sigaction action {};
    action.sa_handler = OnRunStopSignal;
    sigemptyset(&action.sa_mask);
    sigaction(SIGINT, &action, &old_int_);
    sigaction(SIGTERM, &action, &old_term_);
  }
  ~StopSignals() {
    sigaction(SIGINT, &old_int_, nullptr);
    sigaction(SIGTERM, &old_term_, nullptr);
  }
  StopSignals(const StopSignals&) = delete;
  StopSignals& operator=(const StopSignals&) = delete;

 private:
  struct sigaction old_int_ {};
  struct sigaction old_term_ {};
};

bool Stopping() { return g_stop_signal.load() != 0; }

// One child process of the gpsfarm binary, in its own process group, with stdout and stderr on
// `output_fd`. The kernel sends it `death_signal` if this process dies first.
class Child {
 public:
  Child(std::string name, const std::string& exe, const std::vector<std::string>& args,
        int output_fd, int death_signal)
      : name_(std::move(name)) {
    // Everything the child needs is prepared before fork: after it, only async-signal-safe calls.
    std::vector<std::string> argv_storage = {exe};
    argv_storage.insert(argv_storage.end(), args.begin(), args.end());
    std::vector<char*> argv;
    for (std::string& a : argv_storage) argv.push_back(a.data());
    argv.push_back(nullptr);
    const pid_t parent = getpid();
    pid_ = fork();
    if (pid_ == 0) {
      setpgid(0, 0);  // a terminal's Ctrl-C goes to the parent only; it stops us in order
      prctl(PR_SET_PDEATHSIG, death_signal);
      if (getppid() != parent) _exit(127);  // the parent died before prctl took effect
      dup2(output_fd, STDOUT_FILENO);
      dup2(output_fd, STDERR_FILENO);
      execv(exe.c_str(), argv.data());
      _exit(127);
    }
  }
  ~Child() {
    if (running()) {
      Signal(SIGKILL);
      Wait(milliseconds(5'000));
    }
  }
  Child(const Child&) = delete;
  Child& operator=(const Child&) = delete;

  const std::string& name() const { return name_; }
  bool started() const { return pid_ > 0; }
  void Signal(int signal) {
    if (running()) kill(pid_, signal);
  }
  // True while the process has not been reaped.
  bool running() {
    Poll();
    return pid_ > 0 && !status_;
  }
  // The exit status (128 + signal for a killed process) once it ended.
  std::optional<int> Poll() {
    if (pid_ > 0 && !status_) {
      int raw = 0;
      if (waitpid(pid_, &raw, WNOHANG) == pid_) {
        status_ = WIFEXITED(raw) ? WEXITSTATUS(raw) : 128 + WTERMSIG(raw);
      }
    }
    return status_;
  }
  std::optional<int> Wait(milliseconds timeout) {
    const auto deadline = Clock::now() + timeout;
    while (!Poll() && Clock::now() < deadline) std::this_thread::sleep_for(milliseconds(20));
    return status_;
  }

 private:
  std::string name_;
  pid_t pid_ = -1;
  std::optional<int> status_;
};

// Sweep-wide counts from a StatusReply of this sweep.
struct Progress {
  int jobs_total = 0, jobs_done = 0, jobs_running = 0, jobs_queued = 0, jobs_failed = 0,
      jobs_cancelled = 0;
  std::int64_t iterations_total = 0;  ///< of jobs that are done, running or queued
  std::int64_t iterations_done = 0;   ///< done jobs' iterations + running jobs' stored ones
  bool finished() const { return jobs_running == 0 && jobs_queued == 0; }
};

Progress ProgressOf(const farm::StatusReply& reply) {
  Progress p;
  for (const farm::ExperimentStatus& e : reply.experiments()) {
    p.jobs_total += e.done() + e.running() + e.queued() + e.failed() + e.cancelled();
    p.jobs_done += e.done();
    p.jobs_running += e.running();
    p.jobs_queued += e.queued();
    p.jobs_failed += e.failed();
    p.jobs_cancelled += e.cancelled();
    const std::int64_t per_job = e.iterations_per_job();
    p.iterations_total += per_job * (e.done() + e.running() + e.queued());
    p.iterations_done += per_job * e.done();
    for (const farm::SeedIteration& s : e.running_seeds()) {
      p.iterations_done += std::min<std::int64_t>(s.iteration(), per_job);
    }
  }
  return p;
}

// "jobs 1/4 done (2 running) | iterations 7/40 | 0.42 it/s | ETA 1m05s | 12s". The rate is the
// iterations this run completed over the time since its first status (resumed work excluded).
std::string ProgressLine(const Progress& now, const Progress& first, double elapsed_s) {
  const double rate =
      elapsed_s > 0.5 ? static_cast<double>(now.iterations_done - first.iterations_done) / elapsed_s
                      : 0.0;
  const std::int64_t remaining =
      std::max<std::int64_t>(0, now.iterations_total - now.iterations_done);
  const double eta = remaining == 0 ? 0.0 : rate > 0 ? static_cast<double>(remaining) / rate : -1.0;
  std::ostringstream line;
  char text[64];
  line << "jobs " << now.jobs_done << "/" << now.jobs_total << " done (" << now.jobs_running
       << " running";
  if (now.jobs_failed > 0) line << ", " << now.jobs_failed << " failed";
  if (now.jobs_cancelled > 0) line << ", " << now.jobs_cancelled << " cancelled";
  std::snprintf(text, sizeof text, "%.2f", rate);
  line << ") | iterations " << now.iterations_done << "/" << now.iterations_total << " | " << text
       << " it/s | ETA " << client::FormatDuration(eta, "--") << " | "
       << client::FormatDuration(elapsed_s, "--");
  return line.str();
}

// The last `count` lines of a file (the children's log), for error messages.
std::string Tail(const fs::path& path, int count) {
  std::ifstream file(path);
  std::vector<std::string> lines;
  for (std::string line; std::getline(file, line);) lines.push_back(line);
  std::string tail;
  for (std::size_t i = lines.size() > static_cast<std::size_t>(count) ? lines.size() - count : 0;
       i < lines.size(); ++i) {
    tail += "  | " + lines[i] + "\n";
  }
  return tail;
}

Status QueryStatus(const std::string& endpoint, const std::string& sweep, farm::StatusReply* out) {
  farm::Envelope request;
  request.mutable_status()->set_sweep(sweep);
  farm::Envelope reply;
  if (Status s = client::Request(endpoint, request, kStatusTimeoutMs, &reply); !s.ok()) return s;
  if (!reply.has_status_reply()) {
    return Status::InvalidArgument("unexpected reply '" + farm::BodyName(reply) + "'");
  }
  if (!reply.status_reply().ok()) return Status::InvalidArgument(reply.status_reply().error());
  *out = reply.status_reply();
  return Status::Ok();
}

class EmbeddedRun {
 public:
  EmbeddedRun(const RunOptions& options, std::ostream& out, std::ostream& err)
      : options_(options), out_(out), err_(err) {}

  int Run() {
    if (const Status s =
            config::LoadSweep(options_.sweep_path, options_.derivation, &sweep_, options_.limits);
        !s.ok()) {
      err_ << s.message();
      if (!s.message().empty() && s.message().back() != '\n') err_ << "\n";
      return kExitUsage;
    }
    if (options_.workers < 0)
      return Usage("--workers: must be >= 1 (or 0 for the number of cores)");
    if (!options_.dashboard.empty()) {
      // The coordinator child applies the same rules; checked here too for a usage error (2)
      // before anything starts.
      dashboard::HttpAddress address;
      if (const Status s = dashboard::ParseHttpAddress(options_.dashboard, &address); !s.ok()) {
        return Usage("--dashboard: " + s.message());
      }
      if (!address.loopback() && options_.dashboard_token_file.empty() &&
          !options_.dashboard_insecure) {
        return Usage("--dashboard " + options_.dashboard +
                     " is not a loopback address: give --dashboard-token-file FILE or "
                     "--dashboard-insecure, or keep it on 127.0.0.1 and use an SSH tunnel "
                     "(docs/dashboard.md)");
      }
    }
    workers_ = options_.workers > 0
                   ? options_.workers
                   : static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
    db_path_ = options_.db_path.empty() ? sweep_.name + ".db" : options_.db_path;
    out_dir_ = options_.out_dir.empty() ? sweep_.name + "-report" : options_.out_dir;
    fs::path log = fs::path(db_path_);
    log.replace_extension();
    log_path_ = log.string() + "-run.log";

    // The log file is also the lock: one `gpsfarm run` per store.
    log_fd_ = open(log_path_.c_str(), O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0644);
    if (log_fd_ < 0)
      return Usage("cannot open the log '" + log_path_ + "': " + std::strerror(errno));
    if (flock(log_fd_, LOCK_EX | LOCK_NB) != 0) {
      close(log_fd_);
      return Usage("another `gpsfarm run` is using the store " + db_path_ + " (it holds " +
                   log_path_ + ")");
    }
    StopSignals signals;
    const int status = RunFarm();
    close(log_fd_);
    return status;
  }

 private:
  int Usage(const std::string& message) {
    err_ << "gpsfarm run: " << message << "\n";
    return kExitUsage;
  }

  int RunFarm() {
    if (!StartCoordinator()) return Shutdown(kExitIncomplete);
    if (Stopping()) return Interrupted();

    farm::Envelope submit;
    submit.mutable_submit()->set_sweep_text(sweep_.source_text);
    submit.mutable_submit()->set_source_name(options_.sweep_path);
    farm::Envelope reply;
    const Status sent = client::Request(endpoint_, submit, 30'000, &reply);
    if (!sent.ok() || !reply.has_submit_reply()) {
      err_ << "gpsfarm run: submitting the sweep failed: "
           << (sent.ok() ? "unexpected reply '" + farm::BodyName(reply) + "'" : sent.message())
           << "\n";
      return Shutdown(kExitIncomplete);
    }
    const farm::SubmitReply& submitted = reply.submit_reply();
    if (!submitted.ok()) {
      err_ << "gpsfarm run: the coordinator refused the sweep: " << submitted.error();
      if (submitted.error().empty() || submitted.error().back() != '\n') err_ << "\n";
      Shutdown(kExitUsage);
      return kExitUsage;
    }
    farm::StatusReply first;
    if (const Status s = QueryStatus(endpoint_, sweep_.name, &first); !s.ok()) {
      err_ << "gpsfarm run: status: " << s.message() << "\n";
      return Shutdown(kExitIncomplete);
    }
    const Progress start = ProgressOf(first);
    const int unfinished = start.jobs_running + start.jobs_queued;
    const int workers = std::min(workers_, unfinished);
    err_ << "gpsfarm run: sweep " << sweep_.name << ": " << start.jobs_total << " jobs ("
         << submitted.new_jobs() << " new, " << start.jobs_done << " already done, " << unfinished
         << " to run); " << workers << " local workers; store " << db_path_ << "; log " << log_path_
         << "\n";

    for (int i = 0; i < workers; ++i) StartWorker(i);
    const int farm_status = Watch(start);
    if (farm_status == kExitInterrupted) return Interrupted();
    return Finish(farm_status);
  }

  bool StartCoordinator() {
    char dir_template[] = "/tmp/gpsfarm-run-XXXXXX";
    if (mkdtemp(dir_template) == nullptr) {
      err_ << "gpsfarm run: cannot create a temporary directory: " << std::strerror(errno) << "\n";
      return false;
    }
    const fs::path endpoint_file = fs::path(dir_template) / "endpoint";
    const fs::path url_file = fs::path(dir_template) / "dashboard";
    const config::SweepLimits& limits = options_.limits;
    std::vector<std::string> args = {
        "coordinator", "--db", db_path_, "--bind", "tcp://127.0.0.1:*", "--lease-ms", kLeaseMs,
        "--endpoint-file", endpoint_file.string(),
        // The same limits as the file was loaded with here.
        "--max-sweep-bytes", std::to_string(limits.file_bytes), "--max-yaml-depth",
        std::to_string(limits.yaml_depth), "--max-yaml-nodes", std::to_string(limits.yaml_nodes),
        "--max-experiments", std::to_string(limits.experiments), "--max-grid-points",
        std::to_string(limits.grid_points), "--max-jobs", std::to_string(limits.jobs)};
    const bool dashboard = !options_.dashboard.empty();
    if (dashboard) {
      args.insert(args.end(), {"--http", options_.dashboard, "--http-url-file", url_file.string()});
      if (!options_.dashboard_token_file.empty()) {
        args.insert(args.end(), {"--http-token-file", options_.dashboard_token_file});
      }
      if (options_.dashboard_insecure) args.push_back("--http-insecure");
    }
    coordinator_ =
        std::make_unique<Child>("coordinator", options_.self_exe, args, log_fd_, SIGTERM);
    const auto deadline = Clock::now() + milliseconds(kStartTimeoutMs);
    bool listening = false;
    std::string url;
    while (!Stopping() && coordinator_->running() && Clock::now() < deadline) {
      // The dashboard starts right after the endpoint is written: wait for both.
      if (fs::exists(endpoint_file) && (!dashboard || fs::exists(url_file))) {
        std::ifstream(endpoint_file) >> endpoint_;
        if (dashboard) std::ifstream(url_file) >> url;
        listening = !endpoint_.empty() && (!dashboard || !url.empty());
        break;
      }
      std::this_thread::sleep_for(kTick);
    }
    std::error_code ignored;
    fs::remove_all(dir_template, ignored);
    if (listening && dashboard) err_ << "gpsfarm run: dashboard at " << url << "\n" << std::flush;
    if (listening || Stopping()) return true;
    err_ << "gpsfarm run: the coordinator did not start (" << log_path_ << "):\n"
         << Tail(log_path_, 10);
    return false;
  }

  void StartWorker(int index) {
    const std::string name = "run-" + std::to_string(index + 1);
    // One slot each: a job that crashes its process takes only itself down.
    workers_running_.push_back(std::make_unique<Child>(
        name, options_.self_exe,
        std::vector<std::string>{"worker", "--connect", endpoint_, "--slots", "1", "--name", name},
        log_fd_, SIGKILL));
  }

  // Polls the children and the coordinator's status until the sweep ended, a signal arrived or the
  // farm broke. Returns kExitOk (ended), kExitInterrupted or kExitIncomplete.
  int Watch(const Progress& start) {
    const auto started = Clock::now();
    auto last_status = Clock::now() - kStatusPeriod;
    auto last_plain_line = Clock::now();
    Progress now = start;
    int restarts_left = 3 * static_cast<int>(workers_running_.size());
    std::size_t drawn = 0;
    const auto draw = [&](bool force_plain) {
      const std::string line =
          ProgressLine(now, start, std::chrono::duration<double>(Clock::now() - started).count());
      if (options_.tty_progress) {
        err_ << "\r" << line << std::string(drawn > line.size() ? drawn - line.size() : 0, ' ')
             << std::flush;
        drawn = line.size();
      } else if (force_plain || Clock::now() - last_plain_line >= kPlainProgressPeriod) {
        err_ << "gpsfarm run: " << line << "\n" << std::flush;
        last_plain_line = Clock::now();
      }
    };
    const auto end_line = [&] {
      if (options_.tty_progress && drawn > 0) err_ << "\n";
    };
    while (true) {
      if (Stopping()) {
        end_line();
        return kExitInterrupted;
      }
      if (!coordinator_->running()) {
        end_line();
        err_ << "gpsfarm run: the coordinator exited with status " << *coordinator_->Poll() << " ("
             << log_path_ << "):\n"
             << Tail(log_path_, 10);
        return kExitIncomplete;
      }
      for (std::size_t i = 0; i < workers_running_.size(); ++i) {
        Child& worker = *workers_running_[i];
        if (worker.running()) continue;
        end_line();
        drawn = 0;
        err_ << "gpsfarm run: worker " << worker.name() << " exited with status " << *worker.Poll()
             << "; its job returns to the queue when its lease expires\n";
        if (restarts_left-- <= 0) {
          err_ << "gpsfarm run: workers keep dying; giving up (" << log_path_ << "):\n"
               << Tail(log_path_, 10);
          return kExitIncomplete;
        }
        workers_running_[i].reset();
        StartWorker(static_cast<int>(i));
        std::swap(workers_running_[i], workers_running_.back());
        workers_running_.pop_back();
      }
      if (Clock::now() - last_status >= kStatusPeriod) {
        last_status = Clock::now();
        farm::StatusReply reply;
        if (const Status s = QueryStatus(endpoint_, sweep_.name, &reply); s.ok()) {
          now = ProgressOf(reply);
          if (now.finished()) {
            draw(/*force_plain=*/true);
            end_line();
            return kExitOk;
          }
          draw(false);
        } else if (!Stopping()) {
          end_line();
          drawn = 0;
          err_ << "gpsfarm run: status: " << s.message() << "\n";
        }
      }
      std::this_thread::sleep_for(kTick);
    }
  }

  // Workers first (running jobs are handed back at once: two signals), then the coordinator, so the
  // hand-backs are committed before the store closes.
  void StopWorkers(bool hand_back) {
    for (auto& worker : workers_running_) worker->Signal(SIGTERM);
    if (hand_back) {
      // Apart, so that the kernel does not merge them into one pending signal.
      std::this_thread::sleep_for(milliseconds(100));
      for (auto& worker : workers_running_) worker->Signal(SIGTERM);
    }
    for (auto& worker : workers_running_) {
      if (!worker->Wait(milliseconds(15'000))) {
        err_ << "gpsfarm run: worker " << worker->name() << " did not stop; killing it\n";
        worker->Signal(SIGKILL);
        worker->Wait(milliseconds(5'000));
      }
    }
    workers_running_.clear();
  }

  bool StopCoordinator() {
    if (coordinator_ == nullptr) return true;
    coordinator_->Signal(SIGTERM);
    const auto status = coordinator_->Wait(milliseconds(30'000));
    if (!status) {
      err_ << "gpsfarm run: the coordinator did not stop; killing it (the store stays consistent: "
              "every commit is atomic)\n";
      coordinator_->Signal(SIGKILL);
      coordinator_->Wait(milliseconds(5'000));
      return false;
    }
    return *status == 0;
  }

  int Shutdown(int status) {
    StopWorkers(/*hand_back=*/true);
    StopCoordinator();
    return status;
  }

  std::string RerunCommand() const {
    std::string command = "gpsfarm run " + options_.sweep_path;
    if (options_.workers > 0) command += " --workers " + std::to_string(options_.workers);
    if (!options_.db_path.empty()) command += " --db " + options_.db_path;
    if (!options_.out_dir.empty()) command += " --out " + options_.out_dir;
    if (!options_.dashboard.empty()) command += " --dashboard " + options_.dashboard;
    const config::SweepLimits defaults;
    const config::SweepLimits& limits = options_.limits;
    for (const auto& [option, value, default_value] :
         {std::tuple{"--max-sweep-bytes", limits.file_bytes, defaults.file_bytes},
          std::tuple{"--max-yaml-depth", std::int64_t{limits.yaml_depth},
                     std::int64_t{defaults.yaml_depth}},
          std::tuple{"--max-yaml-nodes", limits.yaml_nodes, defaults.yaml_nodes},
          std::tuple{"--max-experiments", limits.experiments, defaults.experiments},
          std::tuple{"--max-grid-points", limits.grid_points, defaults.grid_points},
          std::tuple{"--max-jobs", limits.jobs, defaults.jobs}}) {
      if (value != default_value)
        command += std::string(" ") + option + " " + std::to_string(value);
    }
    return command;
  }

  int Interrupted() {
    const int signal = g_stop_signal.load();
    err_ << "gpsfarm run: " << (signal == SIGTERM ? "SIGTERM" : "interrupted")
         << ": stopping the workers (running jobs are handed back) and the coordinator\n";
    Shutdown(kExitInterrupted);
    SummaryCounts counts;
    std::ostringstream ignored;
    if (fs::exists(db_path_) && WriteSummary(db_path_, sweep_, ignored, &counts).ok()) {
      err_ << "gpsfarm run: " << counts.done << " of " << counts.total
           << " jobs done and stored in " << db_path_ << ".\n";
    }
    err_ << "gpsfarm run: to continue where it stopped (done jobs are not rerun), run again:\n  "
         << RerunCommand() << "\n";
    return kExitInterrupted;
  }

  int Finish(int farm_status) {
    StopWorkers(/*hand_back=*/farm_status != kExitOk);
    if (!options_.dashboard.empty() && farm_status == kExitOk) {
      const auto until = Clock::now() + kDashboardLinger;
      while (!Stopping() && Clock::now() < until) std::this_thread::sleep_for(kTick);
    }
    const bool coordinator_ok = StopCoordinator();
    if (farm_status != kExitOk) {
      err_ << "gpsfarm run: stopped; the store " << db_path_ << " keeps what was done. Run again "
           << "to continue:\n  " << RerunCommand() << "\n";
      return farm_status;
    }
    if (!coordinator_ok) {
      err_ << "gpsfarm run: the coordinator did not exit cleanly (" << log_path_ << ")\n";
    }

    SummaryCounts counts;
    try {
      if (const Status s = WriteSummary(db_path_, sweep_, out_, &counts); !s.ok()) {
        err_ << "gpsfarm run: summary: " << s.message() << "\n";
        return kExitIncomplete;
      }
    } catch (const std::exception& e) {
      err_ << "gpsfarm run: summary: " << e.what() << "\n";
      return kExitIncomplete;
    }
    out_ << std::flush;

    int report_status = 0;
    if (counts.done > 0) {
      Child report("report", options_.self_exe,
                   {"report", "--db", db_path_, "--sweep", sweep_.name, "--out", out_dir_},
                   STDERR_FILENO, SIGTERM);
      // The report takes seconds; a signal now only means "do not wait longer than it needs".
      report_status = report.Wait(milliseconds(600'000)).value_or(-1);
      if (report_status == 0) {
        err_ << "gpsfarm run: report written to " << (fs::path(out_dir_) / "index.html").string()
             << "\n";
      } else {
        err_ << "gpsfarm run: the report failed (status " << report_status
             << "); retry with: gpsfarm report --db " << db_path_ << " --sweep " << sweep_.name
             << " --out " << out_dir_ << "\n";
      }
    }
    if (counts.done != counts.total) {
      err_ << "gpsfarm run: " << counts.total - counts.done << " of " << counts.total
           << " jobs did not complete (reasons above)\n";
      return kExitIncomplete;
    }
    return report_status == 0 ? kExitOk : kExitIncomplete;
  }

  RunOptions options_;
  std::ostream& out_;
  std::ostream& err_;
  config::Sweep sweep_;
  int workers_ = 1;
  std::string db_path_, out_dir_, log_path_, endpoint_;
  int log_fd_ = -1;
  std::unique_ptr<Child> coordinator_;
  std::vector<std::unique_ptr<Child>> workers_running_;
};

}  // namespace

int RunEmbedded(const RunOptions& options, std::ostream& out, std::ostream& err) {
  EmbeddedRun run(options, out, err);
  return run.Run();
}

void AddRunCommand(CLI::App& app, int* exit_code) {
  static RunOptions options;
  static std::string workers = "0";
  CLI::App* command = app.add_subcommand(
      "run", "Run a whole sweep on this machine: coordinator, N workers, summary and report");
  command->add_option("sweep", options.sweep_path, "Sweep file (YAML)")->required();
  command->add_option("--workers", workers, "Local worker processes (default: number of cores)");
  command->add_option("--db", options.db_path, "Results store (default: <sweep name>.db)");
  command->add_option("--out", options.out_dir, "Report directory (default: <sweep name>-report)");
  client::AddDerivationOptions(command, &options.derivation);
  command
      ->add_option("--dashboard", options.dashboard,
                   std::string("Serve the live web dashboard on HOST:PORT (alone: ") +
                       kDefaultDashboard + "; port 0 picks a free one); the URL is printed")
      ->expected(0, 1);
  command->add_option("--dashboard-token-file", options.dashboard_token_file,
                      "File (mode 0600) with the token a non-loopback dashboard requires");
  command->add_flag("--dashboard-insecure", options.dashboard_insecure,
                    "Allow a non-loopback dashboard without a token (warns)");
  config::AddSweepLimitOptions(command, &options.limits);
  command->callback([command, exit_code] {
    if (command->count("--dashboard") > 0 && options.dashboard.empty()) {
      options.dashboard = kDefaultDashboard;
    }
    int count = 0;
    try {
      std::size_t used = 0;
      count = std::stoi(workers, &used);
      if (used != workers.size() || count < 0) throw std::invalid_argument(workers);
    } catch (const std::exception&) {
      std::cerr << "gpsfarm run: --workers: expected a count >= 1, got '" << workers << "'\n";
      *exit_code = kExitUsage;
      return;
    }
    options.workers = count;
    options.tty_progress = isatty(STDERR_FILENO) == 1;
    *exit_code = RunEmbedded(options, std::cout, std::cerr);
  });
}

}  // namespace gps::embedded
