#pragma once

// Helpers of the tests that run the real `gpsfarm` binary as coordinators, workers and `run`
// processes: a child process with its output in a log file, a bounded poll, and exact read-only
// queries of a results store (to compare what crashes and restarts leave behind, bit for bit).

#include <fcntl.h>
#include <signal.h>
#include <sqlite3.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <gtest/gtest.h>

namespace gps::testing {

/// A child process `binary args...`, optionally started in `cwd`, stdout and stderr appended to
/// `log`. Killed (SIGKILL) on destruction if still running.
class ChildProcess {
 public:
  ChildProcess(const std::string& binary, const std::vector<std::string>& args,
               const std::filesystem::path& log, const std::filesystem::path& cwd = {})
      : log_(log) {
    std::vector<std::string> storage = {binary};
    storage.insert(storage.end(), args.begin(), args.end());
    std::vector<char*> argv;
    for (std::string& a : storage) argv.push_back(a.data());
    argv.push_back(nullptr);
    pid_ = fork();
    if (pid_ == 0) {
      if (!cwd.empty() && chdir(cwd.c_str()) != 0) _exit(126);
      const int fd = open(log.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
      dup2(fd, 1);
      dup2(fd, 2);
      execv(argv[0], argv.data());
      _exit(127);
    }
  }
  ~ChildProcess() {
    if (running()) {
      Signal(SIGKILL);
      Wait(5000);
    }
  }
  ChildProcess(const ChildProcess&) = delete;
  ChildProcess& operator=(const ChildProcess&) = delete;

  void Signal(int signal) const { kill(pid_, signal); }
  bool running() const { return pid_ > 0 && !exited_; }
  pid_t pid() const { return pid_; }
  /// Exit status (128 + signal if killed), or −1 if still running after `timeout_ms`.
  int Wait(int timeout_ms) {
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(timeout_ms);
    while (!exited_) {
      int status = 0;
      if (waitpid(pid_, &status, WNOHANG) == pid_) {
        exited_ = true;
        status_ = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
        break;
      }
      if (std::chrono::steady_clock::now() > deadline) return -1;
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    return status_;
  }
  std::string Log() const {
    std::ifstream f(log_);
    std::ostringstream s;
    s << f.rdbuf();
    return s.str();
  }

 private:
  std::filesystem::path log_;
  pid_t pid_ = -1;
  bool exited_ = false;
  int status_ = -1;
};

/// Polls `done` every 20 ms for at most `timeout_ms`; the final answer of `done`.
inline bool WaitFor(const std::function<bool()>& done, int timeout_ms) {
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(timeout_ms);
  while (std::chrono::steady_clock::now() < deadline) {
    if (done()) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  return done();
}

/// Whether a query against a store that does not exist (yet) or has no tables (yet) is a test
/// failure or just no rows (a store the coordinator is still creating).
enum class MissingStore { kFails, kNoRows };

/// One SQL query on a read-only connection; each row as its columns' exact text (REALs as hex
/// floats, BLOBs as hex), joined by '|'.
inline std::vector<std::string> QueryStore(const std::filesystem::path& db_path,
                                           const std::string& sql,
                                           MissingStore missing = MissingStore::kFails) {
  std::vector<std::string> rows;
  if (missing == MissingStore::kNoRows && !std::filesystem::exists(db_path)) return rows;
  sqlite3* db = nullptr;
  const std::string uri = "file:" + db_path.string() + "?mode=ro";
  if (sqlite3_open_v2(uri.c_str(), &db, SQLITE_OPEN_READONLY | SQLITE_OPEN_URI, nullptr) !=
      SQLITE_OK) {
    sqlite3_close(db);
    return rows;
  }
  sqlite3_busy_timeout(db, 5000);
  sqlite3_stmt* statement = nullptr;
  if (sqlite3_prepare_v2(db, sql.c_str(), -1, &statement, nullptr) != SQLITE_OK) {
    if (missing == MissingStore::kFails) ADD_FAILURE() << sqlite3_errmsg(db) << " in " << sql;
    sqlite3_close(db);
    return rows;
  }
  while (sqlite3_step(statement) == SQLITE_ROW) {
    std::string row;
    for (int c = 0; c < sqlite3_column_count(statement); ++c) {
      if (c > 0) row += '|';
      char text[64];
      switch (sqlite3_column_type(statement, c)) {
        case SQLITE_INTEGER: row += std::to_string(sqlite3_column_int64(statement, c)); break;
        case SQLITE_FLOAT:
          std::snprintf(text, sizeof text, "%a", sqlite3_column_double(statement, c));
          row += text;
          break;
        case SQLITE_NULL: row += "NULL"; break;
        case SQLITE_BLOB: {
          const auto* bytes = static_cast<const unsigned char*>(sqlite3_column_blob(statement, c));
          for (int i = 0; i < sqlite3_column_bytes(statement, c); ++i) {
            std::snprintf(text, sizeof text, "%02x", bytes[i]);
            row += text;
          }
          break;
        }
        default: row += reinterpret_cast<const char*>(sqlite3_column_text(statement, c));
      }
    }
    rows.push_back(row);
  }
  sqlite3_finalize(statement);
  sqlite3_close(db);
  return rows;
}

/// The first column of the first row as an integer, −1 if there is no row.
inline int QueryStoreInt(const std::filesystem::path& db, const std::string& sql,
                         MissingStore missing = MissingStore::kFails) {
  const auto rows = QueryStore(db, sql, missing);
  return rows.empty() ? -1 : std::stoi(rows[0]);
}

/// Everything deterministic the store holds for the completing attempts of done jobs, by job id
/// (attempt numbers, worker names and wall times excluded): what must not depend on crashes,
/// interruptions or on how the farm was started.
inline std::vector<std::string> FinalStoreRows(const std::filesystem::path& db,
                                               MissingStore missing = MissingStore::kFails) {
  std::vector<std::string> all;
  for (const std::string& sql :
       {std::string(
            "SELECT j.job_hex, i.iteration, i.sampler, i.anchor, i.sample_count, "
            "i.sample_unstable, i.policy_unstable, i.test_unstable, i.step_mult, "
            "i.predicted_improvement, i.actual_improvement, i.demonstration_cost, i.s_step, "
            "i.s_step_loss_before, i.s_step_loss_after FROM jobs j JOIN iterations i "
            "ON i.job_id = j.job_id AND i.attempt = j.current_attempt WHERE j.state = "
            "'done' ORDER BY 1, 2"),
        std::string("SELECT j.job_hex, c.iteration, c.kind, c.idx, c.cost FROM jobs j JOIN "
                    "trajectory_costs c ON c.job_id = j.job_id AND c.attempt = "
                    "j.current_attempt WHERE j.state = 'done' ORDER BY 1, 2, 3, 4"),
        std::string("SELECT j.job_hex, s.iteration, s.condition_index, s.epsilon, s.eta, s.kl, "
                    "s.step_mult, s.predicted_improvement, s.actual_improvement, "
                    "s.predicted_cost, s.dual_converged, s.dual_iterations, s.pd_fixes, "
                    "s.dynamics_repairs, s.c_step_status "
                    "FROM jobs j JOIN condition_stats s ON s.job_id = j.job_id AND s.attempt = "
                    "j.current_attempt WHERE j.state = 'done' ORDER BY 1, 2, 3"),
        std::string("SELECT j.job_hex, d.iteration, d.kind, d.idx, d.distances FROM jobs j "
                    "JOIN trajectory_distances d ON d.job_id = j.job_id AND d.attempt = "
                    "j.current_attempt WHERE j.state = 'done' ORDER BY 1, 2, 3, 4")}) {
    for (std::string& row : QueryStore(db, sql, missing)) all.push_back(std::move(row));
  }
  return all;
}

/// A sweep file of small real MD-GPS jobs (a short horizon, 3 samples on 2 training conditions,
/// 5 pre-training rollouts): CTRL and, unless `only_control`, RANDOM (random sub-policies), each
/// for `seeds` seeds. A job takes about a second per few iterations on these machines.
struct TinySweep {
  std::string name = "tiny";
  int seeds = 2;
  int iterations = 4;
  int policy_iterations = 50;
  int held_out = 2;  ///< held-out conditions; changing it changes every job id
  bool only_control = false;
};

inline std::string TinySweepText(const TinySweep& sweep) {
  std::string text =
      "name: " + sweep.name + "\nseeds: " + std::to_string(sweep.seeds) +
      "\ndefaults:\n  iterations: " + std::to_string(sweep.iterations) +
      "\n  policy.iterations: " + std::to_string(sweep.policy_iterations) +
      "\n  conditions.training: 2\n  conditions.held_out: " + std::to_string(sweep.held_out) +
      "\n  samples_per_condition: 3\n  plant.horizon_steps: 40\n"
      "  pretraining.global_policy.rollouts: 5\n"
      "  pretraining.dynamics.rollouts: 5\nexperiments:\n  CTRL: {}\n";
  if (!sweep.only_control) {
    text += "  RANDOM:\n    set:\n      demonstrations.sub_policy.kind: random\n";
  }
  return text;
}

/// Waits until `worker` runs an attempt with at least one stored iteration (mid-job); its job id,
/// or empty if none within `timeout_ms`.
inline std::string WaitForJobMidRun(const std::filesystem::path& db, const std::string& worker,
                                    int timeout_ms = 60'000) {
  std::string job;
  WaitFor(
      [&] {
        const std::vector<std::string> rows = QueryStore(
            db,
            "SELECT a.job_id FROM attempts a JOIN iterations i ON i.job_id = a.job_id AND "
            "i.attempt = a.attempt WHERE a.outcome = 'running' AND a.worker = '" +
                worker + "' LIMIT 1",
            MissingStore::kNoRows);
        job = rows.empty() ? std::string() : rows.front();
        return !job.empty();
      },
      timeout_ms);
  return job;
}

}  // namespace gps::testing
