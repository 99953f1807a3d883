#pragma once

// What the farm benchmarks (farm_bench, scale_bench) share: child processes with their CPU time,
// a temporary directory, a real `gpsfarm coordinator` on a fresh store, read-only row counts of
// the store, and a synthetic IterationResult of a configuration's shape.

#include <fcntl.h>
#include <sqlite3.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <optional>
#include <random>
#include <sstream>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include "proto/farm.pb.h"

namespace gps::bench {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;
using std::chrono::milliseconds;

// ---- interruption ------------------------------------------------------------------------------

// Set by SIGINT / SIGTERM so that every wait loop ends, and the destructors stop the coordinator
// and remove the temporary directory.
inline std::atomic<bool> g_interrupted{false};
extern "C" inline void FarmBenchOnSignal(int) { g_interrupted.store(true); }

inline void InstallInterruptHandlers() {
  std::signal(SIGINT, FarmBenchOnSignal);
  std::signal(SIGTERM, FarmBenchOnSignal);
}

inline void ThrowIfInterrupted() {
  if (g_interrupted.load()) throw std::runtime_error("interrupted");
}

inline double Seconds(Clock::duration d) { return std::chrono::duration<double>(d).count(); }

inline std::string ReadFile(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

inline std::string LastLines(const std::string& text, std::size_t count) {
  std::vector<std::string> lines;
  std::istringstream in(text);
  for (std::string line; std::getline(in, line);) lines.push_back(line);
  std::string out;
  for (std::size_t i = lines.size() > count ? lines.size() - count : 0; i < lines.size(); ++i) {
    out += lines[i] + '\n';
  }
  return out;
}

// CPU seconds (user + system) of this process so far.
inline double ProcessCpuSeconds() {
  timespec t{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t);
  return static_cast<double>(t.tv_sec) + 1e-9 * static_cast<double>(t.tv_nsec);
}

// ---- child processes and the temporary directory -----------------------------------------------

// `argv[0] argv[1..]` as a child process, stdin from /dev/null, stdout and stderr appended to
// `log`. A child still running when the object dies is stopped (SIGTERM, then SIGKILL).
class ChildProcess {
 public:
  ChildProcess(std::vector<std::string> argv, const fs::path& log) : argv_(std::move(argv)) {
    std::vector<char*> args;
    for (std::string& a : argv_) args.push_back(a.data());
    args.push_back(nullptr);
    const std::string log_path = log.string();  // nothing but async-signal-safe calls after fork
    pid_ = fork();
    if (pid_ < 0) throw std::runtime_error("fork failed");
    if (pid_ == 0) {
      const int in = open("/dev/null", O_RDONLY);
      const int out = open(log_path.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
      if (in >= 0) dup2(in, 0);
      if (out >= 0) {
        dup2(out, 1);
        dup2(out, 2);
      }
      execv(args[0], args.data());
      _exit(127);
    }
  }
  ~ChildProcess() { Stop(milliseconds(5'000)); }
  ChildProcess(const ChildProcess&) = delete;
  ChildProcess& operator=(const ChildProcess&) = delete;

  pid_t pid() const { return pid_; }

  // The exit status (128 + signal if killed) once the child has ended.
  std::optional<int> Poll() {
    int status = 0;
    if (!exit_status_ && waitpid(pid_, &status, WNOHANG) == pid_) {
      exit_status_ = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
    }
    return exit_status_;
  }

  // Waits at most `timeout` for the child to end.
  std::optional<int> Wait(milliseconds timeout) {
    const Clock::time_point deadline = Clock::now() + timeout;
    while (!Poll() && Clock::now() < deadline) std::this_thread::sleep_for(milliseconds(1));
    return Poll();
  }

  // SIGTERM, then SIGKILL if the child has not ended after `grace`. Returns the exit status.
  int Stop(milliseconds grace) {
    if (const auto status = Poll()) return *status;
    kill(pid_, SIGTERM);
    if (const auto status = Wait(grace)) return *status;
    kill(pid_, SIGKILL);
    return Wait(milliseconds(60'000)).value_or(-1);
  }

  // User plus system CPU seconds so far (Linux /proc/PID/stat, fields 14 and 15).
  double CpuSeconds() const {
    const std::string stat = ReadFile("/proc/" + std::to_string(pid_) + "/stat");
    const std::size_t name_end = stat.rfind(')');
    if (name_end == std::string::npos) return std::nan("");
    std::istringstream fields(stat.substr(name_end + 2));  // from field 3, the state
    std::string skipped;
    for (int field = 3; field <= 13; ++field) fields >> skipped;
    long long user_ticks = 0, system_ticks = 0;
    fields >> user_ticks >> system_ticks;
    const double ticks_per_second = static_cast<double>(sysconf(_SC_CLK_TCK));
    return static_cast<double>(user_ticks + system_ticks) / ticks_per_second;
  }

 private:
  std::vector<std::string> argv_;
  pid_t pid_ = -1;
  std::optional<int> exit_status_;
};

// A fresh directory under `parent`, removed with everything in it unless `keep`.
class TempDir {
 public:
  TempDir(const fs::path& parent, bool keep, const char* prefix = "farm_bench") : keep_(keep) {
    std::string pattern = (parent / (std::string(prefix) + ".XXXXXX")).string();
    if (mkdtemp(pattern.data()) == nullptr) {
      throw std::runtime_error("cannot create a temporary directory in " + parent.string());
    }
    path_ = pattern;
  }
  ~TempDir() {
    if (keep_) {
      std::fprintf(stderr, "kept %s\n", path_.c_str());
      return;
    }
    std::error_code ignored;
    fs::remove_all(path_, ignored);
  }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;

  const fs::path& path() const { return path_; }

 private:
  fs::path path_;
  bool keep_;
};

// ---- the coordinator ----------------------------------------------------------------------------

// A real `gpsfarm coordinator` on the store `dir`/bench.db, bound to a free loopback port, with
// `extra` arguments; with `dashboard` it also serves the web dashboard on a free loopback port.
class Coordinator {
 public:
  Coordinator(const std::string& gpsfarm, const fs::path& dir, bool dashboard = false,
              const std::vector<std::string>& extra = {})
      : db_(dir / "bench.db"),
        log_(dir / "coordinator.log"),
        process_(Args(gpsfarm, dir, dashboard, extra), log_) {
    endpoint_ = WaitForLine(dir / "endpoint");
    if (dashboard) dashboard_url_ = WaitForLine(dir / "dashboard");
  }

  const std::string& endpoint() const { return endpoint_; }
  const std::string& dashboard_url() const { return dashboard_url_; }
  const fs::path& db() const { return db_; }
  pid_t pid() const { return process_.pid(); }
  double CpuSeconds() const { return process_.CpuSeconds(); }
  std::string LogTail() const { return LastLines(ReadFile(log_), 12); }
  std::optional<int> Poll() { return process_.Poll(); }

  // SIGTERM and wait; an exit status other than 0 is an error.
  void Stop() {
    if (const int status = process_.Stop(milliseconds(10'000)); status != 0) {
      throw std::runtime_error("the coordinator exited with status " + std::to_string(status));
    }
  }

 private:
  static std::vector<std::string> Args(const std::string& gpsfarm, const fs::path& dir,
                                       bool dashboard, const std::vector<std::string>& extra) {
    std::vector<std::string> args = {gpsfarm,
                                     "coordinator",
                                     "--db",
                                     (dir / "bench.db").string(),
                                     "--bind",
                                     "tcp://127.0.0.1:*",
                                     "--endpoint-file",
                                     (dir / "endpoint").string()};
    if (dashboard) {
      args.insert(args.end(),
                  {"--http", "127.0.0.1:0", "--http-url-file", (dir / "dashboard").string()});
    }
    args.insert(args.end(), extra.begin(), extra.end());
    return args;
  }

  std::string WaitForLine(const fs::path& file) {
    const Clock::time_point deadline = Clock::now() + std::chrono::seconds(20);
    while (Clock::now() < deadline) {
      ThrowIfInterrupted();
      std::string line;
      if (std::ifstream in(file); in && std::getline(in, line) && !line.empty()) return line;
      if (const auto status = process_.Poll()) {
        throw std::runtime_error("the coordinator exited with status " + std::to_string(*status) +
                                 " before listening:\n" + LogTail());
      }
      std::this_thread::sleep_for(milliseconds(10));
    }
    throw std::runtime_error("the coordinator wrote no " + file.filename().string() +
                             " file within 20 s:\n" + LogTail());
  }

  fs::path db_;
  fs::path log_;
  ChildProcess process_;
  std::string endpoint_;
  std::string dashboard_url_;
};

// ---- the store, read-only -----------------------------------------------------------------------

// Queries of a results store through a read-only connection.
class StoreReader {
 public:
  explicit StoreReader(const fs::path& db) {
    const std::string uri = "file:" + db.string() + "?mode=ro";
    if (sqlite3_open_v2(uri.c_str(), &db_, SQLITE_OPEN_READONLY | SQLITE_OPEN_URI, nullptr) !=
        SQLITE_OK) {
      const std::string why = db_ != nullptr ? sqlite3_errmsg(db_) : "out of memory";
      sqlite3_close(db_);
      throw std::runtime_error("cannot open " + uri + ": " + why);
    }
    sqlite3_busy_timeout(db_, 5'000);
  }
  ~StoreReader() { sqlite3_close(db_); }
  StoreReader(const StoreReader&) = delete;
  StoreReader& operator=(const StoreReader&) = delete;

  std::int64_t Count(const std::string& table, const std::string& where = "") {
    const std::string sql =
        "SELECT count(*) FROM " + table + (where.empty() ? "" : " WHERE " + where);
    sqlite3_stmt* statement = nullptr;
    std::int64_t count = -1;
    if (sqlite3_prepare_v2(db_, sql.c_str(), -1, &statement, nullptr) == SQLITE_OK &&
        sqlite3_step(statement) == SQLITE_ROW) {
      count = sqlite3_column_int64(statement, 0);
    }
    sqlite3_finalize(statement);
    if (count < 0) throw std::runtime_error(sql + ": " + sqlite3_errmsg(db_));
    return count;
  }

  // How attempt `attempt` of job `job_hex` ended and when (ms since the epoch); nullopt while it
  // runs (or if there is no such attempt).
  std::optional<std::pair<std::string, std::int64_t>> AttemptEnd(const std::string& job_hex,
                                                                 int attempt) {
    static const char* kSql =
        "SELECT a.outcome, a.ended_ms FROM attempts a JOIN jobs j ON j.job_id = a.job_id "
        "WHERE j.job_hex = ?1 AND a.attempt = ?2 AND a.ended_ms IS NOT NULL";
    sqlite3_stmt* statement = nullptr;
    if (sqlite3_prepare_v2(db_, kSql, -1, &statement, nullptr) != SQLITE_OK) {
      throw std::runtime_error(std::string("attempts query: ") + sqlite3_errmsg(db_));
    }
    sqlite3_bind_text(statement, 1, job_hex.c_str(), -1, SQLITE_TRANSIENT);
    sqlite3_bind_int(statement, 2, attempt);
    std::optional<std::pair<std::string, std::int64_t>> out;
    if (sqlite3_step(statement) == SQLITE_ROW) {
      out.emplace(reinterpret_cast<const char*>(sqlite3_column_text(statement, 0)),
                  sqlite3_column_int64(statement, 1));
    }
    sqlite3_finalize(statement);
    return out;
  }

 private:
  sqlite3* db_ = nullptr;
};

// ---- the shape of one iteration -----------------------------------------------------------------

// An iteration's shape: the defaults of proto/experiment.proto are the thesis's (M = 4 conditions
// of N = 5 samples, 8 held-out conditions, T = 80 steps per distance curve).
struct IterationShape {
  int conditions = 4;             // M
  int samples_per_condition = 5;  // N
  int held_out = 8;
  int steps = 80;  // values per distance curve

  int trajectories() const { return conditions * samples_per_condition + conditions + held_out; }
};

// The phases an iteration reports seconds for (gps::mdgps::Phase).
inline constexpr const char* kPhases[] = {"setup",     "sample", "cost",   "dynamics", "policy_fit",
                                          "step_size", "c_step", "s_step", "evaluate"};
inline constexpr int kPhaseCount = static_cast<int>(sizeof kPhases / sizeof kPhases[0]);

// The store's per-iteration tables and how many rows one iteration adds to each
// (docs/store-schema.md): one row holding the message; the per-trajectory tables hold only the
// iterations of stores written by schema 1 and 2 (78 rows per iteration of this shape).
inline constexpr const char* kResultTables[] = {"iterations", "trajectory_costs", "condition_stats",
                                                "phase_seconds", "trajectory_distances"};
inline std::vector<std::int64_t> RowsPerIteration(const IterationShape&) { return {1, 0, 0, 0, 0}; }

inline farm::DistanceCurve SyntheticCurve(std::mt19937& rng, int steps) {
  std::uniform_real_distribution<double> start(0.5, 3.5);
  std::normal_distribution<double> noise(0.0, 0.01);
  const double d0 = start(rng);
  farm::DistanceCurve curve;
  curve.mutable_distance_m()->Reserve(steps);
  for (int t = 0; t < steps; ++t) {
    curve.add_distance_m(std::abs(d0 * std::exp(-t / 15.0) + noise(rng)));
  }
  return curve;
}

// One iteration as a worker reports it (every field worker/results fills), with plausible values;
// `iteration` is left for the caller to set.
inline farm::IterationResult SyntheticIteration(std::mt19937& rng, const IterationShape& shape) {
  std::lognormal_distribution<double> cost(6.0, 0.5);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  farm::IterationResult r;
  r.set_sampler("sub");
  r.set_anchor("sub");
  for (int c = 0; c < shape.conditions; ++c) {
    farm::ConditionResult* condition = r.add_conditions();
    for (int n = 0; n < shape.samples_per_condition; ++n) {
      condition->add_sample_cost(cost(rng));
      condition->add_sample_unstable(false);
      *condition->add_sample_distance() = SyntheticCurve(rng, shape.steps);
    }
    condition->set_policy_cost(cost(rng));
    *condition->mutable_policy_distance() = SyntheticCurve(rng, shape.steps);
    const double step_mult = 0.5 + unit(rng);
    condition->set_step_mult(step_mult);
    condition->set_epsilon(0.1 * shape.steps * step_mult);
    condition->set_eta(10.0 * unit(rng));
    condition->set_kl(0.1 * shape.steps * step_mult * (0.9 + 0.2 * unit(rng)));
    condition->set_predicted_improvement(100.0 * unit(rng));
    condition->set_actual_improvement(100.0 * unit(rng));
    condition->set_predicted_cost(cost(rng));
    condition->set_dual_converged(true);
    condition->set_dual_iterations(static_cast<int>(5 + 10 * unit(rng)));
    condition->set_pd_fixes(0);
    condition->set_dynamics_repairs(0);
    condition->set_c_step_status("converged");
  }
  for (int h = 0; h < shape.held_out; ++h) {
    farm::HeldOutResult* held_out = r.add_test();
    held_out->set_cost(cost(rng));
    *held_out->mutable_distance() = SyntheticCurve(rng, shape.steps);
  }
  r.set_s_step(true);
  r.set_s_step_loss_before(50.0 * unit(rng));
  r.set_s_step_loss_after(r.s_step_loss_before() * 0.8);
  for (int d = 0; d < 4; ++d) r.add_policy_variance(0.1 * unit(rng));
  for (const char* phase : kPhases) {
    farm::PhaseSeconds* seconds = r.add_seconds();
    seconds->set_phase(phase);
    seconds->set_seconds(unit(rng));
  }
  return r;
}

}  // namespace gps::bench
