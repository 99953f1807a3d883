#pragma once

// Helpers shared by the store tests: a temporary directory per test, deterministic iterations
// (the wire's message), a small sweep, and raw read-only SQL against the file (what a user's sqlite3 shell sees).

#include <sqlite3.h>
#include <stdlib.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <utility>
#include <vector>

#include <gtest/gtest.h>

#include "gps/farm/iteration.h"
#include "gps/store/reader.h"
#include "gps/store/writer.h"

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

/// A deterministic iteration: values are simple functions of (iteration, salt) so a reader can
/// check every field. `trajectories` sample costs over 4 conditions (condition-major), 4 policy,
/// 8 test, `curves` distance curves (below), the policy variance
/// and per-sample unstable flags (the first iteration % 3 samples).
inline farm::IterationResult MakeRecord(int iteration, int salt = 0, int trajectories = 20,
                                        int curves = 2, int steps = 81) {
  constexpr int kConditions = 4;
  const int per_condition = (trajectories + kConditions - 1) / kConditions;
  farm::IterationResult r;
  r.set_iteration(iteration);
  r.set_sampler(iteration % 2 == 0 ? "global" : "sub");
  r.set_anchor("sub");
  const int unstable = std::min(iteration % 3, trajectories);
  for (int c = 0; c < kConditions; ++c) {
    farm::ConditionResult* cr = r.add_conditions();
    for (int i = c * per_condition; i < std::min(trajectories, (c + 1) * per_condition); ++i) {
      cr->add_sample_cost(100.0 * iteration + i + 0.25 * salt);
      cr->add_sample_unstable(i < unstable);
    }
    cr->set_policy_cost(10.0 * iteration + c);
    cr->set_policy_unstable(c == 0);
    cr->set_epsilon(0.1 * (c + 1));
    cr->set_eta(iteration + c);
    cr->set_kl(0.09 * (c + 1));
    cr->set_step_mult(1.0 + 0.5 * iteration + 0.125 * c);
    cr->set_predicted_improvement(3.5 * iteration + c);
    cr->set_actual_improvement(3.0 * iteration - c);
    cr->set_predicted_cost(7.0 * iteration + c);
    cr->set_dual_converged(c != 2);
    cr->set_dual_iterations(3 + c);
    cr->set_pd_fixes(c == 1 ? 2 : 0);
    cr->set_dynamics_repairs(0);
    cr->set_c_step_status(c == 2 ? "anchor_fallback" : "converged");
  }
  for (int i = 0; i < 8; ++i) {
    farm::HeldOutResult* h = r.add_test();
    h->set_cost(20.0 * iteration + i);
    h->set_unstable(false);
  }
  r.set_demonstration_cost(iteration <= 2);
  r.set_s_step(true);
  r.set_catch_up_s_step(iteration == 1);
  r.set_s_step_loss_before(2.0 / iteration);
  r.set_s_step_loss_after(1.0 / iteration);
  for (int u = 0; u < 4; ++u) r.add_policy_variance(0.5 / iteration + 0.01 * u);
  for (const auto& [phase, seconds] :
       {std::pair{"c_step", 0.25}, {"sampling", 0.125}, {"s_step", 0.5 + iteration}}) {
    farm::PhaseSeconds* p = r.add_seconds();
    p->set_phase(phase);
    p->set_seconds(seconds);
  }
  // Curves alternate sample, held-out (sample 0, test 0, sample 1, test 1, ...) until the held-out
  // conditions have theirs, then the 4 policy curves, then the remaining samples: 32 curves are
  // every trajectory of the default shape.
  int next_sample = 0, next_test = 0, next_policy = 0;
  for (int k = 0; k < curves; ++k) {
    farm::DistanceCurve* curve = nullptr;
    if (k % 2 == 1 && next_test < r.test_size()) {
      curve = r.mutable_test(next_test++)->mutable_distance();
    } else if (next_test >= r.test_size() && next_policy < kConditions) {
      curve = r.mutable_conditions(next_policy++)->mutable_policy_distance();
    } else {
      const int index = next_sample++;
      farm::ConditionResult* c =
          r.mutable_conditions(std::min(index / per_condition, kConditions - 1));
      while (c->sample_distance_size() <= index % per_condition) c->add_sample_distance();
      curve = c->mutable_sample_distance(index % per_condition);
    }
    for (int t = 0; t < steps; ++t) curve->add_distance_m(1.0 / (1.0 + t) + iteration + salt);
  }
  return r;
}

/// Iterations first..last inclusive.
inline std::vector<farm::IterationResult> MakeRecords(int first, int last, int salt = 0) {
  std::vector<farm::IterationResult> v;
  for (int i = first; i <= last; ++i) v.push_back(MakeRecord(i, salt));
  return v;
}

/// The bytes of a message, for exact comparison (NaN included).
inline std::string Bytes(const google::protobuf::Message& m) {
  std::string out;
  m.SerializeToString(&out);
  return out;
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
    // Appended, not "E" + std::to_string(...): GCC 12 warns falsely (-Wrestrict) on the latter.
    x.name = "E";
    x.name += std::to_string(e + experiment_offset);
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

/// Same, for a real result (exactly the stored double).
inline double QueryReal(const std::string& path, const std::string& sql) {
  sqlite3* db = nullptr;
  double value = std::nan("");
  if (sqlite3_open_v2(path.c_str(), &db, SQLITE_OPEN_READONLY, nullptr) == SQLITE_OK) {
    sqlite3_stmt* st = nullptr;
    if (sqlite3_prepare_v2(db, sql.c_str(), -1, &st, nullptr) == SQLITE_OK &&
        sqlite3_step(st) == SQLITE_ROW) {
      value = sqlite3_column_double(st, 0);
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
