#include "gps/embedded/run.h"

#include <fcntl.h>
#include <sys/file.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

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
#include <memory>
#include <optional>
#include <ostream>
#include <sstream>
#include <string>
#include <thread>
#include <tuple>
#include <vector>

#include "gps/client/client.h"
#include "gps/config/diagnostics.h"
#include "gps/config/sweep.h"
#include "gps/dashboard/dashboard.h"
#include "gps/farm/curve.h"
#include "slurm.h"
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
// The Slurm array's tasks are checked this often while the sweep runs (squeue is a controller RPC).
constexpr auto kArrayCheckPeriod = milliseconds(5'000);
// After scancel: how long the coordinator waits for the tasks to hand their jobs back and end
// (Slurm's KillWait is 30 s by default; the worker itself needs about a second).
constexpr auto kArrayStopTimeout = milliseconds(120'000);
// The workers' CURVE key pair in a --keys directory (docs/farm-guide.md, "Under Slurm").
constexpr const char* kWorkersKeyName = "slurm-workers";

// A run that ended with some work undone (the message was written to the progress stream).
Status Incomplete(std::string message) {
  return Status::Error(Status::Code::kIncomplete, std::move(message));
}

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

std::string Hostname() {
  char host[256] = {};
  gethostname(host, sizeof host - 1);
  return host;
}

// `tcp://0.0.0.0:P` (a bind on every interface) as an address others can connect to.
std::string ConnectableEndpoint(const std::string& endpoint) {
  const std::string any = "tcp://0.0.0.0:";
  if (endpoint.rfind(any, 0) == 0) return "tcp://" + Hostname() + ":" + endpoint.substr(any.size());
  return endpoint;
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

Status QueryStatus(const std::string& endpoint, const std::string& sweep,
                   const farm::CurveClientKeys& curve, farm::StatusReply* out) {
  farm::Envelope request;
  request.mutable_status()->set_sweep(sweep);
  farm::Envelope reply;
  if (Status s = client::Request(endpoint, request, kStatusTimeoutMs, &reply, curve); !s.ok()) {
    return s;
  }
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

  Status Run() {
    if (const Status s =
            config::LoadSweep(options_.sweep_path, options_.derivation, &sweep_, options_.limits);
        !s.ok()) {
      err_ << s.message();
      if (!s.message().empty() && s.message().back() != '\n') err_ << "\n";
      return Status::InvalidArgument(s.message());
    }
    if (options_.workers < 0)
      return Usage("--workers: must be >= 1 (or 0 for the number of cores)");
    if (options_.launcher != "local" && options_.launcher != "slurm") {
      return Usage("--launcher: expected local or slurm, got '" + options_.launcher + "'");
    }
    slurm_ = options_.launcher == "slurm";
    if (slurm_ && options_.workers == 0) {
      return Usage("--launcher slurm needs --workers N: the number of array tasks to submit");
    }
    if (slurm_ && options_.slurm.cpus_per_task < 1) return Usage("--cpus-per-task: must be >= 1");
    bind_ = !options_.bind.empty() ? options_.bind
            : slurm_               ? "tcp://" + Hostname() + ":*"
                                   : "tcp://127.0.0.1:*";
    if (!options_.keys_dir.empty()) {
      const fs::path keys = options_.keys_dir;
      if (const Status s =
              farm::LoadCurveClientKeys((keys / (std::string(kWorkersKeyName) + ".key")).string(),
                                        (keys / "coordinator.pub").string(), &curve_);
          !s.ok()) {
        return Usage("--keys " + options_.keys_dir + ": " + s.message() +
                     " (docs/farm-guide.md, \"Under Slurm\": coordinator.key/.pub, "
                     "slurm-workers.key/.pub and allowed/ with slurm-workers.pub)");
      }
    } else if (!farm::IsLoopbackEndpoint(bind_) && !options_.insecure) {
      return Usage("the coordinator would listen on " + bind_ +
                   ", which is not loopback: give --keys DIR (CURVE keys, docs/farm-guide.md "
                   "\"Under Slurm\") or --insecure, or --bind tcp://127.0.0.1:* if the "
                   "workers run on this machine");
    }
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
    Status status = RunFarm();
    close(log_fd_);
    return status;
  }

 private:
  Status Usage(const std::string& message) {
    err_ << "gpsfarm run: " << message << "\n";
    return Status::InvalidArgument(message);
  }

  Status RunFarm() {
    if (!StartCoordinator()) return Shutdown(Incomplete("the coordinator did not start"));
    if (Stopping()) return Interrupted();

    farm::Envelope submit;
    submit.mutable_submit()->set_sweep_text(sweep_.source_text);
    submit.mutable_submit()->set_source_name(options_.sweep_path);
    farm::Envelope reply;
    const Status sent = client::Request(endpoint_, submit, 30'000, &reply, curve_);
    if (!sent.ok() || !reply.has_submit_reply()) {
      err_ << "gpsfarm run: submitting the sweep failed: "
           << (sent.ok() ? "unexpected reply '" + farm::BodyName(reply) + "'" : sent.message())
           << "\n";
      return Shutdown(Incomplete("submitting the sweep failed"));
    }
    const farm::SubmitReply& submitted = reply.submit_reply();
    if (!submitted.ok()) {
      err_ << "gpsfarm run: the coordinator refused the sweep: " << submitted.error();
      if (submitted.error().empty() || submitted.error().back() != '\n') err_ << "\n";
      return Shutdown(
          Status::InvalidArgument("the coordinator refused the sweep: " + submitted.error()));
    }
    farm::StatusReply first;
    if (const Status s = QueryStatus(endpoint_, sweep_.name, curve_, &first); !s.ok()) {
      err_ << "gpsfarm run: status: " << s.message() << "\n";
      return Shutdown(Incomplete("status: " + s.message()));
    }
    const Progress start = ProgressOf(first);
    const int unfinished = start.jobs_running + start.jobs_queued;
    const int workers = slurm_ ? (unfinished > 0 ? workers_ : 0) : std::min(workers_, unfinished);
    err_ << "gpsfarm run: sweep " << sweep_.name << ": " << start.jobs_total << " jobs ("
         << submitted.new_jobs() << " new, " << start.jobs_done << " already done, " << unfinished
         << " to run); " << workers << (slurm_ ? " Slurm" : " local") << " workers; store "
         << db_path_ << "; log " << log_path_ << "\n";

    if (slurm_) {
      if (workers > 0) {
        if (Status status = SubmitArray(workers); !status.ok()) return Shutdown(status);
      }
    } else {
      for (int i = 0; i < workers; ++i) StartWorker(i);
    }
    Status farm_status = Watch(start);
    if (farm_status.code() == Status::Code::kInterrupted) return Interrupted();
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
        "coordinator", "--db", db_path_, "--bind", bind_, "--endpoint-file", endpoint_file.string(),
        // The same limits as the file was loaded with here.
        "--max-sweep-bytes", std::to_string(limits.file_bytes), "--max-yaml-depth",
        std::to_string(limits.yaml_depth), "--max-yaml-nodes", std::to_string(limits.yaml_nodes),
        "--max-experiments", std::to_string(limits.experiments), "--max-grid-points",
        std::to_string(limits.grid_points), "--max-jobs", std::to_string(limits.jobs)};
    // Local workers are on loopback, where a silent worker is a dead one: a short lease. Slurm's
    // workers keep the coordinator's default (60 s): they may be across a busy network.
    if (!slurm_) args.insert(args.end(), {"--lease-ms", kLeaseMs});
    if (!options_.keys_dir.empty()) {
      const fs::path keys = options_.keys_dir;
      args.insert(args.end(), {"--curve-secret", (keys / "coordinator.key").string(), "--allow",
                               (keys / "allowed").string()});
    } else if (options_.insecure) {
      args.push_back("--insecure");
    }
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
        endpoint_ = ConnectableEndpoint(endpoint_);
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

  // Submits the workers as one job array of the compiled-in batch script. Returns ok, or after a
  // message: kInvalidArgument when sbatch is missing or refuses (the store keeps the submitted
  // sweep: the same command continues), kIncomplete when it could not be run.
  Status SubmitArray(int tasks) {
    fs::path stem = fs::path(db_path_);
    stem.replace_extension();
    const fs::path logs = fs::absolute(stem.string() + "-slurm");
    std::error_code error;
    fs::create_directories(logs, error);
    if (error) {
      err_ << "gpsfarm run: cannot create " << logs.string() << ": " << error.message() << "\n";
      return Incomplete("cannot create " + logs.string() + ": " + error.message());
    }
    SlurmArraySpec spec;
    spec.job_name = "gpsfarm-" + sweep_.name;
    spec.tasks = tasks;
    spec.cpus_per_task = options_.slurm.cpus_per_task;
    spec.partition = options_.slurm.partition;
    spec.account = options_.slurm.account;
    spec.time = options_.slurm.time;
    spec.extra_options = options_.slurm.sbatch_options;
    spec.output = (logs / "worker-%A_%a.log").string();
    std::error_code ignored;
    const fs::path self = fs::canonical(options_.self_exe, ignored);
    spec.environment = {"GPSFARM_COORDINATOR=" + endpoint_,
                        "GPSFARM=" + (self.empty() ? options_.self_exe : self.string())};
    if (!options_.keys_dir.empty()) {
      const fs::path keys = fs::absolute(options_.keys_dir);
      spec.environment.push_back("GPSFARM_CURVE_SECRET=" +
                                 (keys / (std::string(kWorkersKeyName) + ".key")).string());
      spec.environment.push_back("GPSFARM_SERVER_KEY=" + (keys / "coordinator.pub").string());
    }
    const Status s = SubmitWorkerArray(spec, &array_job_);
    if (!s.ok()) {
      err_ << "gpsfarm run: --launcher slurm: " << s.message()
           << (s.code() == Status::Code::kNotFound
                   ? " (run it where Slurm's commands are: a login node of the cluster)"
                   : "")
           << "\ngpsfarm run: nothing was lost: the store " << db_path_
           << " keeps the submitted sweep; run again to continue:\n  " << RerunCommand() << "\n";
      const bool usage =
          s.code() == Status::Code::kNotFound || s.code() == Status::Code::kInvalidArgument;
      return usage ? Status::InvalidArgument(s.message()) : Incomplete(s.message());
    }
    err_ << "gpsfarm run: Slurm job array " << array_job_ << ": " << tasks << " tasks of "
         << spec.cpus_per_task << " CPU" << (spec.cpus_per_task == 1 ? "" : "s")
         << " (one job slot per CPU) connecting to " << endpoint_ << "; their logs "
         << (logs / "worker-<array>_<task>.log").string() << "\n"
         << std::flush;
    return Status::Ok();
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
  // farm broke. Returns ok (ended), kInterrupted or kIncomplete.
  Status Watch(const Progress& start) {
    const auto started = Clock::now();
    auto last_status = Clock::now() - kStatusPeriod;
    auto last_plain_line = Clock::now();
    Progress now = start;
    int restarts_left = 3 * static_cast<int>(workers_running_.size());
    auto last_array_check = Clock::now();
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
        return Status::Error(Status::Code::kInterrupted, "interrupted");
      }
      if (!coordinator_->running()) {
        end_line();
        err_ << "gpsfarm run: the coordinator exited with status " << *coordinator_->Poll() << " ("
             << log_path_ << "):\n"
             << Tail(log_path_, 10);
        return Incomplete("the coordinator exited");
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
          return Incomplete("workers keep dying");
        }
        workers_running_[i].reset();
        StartWorker(static_cast<int>(i));
        std::swap(workers_running_[i], workers_running_.back());
        workers_running_.pop_back();
      }
      if (!array_job_.empty() && Clock::now() - last_array_check >= kArrayCheckPeriod) {
        last_array_check = Clock::now();
        int tasks = -1;
        // squeue failing (a busy controller) is not the array ending: checked again next period.
        if (ArrayTasksLeft(array_job_, &tasks).ok() && tasks == 0) {
          farm::StatusReply reply;
          if (QueryStatus(endpoint_, sweep_.name, curve_, &reply).ok()) now = ProgressOf(reply);
          if (!now.finished()) {
            end_line();
            err_ << "gpsfarm run: the Slurm job array " << array_job_
                 << " has no tasks left (cancelled, failed or at their time limit) with "
                 << now.jobs_running + now.jobs_queued
                 << " jobs unfinished; the tasks' logs say why\n";
            array_job_.clear();
            return Incomplete("the Slurm job array has no tasks left");
          }
        }
      }
      if (Clock::now() - last_status >= kStatusPeriod) {
        last_status = Clock::now();
        farm::StatusReply reply;
        if (const Status s = QueryStatus(endpoint_, sweep_.name, curve_, &reply); s.ok()) {
          now = ProgressOf(reply);
          if (now.finished()) {
            draw(/*force_plain=*/true);
            end_line();
            return Status::Ok();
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

  // Workers first (SIGTERM: running jobs are handed back at once), then the coordinator, so the
  // hand-backs are committed before the store closes.
  void StopWorkers() {
    if (!array_job_.empty()) StopArray();
    for (auto& worker : workers_running_) worker->Signal(SIGTERM);
    for (auto& worker : workers_running_) {
      if (!worker->Wait(milliseconds(15'000))) {
        err_ << "gpsfarm run: worker " << worker->name() << " did not stop; killing it\n";
        worker->Signal(SIGKILL);
        worker->Wait(milliseconds(5'000));
      }
    }
    workers_running_.clear();
  }

  // scancel, then wait (bounded) until Slurm lists no task of the array: the coordinator is still up
  // to take the hand-backs.
  void StopArray() {
    if (const Status s = CancelArray(array_job_); !s.ok()) {
      err_ << "gpsfarm run: " << s.message() << "; cancel it yourself: scancel " << array_job_
           << "\n";
      array_job_.clear();
      return;
    }
    err_ << "gpsfarm run: cancelled the Slurm job array " << array_job_
         << "; waiting for its tasks to end (running jobs are handed back)\n"
         << std::flush;
    const auto deadline = Clock::now() + kArrayStopTimeout;
    int tasks = -1;
    while (Clock::now() < deadline) {
      if (ArrayTasksLeft(array_job_, &tasks).ok() && tasks == 0) break;
      std::this_thread::sleep_for(milliseconds(500));
    }
    if (tasks != 0) {
      err_ << "gpsfarm run: Slurm still lists tasks of " << array_job_ << " after "
           << kArrayStopTimeout.count() / 1000
           << " s; their jobs return to the queue when their leases expire\n";
    }
    array_job_.clear();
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

  Status Shutdown(Status status) {
    StopWorkers();
    StopCoordinator();
    return status;
  }

  std::string RerunCommand() const {
    std::string command = "gpsfarm run " + options_.sweep_path;
    if (options_.workers > 0) command += " --workers " + std::to_string(options_.workers);
    if (!options_.db_path.empty()) command += " --db " + options_.db_path;
    if (!options_.out_dir.empty()) command += " --out " + options_.out_dir;
    if (!options_.dashboard.empty()) command += " --dashboard " + options_.dashboard;
    if (slurm_) {
      const SlurmLaunchOptions& slurm = options_.slurm;
      command += " --launcher slurm";
      if (slurm.cpus_per_task != 1) {
        command += " --cpus-per-task " + std::to_string(slurm.cpus_per_task);
      }
      if (!slurm.partition.empty()) command += " --partition " + slurm.partition;
      if (!slurm.account.empty()) command += " --account " + slurm.account;
      if (!slurm.time.empty()) command += " --time " + slurm.time;
      for (const std::string& option : slurm.sbatch_options) {
        command += " --sbatch-option=" + option;
      }
    }
    if (!options_.bind.empty()) command += " --bind '" + options_.bind + "'";
    if (!options_.keys_dir.empty()) command += " --keys " + options_.keys_dir;
    if (options_.insecure) command += " --insecure";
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

  Status Interrupted() {
    const int signal = g_stop_signal.load();
    err_ << "gpsfarm run: " << (signal == SIGTERM ? "SIGTERM" : "interrupted") << ": stopping the "
         << (array_job_.empty() ? "workers" : "Slurm job array " + array_job_)
         << " (running jobs are handed back) and the coordinator\n";
    StopWorkers();
    StopCoordinator();
    SummaryCounts counts;
    std::ostringstream ignored;
    if (fs::exists(db_path_) && WriteSummary(db_path_, sweep_, ignored, &counts).ok()) {
      err_ << "gpsfarm run: " << counts.done << " of " << counts.total
           << " jobs done and stored in " << db_path_ << ".\n";
    }
    err_ << "gpsfarm run: to continue where it stopped (done jobs are not rerun), run again:\n  "
         << RerunCommand() << "\n";
    return Status::Error(Status::Code::kInterrupted, signal == SIGTERM ? "SIGTERM" : "interrupted");
  }

  Status Finish(Status farm_status) {
    StopWorkers();
    if (!options_.dashboard.empty() && farm_status.ok()) {
      const auto until = Clock::now() + kDashboardLinger;
      while (!Stopping() && Clock::now() < until) std::this_thread::sleep_for(kTick);
    }
    const bool coordinator_ok = StopCoordinator();
    if (!farm_status.ok()) {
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
        return Incomplete("summary: " + s.message());
      }
    } catch (const std::exception& e) {
      err_ << "gpsfarm run: summary: " << e.what() << "\n";
      return Incomplete(std::string("summary: ") + e.what());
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
      return Incomplete(std::to_string(counts.total - counts.done) + " of " +
                        std::to_string(counts.total) + " jobs did not complete");
    }
    if (report_status != 0) {
      return Incomplete("the report failed (status " + std::to_string(report_status) + ")");
    }
    return Status::Ok();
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
  bool slurm_ = false;
  std::string bind_;             ///< the coordinator's --bind
  farm::CurveClientKeys curve_;  ///< this process as a client (--keys); disabled without
  std::string array_job_;        ///< the submitted Slurm job array, until it is cancelled
};

}  // namespace

Status RunEmbedded(const RunOptions& options, std::ostream& out, std::ostream& err) {
  EmbeddedRun run(options, out, err);
  return run.Run();
}

}  // namespace gps::embedded
