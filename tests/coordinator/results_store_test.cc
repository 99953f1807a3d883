#include "gps/store/results_store.h"

#include <cmath>
#include <cstring>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "store_test_util.h"

namespace gps::store {
namespace {

using testing::ExecRaw;
using testing::JobHex;
using testing::MakeRecord;
using testing::MakeRecords;
using testing::MakeSweep;
using testing::QueryInt;
using testing::QueryText;
using testing::ReadBytes;
using testing::TempDir;
using Code = Status::Code;

constexpr TimeMs kT0 = 1'700'000'000'000;

std::unique_ptr<ResultsStore> OpenOrDie(const std::string& path) {
  std::unique_ptr<ResultsStore> store;
  Status s = ResultsStore::Open(path, StoreOptions(), &store);
  EXPECT_TRUE(s.ok()) << s.ToString();
  return store;
}

class ResultsStoreTest : public ::testing::Test {
 protected:
  void SetUp() override {
    path_ = dir_.File("farm.db");
    store_ = OpenOrDie(path_);
    ASSERT_NE(store_, nullptr);
  }
  // Submits `sweep` and checks the counts.
  void Submit(const SweepSubmission& sweep, int expect_new, int expect_existing) {
    AddSweepResult r;
    Status s = store_->AddSweep(sweep, kT0, &r);
    ASSERT_TRUE(s.ok()) << s.ToString();
    EXPECT_EQ(r.new_jobs, expect_new);
    EXPECT_EQ(r.existing_jobs, expect_existing);
  }
  void GrantOk(const std::string& job, int attempt, const std::string& worker = "w1") {
    Status s = store_->Grant(job, attempt, worker, kT0 + 30'000, kT0);
    ASSERT_TRUE(s.ok()) << s.ToString();
  }
  void AppendOk(const std::string& job, int attempt, std::vector<IterationRecord> records,
                int expect_inserted, int expect_duplicates = 0) {
    BatchOutcome out;
    Status s = store_->AppendIterations({job, attempt, std::move(records)}, kT0, &out);
    ASSERT_TRUE(s.ok()) << s.ToString();
    EXPECT_EQ(out.inserted, expect_inserted);
    EXPECT_EQ(out.duplicates, expect_duplicates);
  }
  std::int64_t Count(const std::string& table) {
    return QueryInt(path_, "SELECT count(*) FROM " + table);
  }

  TempDir dir_;
  std::string path_;
  std::unique_ptr<ResultsStore> store_;
};

TEST_F(ResultsStoreTest, WalFullDurabilityAndForeignKeysAreInForce) {
  ConnectionSettings settings;
  ASSERT_TRUE(store_->Settings(&settings).ok());
  EXPECT_EQ(settings.journal_mode, "wal");
  EXPECT_EQ(settings.synchronous, 2);  // FULL
  EXPECT_EQ(settings.busy_timeout_ms, 5000);
  EXPECT_TRUE(settings.foreign_keys);
  EXPECT_EQ(settings.schema_version, kSchemaVersion);
  // WAL is a property of the file: an outside connection sees it too.
  EXPECT_EQ(QueryText(path_, "PRAGMA journal_mode"), "wal");
  EXPECT_EQ(QueryInt(path_, "PRAGMA application_id"), 0x47505346);
}

TEST_F(ResultsStoreTest, SchemaCreatedAndReopenedResumesEverything) {
  for (const char* table :
       {"schema_info", "sweeps", "submissions", "experiments", "jobs", "experiment_jobs", "workers",
        "attempts", "iterations", "trajectory_costs", "condition_stats", "phase_seconds",
        "trajectory_distances"}) {
    EXPECT_EQ(QueryInt(path_, std::string("SELECT count(*) FROM sqlite_schema WHERE type = 'table' "
                                          "AND name = '") +
                                  table + "'"),
              1)
        << table;
  }
  EXPECT_EQ(QueryInt(path_,
                     "SELECT count(*) FROM sqlite_schema WHERE type = 'table' AND "
                     "name != 'schema_info' AND sql NOT LIKE '%STRICT%'"),
            0);
  Submit(MakeSweep("s", 1, 2), 2, 0);
  ASSERT_TRUE(store_->TouchWorker("w1", "hostA", 2, kT0, "v1.2-3-gabc").ok());
  GrantOk(JobHex(0, 0), 1);
  AppendOk(JobHex(0, 0), 1, MakeRecords(1, 3), 3);
  ASSERT_TRUE(store_->Complete(JobHex(0, 0), 1, kT0 + 5).ok());
  // The attempt names the build that ran it.
  EXPECT_EQ(QueryText(path_, "SELECT software_version FROM attempts"), "v1.2-3-gabc");
  GrantOk(JobHex(0, 1), 1);
  AppendOk(JobHex(0, 1), 1, MakeRecords(1, 2), 2);
  store_.reset();

  store_ = OpenOrDie(path_);
  ASSERT_NE(store_, nullptr);
  std::vector<ActiveJob> active;
  ASSERT_TRUE(store_->ActiveJobs(&active).ok());
  ASSERT_EQ(active.size(), 1u);
  EXPECT_EQ(active[0].job_id, JobHex(0, 1));
  EXPECT_EQ(active[0].state, JobState::kRunning);
  EXPECT_EQ(active[0].current_attempt, 1);
  EXPECT_EQ(active[0].worker, "w1");
  // The running attempt keeps streaming after the reopen.
  AppendOk(JobHex(0, 1), 1, MakeRecords(2, 4), 2, 1);
  std::vector<CompletedRun> runs;
  ASSERT_TRUE(store_->CompletedRuns("s", "", true, &runs).ok());
  ASSERT_EQ(runs.size(), 1u);
  EXPECT_EQ(runs[0].iterations.size(), 3u);
  EXPECT_EQ(runs[0].paper_code, "E1");
  EXPECT_EQ(QueryText(path_, "SELECT host FROM attempts"), "hostA");
  // Resubmitting after the reopen still recognises every job.
  Submit(MakeSweep("s", 1, 2), 0, 2);
}

TEST_F(ResultsStoreTest, AddSweepIsIdempotentAndIncremental) {
  Submit(MakeSweep("s", 2, 2), 4, 0);
  Submit(MakeSweep("s", 2, 2), 0, 4);  // submitting twice adds nothing
  EXPECT_EQ(Count("jobs"), 4);

  // One more seed adds exactly its two jobs, queued after the earlier ones of each experiment.
  AddSweepResult r;
  ASSERT_TRUE(store_->AddSweep(MakeSweep("s", 2, 3), kT0, &r).ok());
  EXPECT_EQ(r.new_jobs, 2);
  EXPECT_EQ(r.existing_jobs, 4);
  ASSERT_EQ(r.added.size(), 2u);
  EXPECT_EQ(r.added[0].job_id, JobHex(0, 2));
  EXPECT_EQ(r.added[1].job_id, JobHex(1, 2));
  EXPECT_EQ(r.added[0].position.seed, 2);
  EXPECT_LT(r.added[0].position.experiment_seq, r.added[1].position.experiment_seq);
  EXPECT_EQ(Count("jobs"), 6);
  EXPECT_EQ(Count("submissions"), 3);
  EXPECT_EQ(QueryText(path_, "SELECT spec_hash FROM sweeps WHERE name = 's'"), "spec-s-3");

  // Upper-case hex is the same job.
  SweepSubmission upper = MakeSweep("s", 1, 1);
  for (char& c : upper.experiments[0].jobs[0].job_id) c = static_cast<char>(std::toupper(c));
  Submit(upper, 0, 1);

  // Queue order: experiment (file order), then seed.
  std::vector<ActiveJob> active;
  ASSERT_TRUE(store_->ActiveJobs(&active).ok());
  std::vector<std::string> order;
  for (const ActiveJob& j : active) order.push_back(j.job_id);
  EXPECT_EQ(order, (std::vector<std::string>{JobHex(0, 0), JobHex(0, 1), JobHex(0, 2), JobHex(1, 0),
                                             JobHex(1, 1), JobHex(1, 2)}));
}

TEST_F(ResultsStoreTest, ChangedExperimentConfigurationIsRefusedAndNothingWritten) {
  Submit(MakeSweep("s", 2, 2), 4, 0);
  SweepSubmission changed = MakeSweep("s", 2, 3);
  changed.experiments[1].config_hash = "cfg-other";
  AddSweepResult r;
  Status s = store_->AddSweep(changed, kT0, &r);
  EXPECT_EQ(s.code(), Code::kConflict) << s.ToString();
  EXPECT_NE(s.message().find("E1"), std::string::npos) << s.message();
  // The transaction rolled back: E0's new seed was not kept either.
  EXPECT_EQ(Count("jobs"), 4);
  EXPECT_EQ(Count("submissions"), 1);

  SweepSubmission bad = MakeSweep("s", 1, 1);
  bad.experiments[0].jobs[0].job_id = "xyz";
  EXPECT_EQ(store_->AddSweep(bad, kT0, &r).code(), Code::kInvalidArgument);
}

TEST_F(ResultsStoreTest, JobSharedBetweenSweepsIsStoredOnceAndCountsInBoth) {
  Submit(MakeSweep("a", 1, 2), 2, 0);
  Submit(MakeSweep("b", 2, 2), 2, 2);  // b's E0 has the same configuration and seeds as a's
  EXPECT_EQ(Count("jobs"), 4);
  GrantOk(JobHex(0, 0), 1);
  AppendOk(JobHex(0, 0), 1, MakeRecords(1, 2), 2);
  ASSERT_TRUE(store_->Complete(JobHex(0, 0), 1, kT0).ok());
  for (const char* sweep : {"a", "b"}) {
    std::vector<CompletedRun> runs;
    ASSERT_TRUE(store_->CompletedRuns(sweep, "E0", false, &runs).ok());
    ASSERT_EQ(runs.size(), 1u) << sweep;
    EXPECT_EQ(runs[0].sweep, sweep);
    EXPECT_EQ(runs[0].iterations.size(), 2u);
  }
}

TEST_F(ResultsStoreTest, RowsOfASupersededAttemptAreRefused) {
  Submit(MakeSweep("s", 1, 1), 1, 0);
  const std::string job = JobHex(0, 0);
  GrantOk(job, 1, "w1");
  AppendOk(job, 1, MakeRecords(1, 2), 2);
  ASSERT_TRUE(store_->Requeue(job, 1, AttemptOutcome::kLost, "lease expired", kT0).ok());
  // Attempt 1 is no longer running: its late rows are refused even before the re-grant.
  EXPECT_EQ(store_->AppendIterations({job, 1, MakeRecords(3, 3)}, kT0).code(), Code::kFenced);
  EXPECT_EQ(store_->Grant(job, 1, "w2", kT0, kT0).code(),
            Code::kFenced);  // attempt numbers only grow
  GrantOk(job, 2, "w2");
  Status late = store_->AppendIterations({job, 1, MakeRecords(3, 4)}, kT0);
  EXPECT_EQ(late.code(), Code::kFenced) << late.ToString();
  EXPECT_NE(late.message().find("current attempt 2"), std::string::npos) << late.message();
  EXPECT_EQ(store_->Complete(job, 1, kT0).code(), Code::kFenced);
  EXPECT_EQ(store_->Fail(job, 1, AttemptOutcome::kFailed, "x", kT0).code(), Code::kFenced);
  AppendOk(job, 2, MakeRecords(1, 3, /*salt=*/7), 3);
  ASSERT_TRUE(store_->Complete(job, 2, kT0).ok());
  EXPECT_TRUE(store_->Complete(job, 2, kT0).ok());  // a replayed completion is harmless

  // The lost attempt's partial curve is kept for debugging but the report sees attempt 2 only.
  std::vector<IterationRecord> lost;
  ASSERT_TRUE(store_->AttemptIterations(job, 1, false, &lost).ok());
  EXPECT_EQ(lost.size(), 2u);
  std::vector<CompletedRun> runs;
  ASSERT_TRUE(store_->CompletedRuns("s", "", false, &runs).ok());
  ASSERT_EQ(runs.size(), 1u);
  EXPECT_EQ(runs[0].attempt, 2);
  ASSERT_EQ(runs[0].iterations.size(), 3u);
  EXPECT_DOUBLE_EQ(runs[0].iterations[0].sample_cost[0], MakeRecord(1, 7).sample_cost[0]);
  EXPECT_EQ(QueryInt(path_, "SELECT count(*) FROM iterations WHERE attempt = 1"), 2);
}

TEST_F(ResultsStoreTest, ReplayedBatchesStoreEveryRowExactlyOnce) {
  Submit(MakeSweep("s", 1, 2), 2, 0);
  const std::string job = JobHex(0, 0);
  GrantOk(job, 1);
  AppendOk(job, 1, MakeRecords(1, 3), 3);
  AppendOk(job, 1, MakeRecords(1, 3), 0, 3);  // a full replay (the ack was lost)
  AppendOk(job, 1, MakeRecords(2, 5), 2, 2);  // overlapping replay
  EXPECT_EQ(Count("iterations"), 5);
  EXPECT_EQ(Count("trajectory_costs"), 5 * (20 + 4 + 8));
  EXPECT_EQ(Count("condition_stats"), 5 * 4);
  EXPECT_EQ(Count("phase_seconds"), 5 * 3);
  EXPECT_EQ(Count("trajectory_distances"), 5 * 2);

  // Group commit: several batches in one call, each fenced on its own.
  GrantOk(JobHex(0, 1), 1);
  std::vector<BatchOutcome> outcomes;
  Status s = store_->AppendBatches({{job, 1, MakeRecords(5, 6)},
                                    {JobHex(0, 1), 2, MakeRecords(1, 1)},
                                    {JobHex(0, 1), 1, MakeRecords(1, 2)}},
                                   kT0, &outcomes);
  ASSERT_TRUE(s.ok()) << s.ToString();
  ASSERT_EQ(outcomes.size(), 3u);
  EXPECT_TRUE(outcomes[0].status.ok());
  EXPECT_EQ(outcomes[0].inserted, 1);
  EXPECT_EQ(outcomes[0].duplicates, 1);
  EXPECT_EQ(outcomes[1].status.code(), Code::kFenced);
  EXPECT_TRUE(outcomes[2].status.ok());
  EXPECT_EQ(outcomes[2].inserted, 2);
  EXPECT_EQ(Count("iterations"), 8);
}

TEST_F(ResultsStoreTest, AnInvalidBatchLeavesNoRowsAndDoesNotBlockOthers) {
  Submit(MakeSweep("s", 1, 1), 1, 0);
  const std::string job = JobHex(0, 0);
  GrantOk(job, 1);
  std::vector<IterationRecord> bad = MakeRecords(1, 2);
  bad[1].conditions[0].pd_fixes = -1;  // a count cannot be negative
  std::vector<BatchOutcome> outcomes;
  ASSERT_TRUE(
      store_->AppendBatches({{job, 1, bad}, {job, 1, MakeRecords(3, 3)}}, kT0, &outcomes).ok());
  EXPECT_EQ(outcomes[0].status.code(), Code::kInvalidArgument);
  EXPECT_TRUE(outcomes[1].status.ok());
  EXPECT_EQ(QueryInt(path_, "SELECT group_concat(iteration) FROM iterations"), 3);
}

// The compute level each attempt ran at is kept per attempt; a version-2 store (without the
// column) is upgraded on open, its attempts reading back without a level.
TEST_F(ResultsStoreTest, AttemptsKeepTheirComputeLevelAndAVersionTwoStoreIsUpgraded) {
  Submit(MakeSweep("s", 1, 2), 2, 0);
  ASSERT_TRUE(store_->Grant(JobHex(0, 0), 1, "w1", kT0 + 1000, kT0, "x86_64_v3").ok());
  store_.reset();
  ExecRaw(path_,
          "ALTER TABLE attempts DROP COLUMN compute_level;"
          "UPDATE schema_info SET value = '2' WHERE key = 'schema_version';"
          "PRAGMA user_version = 2;");
  store_ = OpenOrDie(path_);
  ASSERT_NE(store_, nullptr);
  EXPECT_EQ(QueryText(path_, "SELECT value FROM schema_info WHERE key = 'schema_version'"), "3");
  EXPECT_EQ(QueryText(path_, "SELECT coalesce(compute_level, 'null') FROM attempts"), "null");
  ASSERT_TRUE(store_->Grant(JobHex(0, 1), 1, "w1", kT0 + 1000, kT0, "baseline").ok());
  EXPECT_EQ(QueryText(path_,
                      "SELECT group_concat(coalesce(compute_level, 'null')) FROM "
                      "(SELECT compute_level FROM attempts ORDER BY job_id)"),
            "null,baseline");
}

// A store written by schema version 1 (no per-condition step statistics, no S-step columns) is
// upgraded in place on open: its rows stay, the new fields read back unknown, new rows carry them.
TEST_F(ResultsStoreTest, VersionOneStoreIsUpgradedKeepingItsRows) {
  Submit(MakeSweep("s", 1, 1), 1, 0);
  const std::string job = JobHex(0, 0);
  GrantOk(job, 1);
  AppendOk(job, 1, MakeRecords(1, 2), 2);
  store_.reset();
  // Turn the file back into version 1: drop exactly the columns version 2 added.
  std::string downgrade;
  downgrade +=
      "ALTER TABLE workers DROP COLUMN software_version;"
      "ALTER TABLE attempts DROP COLUMN software_version;"
      "ALTER TABLE attempts DROP COLUMN compute_level;";
  for (const char* column :
       {"demonstration_cost", "s_step", "s_step_loss_before", "s_step_loss_after"}) {
    downgrade += std::string("ALTER TABLE iterations DROP COLUMN ") + column + ";";
  }
  for (const char* column :
       {"step_mult", "predicted_improvement", "actual_improvement", "predicted_cost",
        "dual_converged", "dual_iterations", "pd_fixes", "dynamics_repairs", "c_step_status"}) {
    downgrade += std::string("ALTER TABLE condition_stats DROP COLUMN ") + column + ";";
  }
  ExecRaw(path_, downgrade +
                     "UPDATE schema_info SET value = '1' WHERE key = 'schema_version';"
                     "PRAGMA user_version = 1;");
  ASSERT_EQ(QueryInt(path_, "SELECT count(*) FROM pragma_table_info('condition_stats')"), 7);

  store_ = OpenOrDie(path_);
  ASSERT_NE(store_, nullptr);
  EXPECT_EQ(QueryText(path_, "SELECT value FROM schema_info WHERE key = 'schema_version'"), "3");
  EXPECT_EQ(QueryInt(path_, "PRAGMA user_version"), 3);
  EXPECT_EQ(Count("iterations"), 2);
  AppendOk(job, 1, MakeRecords(3, 3), 1);
  ASSERT_TRUE(store_->Complete(job, 1, kT0).ok());
  std::vector<CompletedRun> runs;
  ASSERT_TRUE(store_->CompletedRuns("s", "E0", false, &runs).ok());
  ASSERT_EQ(runs.size(), 1u);
  ASSERT_EQ(runs[0].iterations.size(), 3u);
  const ConditionRecord& old_row = runs[0].iterations[0].conditions[1];
  EXPECT_EQ(old_row.epsilon, 0.2);  // version-1 fields intact
  EXPECT_TRUE(std::isnan(old_row.step_mult));
  EXPECT_FALSE(old_row.pd_fixes.has_value());
  EXPECT_TRUE(old_row.c_step_status.empty());
  EXPECT_TRUE(std::isnan(runs[0].iterations[0].s_step_loss_after));
  const ConditionRecord& new_row = runs[0].iterations[2].conditions[1];
  EXPECT_EQ(new_row.pd_fixes, 2);
  EXPECT_EQ(new_row.c_step_status, "converged");
  EXPECT_EQ(runs[0].iterations[2].s_step_loss_after, 1.0 / 3);
}

TEST_F(ResultsStoreTest, ValuesRoundTripIncludingNanInfinityAndDistanceBlobs) {
  Submit(MakeSweep("s", 1, 1), 1, 0);
  const std::string job = JobHex(0, 0);
  GrantOk(job, 1);
  IterationRecord r = MakeRecord(1);
  r.sample_cost[3] = std::numeric_limits<double>::infinity();
  r.sample_cost[4] = std::numeric_limits<double>::quiet_NaN();
  r.actual_improvement = std::numeric_limits<double>::quiet_NaN();
  r.conditions[1].actual_improvement = std::numeric_limits<double>::quiet_NaN();
  r.conditions[3].dual_iterations.reset();
  r.conditions[3].c_step_status.clear();
  r.test_unstable.reset();
  r.distances[0].distances_m = {1.0, 2.5, 0.75};
  AppendOk(job, 1, {r}, 1);
  ASSERT_TRUE(store_->Complete(job, 1, kT0).ok());

  std::vector<CompletedRun> runs;
  ASSERT_TRUE(store_->CompletedRuns("s", "E0", true, &runs).ok());
  ASSERT_EQ(runs.size(), 1u);
  ASSERT_EQ(runs[0].iterations.size(), 1u);
  const IterationRecord& back = runs[0].iterations[0];
  EXPECT_EQ(back.sampler, r.sampler);
  EXPECT_EQ(back.anchor, r.anchor);
  ASSERT_EQ(back.sample_cost.size(), r.sample_cost.size());
  for (size_t i = 0; i < r.sample_cost.size(); ++i) {
    if (std::isnan(r.sample_cost[i])) {
      EXPECT_TRUE(std::isnan(back.sample_cost[i]));
    } else {
      EXPECT_EQ(back.sample_cost[i], r.sample_cost[i]) << i;
    }
  }
  EXPECT_EQ(back.policy_cost, r.policy_cost);
  EXPECT_EQ(back.test_cost, r.test_cost);
  EXPECT_EQ(back.sample_unstable, r.sample_unstable);
  EXPECT_EQ(back.policy_unstable, r.policy_unstable);
  EXPECT_FALSE(back.test_unstable.has_value());
  EXPECT_EQ(back.step_mult, r.step_mult);
  ASSERT_EQ(back.conditions.size(), r.conditions.size());
  for (size_t c = 0; c < r.conditions.size(); ++c) {
    const ConditionRecord& want = r.conditions[c];
    const ConditionRecord& got = back.conditions[c];
    EXPECT_EQ(got.epsilon, want.epsilon) << c;
    EXPECT_EQ(got.eta, want.eta) << c;
    EXPECT_EQ(got.kl, want.kl) << c;
    EXPECT_EQ(got.step_mult, want.step_mult) << c;
    EXPECT_EQ(got.predicted_improvement, want.predicted_improvement) << c;
    if (std::isnan(want.actual_improvement)) {
      EXPECT_TRUE(std::isnan(got.actual_improvement)) << c;
    } else {
      EXPECT_EQ(got.actual_improvement, want.actual_improvement) << c;
    }
    EXPECT_EQ(got.predicted_cost, want.predicted_cost) << c;
    EXPECT_EQ(got.dual_converged, want.dual_converged) << c;
    EXPECT_EQ(got.dual_iterations, want.dual_iterations) << c;
    EXPECT_EQ(got.pd_fixes, want.pd_fixes) << c;
    EXPECT_EQ(got.dynamics_repairs, want.dynamics_repairs) << c;
    EXPECT_EQ(got.c_step_status, want.c_step_status) << c;
  }
  EXPECT_EQ(back.demonstration_cost, r.demonstration_cost);
  EXPECT_EQ(back.s_step, r.s_step);
  EXPECT_EQ(back.s_step_loss_before, r.s_step_loss_before);
  EXPECT_EQ(back.s_step_loss_after, r.s_step_loss_after);
  EXPECT_EQ(back.predicted_improvement, r.predicted_improvement);
  EXPECT_TRUE(std::isnan(back.actual_improvement));
  EXPECT_EQ(back.seconds_total, r.seconds_total);
  EXPECT_EQ(back.phase_seconds, r.phase_seconds);  // in reporting order, not by name
  ASSERT_EQ(back.distances.size(), 2u);
  EXPECT_EQ(back.distances[0].kind, TrajectoryKind::kSample);
  EXPECT_EQ(back.distances[0].distances_m, r.distances[0].distances_m);
  EXPECT_EQ(back.distances[1].kind, TrajectoryKind::kTest);
  EXPECT_EQ(back.distances[1].distances_m, r.distances[1].distances_m);

  // The documented encoding, as the sqlite3 shell sees it: 1.0 = 0x3FF0000000000000, little-endian.
  EXPECT_EQ(QueryText(path_,
                      "SELECT hex(substr(distances, 1, 8)) FROM trajectory_distances "
                      "WHERE kind = 'sample'"),
            "000000000000F03F");
  EXPECT_EQ(QueryInt(path_, "SELECT steps FROM trajectory_distances WHERE kind = 'sample'"), 3);
  EXPECT_EQ(QueryText(path_,
                      "SELECT final_distance_m || ' ' || max_distance_m FROM "
                      "trajectory_distances WHERE kind = 'sample'"),
            "0.75 2.5");
  EXPECT_EQ(QueryInt(path_,
                     "SELECT cost IS NULL FROM trajectory_costs WHERE kind = 'sample' AND idx = 4"),
            1);
  EXPECT_EQ(QueryInt(path_,
                     "SELECT cost > 1e308 FROM trajectory_costs WHERE kind = 'sample' AND idx = 3"),
            1);
}

TEST(DistanceEncodingTest, EncodeDecodeRoundTripsBitsAndIsLittleEndian) {
  const std::vector<double> v = {0.0, -0.0, 1.0, -2.5e-300,
                                 std::numeric_limits<double>::infinity()};
  const std::string bytes = EncodeDistances(v);
  ASSERT_EQ(bytes.size(), v.size() * 8);
  EXPECT_EQ(static_cast<unsigned char>(bytes[16 + 7]), 0x3F);  // most significant byte of 1.0 last
  EXPECT_EQ(static_cast<unsigned char>(bytes[16 + 6]), 0xF0);
  const std::vector<double> back = DecodeDistances(bytes.data(), static_cast<int>(bytes.size()));
  ASSERT_EQ(back.size(), v.size());
  for (size_t i = 0; i < v.size(); ++i) EXPECT_EQ(std::memcmp(&back[i], &v[i], 8), 0) << i;
}

TEST_F(ResultsStoreTest, StatusCountsStatesAndRunningIterations) {
  Submit(MakeSweep("s", 2, 3, /*max_attempts=*/2), 6, 0);
  GrantOk(JobHex(0, 0), 1);
  AppendOk(JobHex(0, 0), 1, MakeRecords(1, 2), 2);
  ASSERT_TRUE(store_->Complete(JobHex(0, 0), 1, kT0).ok());
  GrantOk(JobHex(0, 1), 1);
  AppendOk(JobHex(0, 1), 1, MakeRecords(1, 4), 4);
  // E1 seed 0: lost once, then lost again with the budget of 2 used up -> failed with both reasons.
  GrantOk(JobHex(1, 0), 1, "w1");
  ASSERT_TRUE(store_->Requeue(JobHex(1, 0), 1, AttemptOutcome::kLost, "lease expired", kT0).ok());
  GrantOk(JobHex(1, 0), 2, "w2");
  EXPECT_EQ(store_->Requeue(JobHex(1, 0), 2, AttemptOutcome::kCompleted, "", kT0).code(),
            Code::kInvalidArgument);
  ASSERT_TRUE(
      store_->Fail(JobHex(1, 0), 2, AttemptOutcome::kLost, "lease expired again", kT0).ok());
  // E1 seed 1: handed back (drain) does not use up the budget.
  GrantOk(JobHex(1, 1), 1);
  ASSERT_TRUE(store_->Requeue(JobHex(1, 1), 1, AttemptOutcome::kHandedBack, "draining", kT0).ok());

  std::vector<ExperimentStatus> status;
  ASSERT_TRUE(store_->ExperimentStatuses("s", &status).ok());
  ASSERT_EQ(status.size(), 2u);
  EXPECT_EQ(status[0].experiment, "E0");
  EXPECT_EQ(status[0].done, 1);
  EXPECT_EQ(status[0].running, 1);
  EXPECT_EQ(status[0].queued, 1);
  ASSERT_EQ(status[0].running_iterations.size(), 1u);
  EXPECT_EQ(status[0].running_iterations[0], (std::pair<std::int64_t, int>{1, 4}));
  EXPECT_EQ(status[1].failed, 1);
  EXPECT_EQ(status[1].queued, 2);

  JobDetail failed;
  ASSERT_TRUE(store_->FindJob(JobHex(1, 0), &failed).ok());
  EXPECT_EQ(failed.state, JobState::kFailed);
  EXPECT_EQ(failed.attempts_used, 2);
  EXPECT_EQ(failed.error,
            "attempt 1 on w1: lost: lease expired; attempt 2 on w2: lost: lease expired again");
  JobDetail handed;
  ASSERT_TRUE(store_->FindJob(JobHex(1, 1), &handed).ok());
  EXPECT_EQ(handed.attempts_used, 0);
  EXPECT_EQ(handed.current_attempt, 1);
  GrantOk(JobHex(1, 1), 2);  // the next attempt number, with the budget intact
  ASSERT_TRUE(store_->Requeue(JobHex(1, 1), 2, AttemptOutcome::kLost, "lost", kT0).ok());
  GrantOk(JobHex(1, 1), 3);
  EXPECT_EQ(store_->Requeue(JobHex(1, 1), 3, AttemptOutcome::kLost, "lost", kT0).code(), Code::kOk);
  EXPECT_EQ(store_->Grant(JobHex(1, 1), 4, "w1", kT0, kT0).code(),
            Code::kWrongState);  // budget spent

  std::vector<JobDetail> details;
  ASSERT_TRUE(store_->JobDetails("s", "E0", &details).ok());
  ASSERT_EQ(details.size(), 3u);
  EXPECT_EQ(details[1].seed, 1);
  EXPECT_EQ(details[1].worker, "w1");
  EXPECT_EQ(details[1].last_iteration, 4);
  EXPECT_EQ(details[1].lease_expiry_ms, kT0 + 30'000);
}

TEST_F(ResultsStoreTest, CancelSweepStopsQueuedAndRunningJobs) {
  Submit(MakeSweep("s", 1, 3), 3, 0);
  GrantOk(JobHex(0, 0), 1, "w9");
  AppendOk(JobHex(0, 0), 1, MakeRecords(1, 1), 1);
  GrantOk(JobHex(0, 1), 1);
  ASSERT_TRUE(store_->Complete(JobHex(0, 1), 1, kT0).ok());
  std::vector<CancelledJob> cancelled;
  ASSERT_TRUE(store_->CancelSweep("s", kT0, &cancelled).ok());
  ASSERT_EQ(cancelled.size(), 2u);
  EXPECT_EQ(cancelled[0].job_id, JobHex(0, 0));
  EXPECT_TRUE(cancelled[0].was_running());
  EXPECT_EQ(cancelled[0].attempt, 1);
  EXPECT_EQ(cancelled[0].worker, "w9");
  EXPECT_EQ(cancelled[1].job_id, JobHex(0, 2));
  EXPECT_FALSE(cancelled[1].was_running());
  EXPECT_EQ(QueryText(path_,
                      "SELECT outcome FROM attempts WHERE attempt = 1 AND job_id = "
                      "(SELECT job_id FROM jobs WHERE job_hex = '" +
                          JobHex(0, 0) + "')"),
            "cancelled");
  EXPECT_EQ(store_->AppendIterations({JobHex(0, 0), 1, MakeRecords(2, 2)}, kT0).code(),
            Code::kFenced);
  std::vector<ActiveJob> active;
  ASSERT_TRUE(store_->ActiveJobs(&active).ok());
  EXPECT_TRUE(active.empty());
  CancelledJob one;
  EXPECT_EQ(store_->CancelJob(JobHex(0, 1), kT0, &one).code(), Code::kWrongState);
  EXPECT_EQ(store_->CancelSweep("nope", kT0, &cancelled).code(), Code::kNotFound);
}

// ---- Refusals: the file must be left byte-for-byte as it was -----------------------------------

TEST(ResultsStoreRefusalTest, NonSqliteFileIsRefusedUntouched) {
  TempDir dir;
  const std::string path = dir.File("notes.db");
  {
    std::ofstream out(path, std::ios::binary);
    for (int i = 0; i < 300; ++i) out << "this is not a database, line " << i << "\n";
  }
  const std::string before = ReadBytes(path);
  std::unique_ptr<ResultsStore> store;
  Status s = ResultsStore::Open(path, StoreOptions(), &store);
  EXPECT_EQ(s.code(), Code::kNotAStore) << s.ToString();
  EXPECT_NE(s.message().find("not a gpsfarm results store"), std::string::npos) << s.message();
  EXPECT_EQ(store, nullptr);
  EXPECT_EQ(ReadBytes(path), before);
}

TEST(ResultsStoreRefusalTest, ForeignSqliteDatabaseIsRefusedUntouched) {
  TempDir dir;
  const std::string path = dir.File("other.db");
  ExecRaw(path,
          "CREATE TABLE accounts(id INTEGER PRIMARY KEY, owner TEXT); "
          "INSERT INTO accounts VALUES(1, 'alice');");
  const std::string before = ReadBytes(path);
  std::unique_ptr<ResultsStore> store;
  Status s = ResultsStore::Open(path, StoreOptions(), &store);
  EXPECT_EQ(s.code(), Code::kNotAStore) << s.ToString();
  EXPECT_NE(s.message().find("another application"), std::string::npos) << s.message();
  EXPECT_EQ(ReadBytes(path), before);
  EXPECT_EQ(QueryText(path, "PRAGMA journal_mode"), "delete");  // not switched to WAL
}

TEST(ResultsStoreRefusalTest, NewerSchemaVersionIsRefusedUntouched) {
  TempDir dir;
  const std::string path = dir.File("farm.db");
  OpenOrDie(path).reset();
  ExecRaw(path, "UPDATE schema_info SET value = '" + std::to_string(kSchemaVersion + 1) +
                    "' WHERE key = 'schema_version'");
  const std::string before = ReadBytes(path);
  std::unique_ptr<ResultsStore> store;
  Status s = ResultsStore::Open(path, StoreOptions(), &store);
  EXPECT_EQ(s.code(), Code::kSchemaMismatch) << s.ToString();
  EXPECT_NE(s.message().find("newer gpsfarm"), std::string::npos) << s.message();
  EXPECT_EQ(ReadBytes(path), before);
}

TEST(ResultsStoreRefusalTest, EmptyFileBecomesAStore) {
  TempDir dir;
  const std::string path = dir.File("empty.db");
  std::ofstream(path).close();
  std::unique_ptr<ResultsStore> store = OpenOrDie(path);
  EXPECT_NE(store, nullptr);
}

}  // namespace
}  // namespace gps::store
