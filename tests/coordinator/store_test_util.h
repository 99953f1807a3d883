#pragma once

// Helpers shared by the store tests: a temporary directory per test, deterministic iteration
// records, a small sweep, and raw read-only SQL against the file (what a user's sqlite3 shell sees).

#include <sqlite3.h>
#include <stdlib.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "gps/store/results_store.h"

namespace gps::store::testing {

/// A fresh directory under the test temp dir, removed with everything in it at scope exit.
class TempDir {
 public:
  TempDir() {
    std::string pattern = ::testing::TempDir() + "gps_store_XXXXXX";
    char* made = mkdtemp(pattern.data());
    EXPECT_NE(made, nullptr);
    path_ = pattern;
  }
  ~TempDir() { std::filesystem::remove_all(path_); }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  std::string File(const std::string& name) const { return path_ + "/" + name; }

 private:
  std::string path_;
};

inline std::string ReadBytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

/// A deterministic record: values are simple functions of (iteration, salt) so a reader can check
/// every field. `trajectories` sample costs, 4 policy, 8 test, 4 conditions, `curves` distance curves.
inline IterationRecord MakeRecord(int iteration, int salt = 0, int trajectories = 20,
                                  int curves = 2, int steps = 81) {
  IterationRecord r;
  r.iteration = iteration;
  r.sampler = iteration % 2 == 0 ? "global" : "sub";
  r.anchor = "sub";
  for (int i = 0; i < trajectories; ++i)
    r.sample_cost.push_back(100.0 * iteration + i + 0.25 * salt);
  r.sample_unstable = std::min(iteration % 3, trajectories);
  for (int i = 0; i < 4; ++i) r.policy_cost.push_back(10.0 * iteration + i);
  r.policy_unstable = 1;
  for (int i = 0; i < 8; ++i) r.test_cost.push_back(20.0 * iteration + i);
  r.test_unstable = 0;
  r.step_mult = 1.0 + 0.5 * iteration;
  for (int c = 0; c < 4; ++c) {
    ConditionRecord cr;
    cr.epsilon = 0.1 * (c + 1);
    cr.eta = iteration + c;
    cr.kl = 0.09 * (c + 1);
    cr.step_mult = 1.0 + 0.5 * iteration + 0.125 * c;
    cr.predicted_improvement = 3.5 * iteration + c;
    cr.actual_improvement = 3.0 * iteration - c;
    cr.predicted_cost = 7.0 * iteration + c;
    cr.dual_converged = c != 2;
    cr.dual_iterations = 3 + c;
    cr.pd_fixes = c == 1 ? 2 : 0;
    cr.dynamics_repairs = 0;
    cr.c_step_status = c == 2 ? "anchor_fallback" : "converged";
    r.conditions.push_back(cr);
  }
  r.demonstration_cost = iteration <= 2;
  r.s_step = true;
  r.s_step_loss_before = 2.0 / iteration;
  r.s_step_loss_after = 1.0 / iteration;
  r.predicted_improvement = 3.5 * iteration;
  r.actual_improvement = 3.0 * iteration;
  r.seconds_total = 0.5 + iteration;
  r.phase_seconds = {{"c_step", 0.25}, {"sampling", 0.125}, {"s_step", 0.5}};
  for (int k = 0; k < curves; ++k) {
    DistanceCurve c;
    c.kind = k % 2 == 0 ? TrajectoryKind::kSample : TrajectoryKind::kTest;
    c.index = k / 2;
    for (int t = 0; t < steps; ++t) c.distances_m.push_back(1.0 / (1.0 + t) + iteration + salt);
    r.distances.push_back(std::move(c));
  }
  return r;
}

/// Records first..last inclusive.
inline std::vector<IterationRecord> MakeRecords(int first, int last, int salt = 0) {
  std::vector<IterationRecord> v;
  for (int i = first; i <= last; ++i) v.push_back(MakeRecord(i, salt));
  return v;
}

/// Job ids of the test sweeps: 16 hex digits derived from (experiment, seed).
inline std::string JobHex(int experiment, int seed) {
  char buf[17];
  std::snprintf(buf, sizeof buf, "%08x%08x", 0xa0000000u + static_cast<unsigned>(experiment),
                static_cast<unsigned>(seed));
  return buf;
}

/// Sweep `name` with `experiments` experiments ("E0", "E1", ...) each over seeds 0..seeds-1.
inline SweepSubmission MakeSweep(const std::string& name, int experiments, int seeds,
                                 int max_attempts = 3, int experiment_offset = 0) {
  SweepSubmission s;
  s.name = name;
  s.file_text = "name: " + name + "\n";
  s.spec_hash = "spec-" + name + "-" + std::to_string(seeds);
  s.max_attempts = max_attempts;
  for (int e = 0; e < experiments; ++e) {
    ExperimentSubmission x;
    x.name = "E" + std::to_string(e + experiment_offset);
    x.paper_code = e == 0 ? "E1" : "";
    x.config_text = "experiment: " + x.name;
    x.config_hash = "cfg-" + x.name;
    for (int seed = 0; seed < seeds; ++seed)
      x.jobs.push_back({JobHex(e + experiment_offset, seed), seed});
    s.experiments.push_back(std::move(x));
  }
  return s;
}

/// Runs a query returning one integer on a separate read-only connection.
inline std::int64_t QueryInt(const std::string& path, const std::string& sql) {
  sqlite3* db = nullptr;
  std::int64_t value = -1;
  if (sqlite3_open_v2(path.c_str(), &db, SQLITE_OPEN_READONLY, nullptr) == SQLITE_OK) {
    sqlite3_stmt* st = nullptr;
    if (sqlite3_prepare_v2(db, sql.c_str(), -1, &st, nullptr) == SQLITE_OK &&
        sqlite3_step(st) == SQLITE_ROW) {
      value = sqlite3_column_int64(st, 0);
    } else {
      ADD_FAILURE() << sql << ": " << sqlite3_errmsg(db);
    }
    sqlite3_finalize(st);
  }
  sqlite3_close(db);
  return value;
}

/// Same, for a text result.
inline std::string QueryText(const std::string& path, const std::string& sql) {
  sqlite3* db = nullptr;
  std::string value;
  if (sqlite3_open_v2(path.c_str(), &db, SQLITE_OPEN_READONLY, nullptr) == SQLITE_OK) {
    sqlite3_stmt* st = nullptr;
    if (sqlite3_prepare_v2(db, sql.c_str(), -1, &st, nullptr) == SQLITE_OK &&
        sqlite3_step(st) == SQLITE_ROW) {
      const unsigned char* t = sqlite3_column_text(st, 0);
      value = t ? reinterpret_cast<const char*>(t) : "";
    } else {
      ADD_FAILURE() << sql << ": " << sqlite3_errmsg(db);
    }
    sqlite3_finalize(st);
  }
  sqlite3_close(db);
  return value;
}

/// Executes statements on a separate read-write connection (to forge files for refusal tests).
inline void ExecRaw(const std::string& path, const std::string& sql) {
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open(path.c_str(), &db), SQLITE_OK);
  char* err = nullptr;
  EXPECT_EQ(sqlite3_exec(db, sql.c_str(), nullptr, nullptr, &err), SQLITE_OK) << (err ? err : "");
  sqlite3_free(err);
  sqlite3_close(db);
}

}  // namespace gps::store::testing
