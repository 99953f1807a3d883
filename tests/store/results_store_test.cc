#include "gps/store/writer.h"

#include <cmath>
#include <cstring>
#include <filesystem>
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

std::unique_ptr<StoreWriter> OpenOrDie(const std::string& path) {
  std::unique_ptr<StoreWriter> store;
  Status s = StoreWriter::Open(path, StoreOptions(), &store);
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
  void AppendOk(const std::string& job, int attempt, std::vector<farm::IterationResult> records,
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
  std::unique_ptr<StoreWriter> store_;
};

TEST_F(ResultsStoreTest, WalFullDurabilityAndForeignKeysAreInForce) {
  ConnectionSettings settings;
  ASSERT_TRUE(store_->reader().Settings(&settings).ok());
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
  ASSERT_TRUE(store_->reader().ActiveJobs(&active).ok());
  ASSERT_EQ(active.size(), 1u);
  EXPECT_EQ(active[0].job_id, JobHex(0, 1));
  EXPECT_EQ(active[0].state, JobState::kRunning);
  EXPECT_EQ(active[0].current_attempt, 1);
  EXPECT_EQ(active[0].worker, "w1");
  // The running attempt keeps streaming after the reopen.
  AppendOk(JobHex(0, 1), 1, MakeRecords(2, 4), 2, 1);
  std::vector<CompletedRun> runs;
  ASSERT_TRUE(store_->reader().CompletedRuns("s", "", true, &runs).ok());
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
  ASSERT_TRUE(store_->reader().ActiveJobs(&active).ok());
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
    ASSERT_TRUE(store_->reader().CompletedRuns(sweep, "E0", false, &runs).ok());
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
  std::vector<StoredIteration> lost;
  ASSERT_TRUE(store_->reader().AttemptIterations(job, 1, false, &lost).ok());
  EXPECT_EQ(lost.size(), 2u);
  std::vector<CompletedRun> runs;
  ASSERT_TRUE(store_->reader().CompletedRuns("s", "", false, &runs).ok());
  ASSERT_EQ(runs.size(), 1u);
  EXPECT_EQ(runs[0].attempt, 2);
  ASSERT_EQ(runs[0].iterations.size(), 3u);
  EXPECT_DOUBLE_EQ(runs[0].iterations[0].result.conditions(0).sample_cost(0),
                   MakeRecord(1, 7).conditions(0).sample_cost(0));
  EXPECT_EQ(QueryInt(path_, "SELECT count(*) FROM iterations WHERE attempt = 1"), 2);
}

TEST_F(ResultsStoreTest, ReplayedBatchesStoreEveryRowExactlyOnce) {
  Submit(MakeSweep("s", 1, 2), 2, 0);
  const std::string job = JobHex(0, 0);
  GrantOk(job, 1);
  AppendOk(job, 1, MakeRecords(1, 3), 3);
  AppendOk(job, 1, MakeRecords(1, 3), 0, 3);  // a full replay (the ack was lost)
  AppendOk(job, 1, MakeRecords(2, 5), 2, 2);  // overlapping replay
  // One row per iteration, each with its message; every cost exactly once in the SQL columns.
  EXPECT_EQ(Count("iterations"), 5);
  EXPECT_EQ(Count("iterations WHERE result IS NOT NULL"), 5);
  EXPECT_EQ(QueryInt(path_,
                     "SELECT sum(json_array_length(sample_costs) + "
                     "json_array_length(policy_costs) + json_array_length(test_costs)) "
                     "FROM iterations"),
            5 * (20 + 4 + 8));
  for (const char* table :
       {"trajectory_costs", "condition_stats", "phase_seconds", "trajectory_distances"}) {
    EXPECT_EQ(Count(table), 0) << table;  // the tables of schema 1 and 2 only
  }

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
  std::vector<farm::IterationResult> bad = MakeRecords(1, 2);
  bad[1].mutable_conditions(0)->set_pd_fixes(-1);  // a count cannot be negative
  std::vector<BatchOutcome> outcomes;
  ASSERT_TRUE(
      store_->AppendBatches({{job, 1, bad}, {job, 1, MakeRecords(3, 3)}}, kT0, &outcomes).ok());
  EXPECT_EQ(outcomes[0].status.code(), Code::kInvalidArgument);
  EXPECT_TRUE(outcomes[1].status.ok());
  EXPECT_EQ(QueryInt(path_, "SELECT group_concat(iteration) FROM iterations"), 3);
}

// The compute level each attempt ran at is kept per attempt and read back (empty: unknown).
TEST_F(ResultsStoreTest, AttemptsKeepTheirComputeLevel) {
  Submit(MakeSweep("s", 1, 2), 2, 0);
  ASSERT_TRUE(store_->Grant(JobHex(0, 0), 1, "w1", kT0 + 1000, kT0, "x86_64_v3").ok());
  ASSERT_TRUE(store_->Grant(JobHex(0, 1), 1, "w1", kT0 + 1000, kT0).ok());
  EXPECT_EQ(QueryText(path_,
                      "SELECT group_concat(coalesce(compute_level, 'null')) FROM "
                      "(SELECT compute_level FROM attempts ORDER BY job_id)"),
            "x86_64_v3,null");
  std::vector<AttemptRecord> attempts;
  ASSERT_TRUE(store_->reader().Attempts(JobHex(0, 0), &attempts).ok());
  ASSERT_EQ(attempts.size(), 1u);
  EXPECT_EQ(attempts[0].compute_level, "x86_64_v3");
}

// The store written by the landed schema-2 gpsfarm (tests/data/store-v2-tiny.db, tests/data/README.md),
// copied to `path` so that nothing touches the checked-in file.
void CopyFixture(const std::string& path) {
  std::filesystem::copy_file(std::string(GPS_SOURCE_DIR) + "/tests/data/store-v2-tiny.db", path,
                             std::filesystem::copy_options::overwrite_existing);
}

// A store written by schema version 1 (no per-condition step statistics, no S-step columns) is
// upgraded in place on open: its rows stay, the new fields read back unknown, new rows carry them.
TEST(StoreUpgradeTest, VersionOneStoreIsUpgradedKeepingItsRows) {
  TempDir dir;
  const std::string path = dir.File("v1.db");
  CopyFixture(path);
  // Turn the file back into version 1: drop exactly the columns version 2 added.
  std::string downgrade;
  downgrade +=
      "ALTER TABLE workers DROP COLUMN software_version;"
      "ALTER TABLE attempts DROP COLUMN software_version;";
  for (const char* column :
       {"demonstration_cost", "s_step", "s_step_loss_before", "s_step_loss_after"}) {
    downgrade += std::string("ALTER TABLE iterations DROP COLUMN ") + column + ";";
  }
  for (const char* column :
       {"step_mult", "predicted_improvement", "actual_improvement", "predicted_cost",
        "dual_converged", "dual_iterations", "pd_fixes", "dynamics_repairs", "c_step_status"}) {
    downgrade += std::string("ALTER TABLE condition_stats DROP COLUMN ") + column + ";";
  }
  ExecRaw(path, downgrade +
                    "UPDATE schema_info SET value = '1' WHERE key = 'schema_version';"
                    "PRAGMA user_version = 1;");
  ASSERT_EQ(QueryInt(path, "SELECT count(*) FROM pragma_table_info('condition_stats')"), 7);
  const std::string job = QueryText(path, "SELECT job_hex FROM jobs ORDER BY job_id LIMIT 1");
  const double epsilon = testing::QueryReal(
      path,
      "SELECT epsilon FROM condition_stats WHERE condition_index = 1 AND iteration = 1 AND "
      "job_id = (SELECT job_id FROM jobs WHERE job_hex = '" +
          job + "')");
  // The reader does not upgrade: a version-1 file needs the coordinator once.
  std::unique_ptr<StoreReader> reader;
  EXPECT_EQ(StoreReader::Open(path, &reader).code(), Code::kSchemaMismatch);

  // Reopen the job so that the upgraded store can continue its attempt.
  ExecRaw(path,
          "UPDATE jobs SET state = 'running', worker = 'w1' WHERE job_hex = '" + job +
              "';"
              "UPDATE attempts SET outcome = 'running', ended_ms = NULL WHERE job_id = "
              "(SELECT job_id FROM jobs WHERE job_hex = '" +
              job +
              "');"
              "DELETE FROM iterations WHERE iteration = 3 AND job_id = (SELECT job_id FROM jobs "
              "WHERE job_hex = '" +
              job + "');");
  std::unique_ptr<StoreWriter> store = OpenOrDie(path);
  ASSERT_NE(store, nullptr);
  EXPECT_EQ(QueryText(path, "SELECT value FROM schema_info WHERE key = 'schema_version'"), "3");
  EXPECT_EQ(QueryInt(path, "PRAGMA user_version"), 3);
  const int attempt = static_cast<int>(
      QueryInt(path, "SELECT current_attempt FROM jobs WHERE job_hex = '" + job + "'"));
  BatchOutcome out;
  farm::IterationResult third = MakeRecord(3);
  ASSERT_TRUE(store->AppendIterations({job, attempt, {third}}, kT0, &out).ok());
  EXPECT_EQ(out.inserted, 1);
  ASSERT_TRUE(store->Complete(job, attempt, kT0).ok());
  std::vector<StoredIteration> its;
  ASSERT_TRUE(store->reader().AttemptIterations(job, attempt, false, &its).ok());
  ASSERT_EQ(its.size(), 3u);
  EXPECT_TRUE(its[0].from_legacy_rows);
  const farm::ConditionResult& old_row = its[0].result.conditions(1);
  EXPECT_EQ(old_row.epsilon(), epsilon);  // version-1 fields intact
  EXPECT_FALSE(old_row.has_step_mult());  // version-2 fields of a version-1 row: unknown
  EXPECT_FALSE(old_row.has_pd_fixes());
  EXPECT_FALSE(old_row.has_c_step_status());
  EXPECT_FALSE(its[0].result.has_s_step_loss_after());
  EXPECT_FALSE(its[2].from_legacy_rows);
  const farm::ConditionResult& new_row = its[2].result.conditions(1);
  EXPECT_EQ(new_row.pd_fixes(), 2);
  EXPECT_EQ(new_row.c_step_status(), "converged");
  EXPECT_EQ(its[2].result.s_step_loss_after(), 1.0 / 3);
}

// The landed main's file (schema 2) reads as it is, read-only and unchanged, with every value its
// rows hold; the writer upgrades it and continues it.
TEST(StoreUpgradeTest, TheLandedSchemaTwoStoreIsReadAndContinued) {
  TempDir dir;
  const std::string path = dir.File("v2.db");
  CopyFixture(path);
  const std::string before = ReadBytes(path);
  {
    std::unique_ptr<StoreReader> reader;
    Status s = StoreReader::Open(path, &reader);
    ASSERT_TRUE(s.ok()) << s.ToString();
    EXPECT_EQ(reader->schema_version(), 2);
    std::vector<CompletedRun> runs;
    ASSERT_TRUE(reader->CompletedRuns("store-v2-tiny", "", true, &runs).ok());
    ASSERT_EQ(runs.size(), 2u);  // CTRL and RANDOM, one seed each
    for (const CompletedRun& run : runs) {
      ASSERT_EQ(run.iterations.size(), 3u) << run.experiment;
      for (const StoredIteration& it : run.iterations) {
        const farm::IterationResult& r = it.result;
        EXPECT_TRUE(it.from_legacy_rows);
        // 2 training conditions x 2 samples, 1 held-out condition: every cost and curve.
        ASSERT_EQ(r.conditions_size(), 2);
        for (const farm::ConditionResult& c : r.conditions()) {
          EXPECT_EQ(c.sample_cost_size(), 2);
          EXPECT_EQ(c.sample_distance_size(), 2);
          EXPECT_EQ(c.policy_distance().distance_m_size(), 20);
          EXPECT_TRUE(c.has_policy_cost());
          EXPECT_TRUE(c.has_dual_iterations());
          EXPECT_FALSE(c.c_step_status().empty());
        }
        ASSERT_EQ(r.test_size(), 1);
        EXPECT_EQ(r.test(0).distance().distance_m_size(), 20);
        EXPECT_GT(r.seconds_size(), 3);
        EXPECT_EQ(r.policy_variance_size(), 0);  // never stored by schema 2
        EXPECT_FALSE(r.has_catch_up_s_step());
      }
    }
    // Each value equals its row: the first sample's cost, the second condition's η, a curve's
    // last distance against the row's final_distance_m.
    const CompletedRun& ctrl = runs[0];
    const std::string key = "(SELECT job_id FROM jobs WHERE job_hex = '" + ctrl.job_id + "')";
    auto real = [&](const std::string& sql) { return testing::QueryReal(path, "SELECT (" + sql); };
    EXPECT_EQ(
        ctrl.iterations[1].result.conditions(1).sample_cost(1),
        real(
            "cost) FROM trajectory_costs WHERE iteration = 2 AND kind = 'sample' AND idx = 3 AND job_id = " +
            key));
    EXPECT_EQ(
        ctrl.iterations[1].result.conditions(1).eta(),
        real("eta) FROM condition_stats WHERE iteration = 2 AND condition_index = 1 AND job_id = " +
             key));
    const auto& curve = ctrl.iterations[2].result.conditions(1).sample_distance(0).distance_m();
    EXPECT_EQ(
        curve[curve.size() - 1],
        real(
            "final_distance_m) FROM trajectory_distances WHERE iteration = 3 AND kind = 'sample' AND idx = 2 AND job_id = " +
            key));
    EXPECT_EQ(
        ctrl.iterations[2].columns.sample_unstable,
        QueryInt(path,
                 "SELECT sample_unstable FROM iterations WHERE iteration = 3 AND job_id = " + key));
  }
  EXPECT_EQ(ReadBytes(path), before);  // the reader wrote nothing

  std::unique_ptr<StoreWriter> store = OpenOrDie(path);
  ASSERT_NE(store, nullptr);
  EXPECT_EQ(QueryInt(path, "PRAGMA user_version"), 3);
  // A new sweep in the upgraded file, with the old rows still beside it.
  AddSweepResult added;
  ASSERT_TRUE(store->AddSweep(MakeSweep("more", 1, 1), kT0, &added).ok());
  ASSERT_TRUE(store->Grant(JobHex(0, 0), 1, "w9", kT0 + 1, kT0, "baseline").ok());
  // Attempts of the old file have no compute level (NULL); the new one has its own.
  EXPECT_EQ(QueryText(path,
                      "SELECT group_concat(DISTINCT coalesce(compute_level, 'null')) FROM "
                      "attempts WHERE worker <> 'w9'"),
            "null");
  EXPECT_EQ(QueryText(path, "SELECT compute_level FROM attempts WHERE worker = 'w9'"), "baseline");
  BatchOutcome out;
  ASSERT_TRUE(store->AppendIterations({JobHex(0, 0), 1, MakeRecords(1, 2)}, kT0, &out).ok());
  ASSERT_TRUE(store->Complete(JobHex(0, 0), 1, kT0).ok());
  std::vector<CompletedRun> runs;
  ASSERT_TRUE(store->reader().CompletedRuns("", "", false, &runs).ok());
  ASSERT_EQ(runs.size(), 3u);
  EXPECT_EQ(testing::Bytes(runs[2].iterations[1].result), [] {
    farm::IterationResult r = MakeRecord(2);
    for (farm::ConditionResult& c : *r.mutable_conditions()) c.clear_sample_distance();
    for (farm::HeldOutResult& h : *r.mutable_test()) h.clear_distance();
    return testing::Bytes(r);
  }());
  EXPECT_TRUE(runs[0].iterations[0].from_legacy_rows);
}

// An imitation baseline's rows (sampler "demonstrator" or "mixture", no anchor, no step
// multiplier) go into a store upgraded from schema 2 as into a new one: the writer widens the
// constraints that the old CREATE TABLE kept, without touching a row, once.
TEST(StoreUpgradeTest, AnUpgradedSchemaTwoStoreTakesImitationBaselineRows) {
  TempDir dir;
  const std::string path = dir.File("v2.db");
  CopyFixture(path);
  const std::string rows_before = QueryText(
      path,
      "SELECT group_concat(job_id || ':' || iteration || ':' || sampler || ':' || step_mult) "
      "FROM iterations");
  {
    std::unique_ptr<StoreWriter> store = OpenOrDie(path);
    ASSERT_NE(store, nullptr);
    AddSweepResult added;
    ASSERT_TRUE(store->AddSweep(MakeSweep("bc", 1, 1), kT0, &added).ok());
    ASSERT_TRUE(store->Grant(JobHex(0, 0), 1, "w9", kT0 + 1, kT0, "baseline").ok());
    std::vector<farm::IterationResult> records = MakeRecords(1, 2);
    records[0].set_sampler("demonstrator");
    records[1].set_sampler("mixture");
    for (farm::IterationResult& r : records) {
      r.clear_anchor();
      for (farm::ConditionResult& c : *r.mutable_conditions()) c.clear_step_mult();
    }
    BatchOutcome out;
    const Status s = store->AppendIterations({JobHex(0, 0), 1, records}, kT0, &out);
    ASSERT_TRUE(s.ok()) << s.ToString();
    ASSERT_TRUE(store->Complete(JobHex(0, 0), 1, kT0).ok());
  }
  EXPECT_EQ(QueryText(path, "PRAGMA integrity_check"), "ok");
  EXPECT_EQ(QueryText(path,
                      "SELECT group_concat(sampler || ':' || anchor || ':' || "
                      "coalesce(step_mult, 'null')) FROM iterations WHERE sampler IN "
                      "('demonstrator', 'mixture')"),
            "demonstrator:none:null,mixture:none:null");
  // The old rows are as they were.
  EXPECT_EQ(
      QueryText(path,
                "SELECT group_concat(job_id || ':' || iteration || ':' || sampler || ':' || "
                "step_mult) FROM iterations WHERE sampler NOT IN ('demonstrator', 'mixture')"),
      rows_before);
  // The table's text now has version 3's constraints, and opening again changes nothing more.
  const std::string table =
      QueryText(path, "SELECT sql FROM sqlite_schema WHERE name = 'iterations'");
  EXPECT_NE(table.find("'demonstrator','mixture'"), std::string::npos) << table;
  EXPECT_EQ(table.find("step_mult             REAL NOT NULL"), std::string::npos) << table;
  const std::string version = QueryText(path, "PRAGMA schema_version");
  { ASSERT_NE(OpenOrDie(path), nullptr); }
  EXPECT_EQ(QueryText(path, "PRAGMA schema_version"), version);
  // Readers see the baseline's rows.
  std::unique_ptr<StoreReader> reader;
  ASSERT_TRUE(StoreReader::Open(path, &reader).ok());
  std::vector<CompletedRun> runs;
  ASSERT_TRUE(reader->CompletedRuns("bc", "", false, &runs).ok());
  ASSERT_EQ(runs.size(), 1u);
  ASSERT_EQ(runs[0].iterations.size(), 2u);
  EXPECT_EQ(runs[0].iterations[0].result.sampler(), "demonstrator");
  EXPECT_FALSE(runs[0].iterations[1].result.has_anchor());
}

TEST_F(ResultsStoreTest, ValuesRoundTripIncludingNanInfinityAndDistanceCurves) {
  Submit(MakeSweep("s", 1, 1), 1, 0);
  const std::string job = JobHex(0, 0);
  GrantOk(job, 1);
  farm::IterationResult r = MakeRecord(1);
  r.mutable_conditions(0)->set_sample_cost(3, std::numeric_limits<double>::infinity());
  r.mutable_conditions(0)->set_sample_cost(4, std::numeric_limits<double>::quiet_NaN());
  for (farm::ConditionResult& c : *r.mutable_conditions()) {
    c.set_actual_improvement(std::numeric_limits<double>::quiet_NaN());
  }
  r.mutable_conditions(3)->clear_dual_iterations();
  r.mutable_conditions(3)->clear_c_step_status();
  r.mutable_test(5)->clear_unstable();  // not reported: the count is unknown
  r.mutable_conditions(0)->mutable_sample_distance(0)->clear_distance_m();
  for (double d : {1.0, 2.5, 0.75})
    r.mutable_conditions(0)->mutable_sample_distance(0)->add_distance_m(d);
  AppendOk(job, 1, {r}, 1);
  ASSERT_TRUE(store_->Complete(job, 1, kT0).ok());

  std::vector<CompletedRun> runs;
  ASSERT_TRUE(store_->reader().CompletedRuns("s", "E0", true, &runs).ok());
  ASSERT_EQ(runs.size(), 1u);
  ASSERT_EQ(runs[0].iterations.size(), 1u);
  const StoredIteration& back = runs[0].iterations[0];
  // The message comes back as it was sent, bit for bit (NaN, inf, absent fields, curves, the
  // per-sample flags, the policy variance, the catch-up S-step, the phases in reporting order).
  EXPECT_FALSE(back.from_legacy_rows);
  EXPECT_EQ(testing::Bytes(back.result), testing::Bytes(r));
  EXPECT_FALSE(back.result.conditions(3).has_dual_iterations());
  EXPECT_TRUE(back.result.catch_up_s_step());
  EXPECT_EQ(back.result.policy_variance_size(), 4);
  // The columns derived from it.
  EXPECT_EQ(back.columns.sample_unstable, 1);
  EXPECT_EQ(back.columns.policy_unstable, 1);
  EXPECT_FALSE(back.columns.test_unstable.has_value());
  EXPECT_EQ(back.columns.step_mult, 1.0 + 0.5 + 0.125 * 1.5);  // mean over the 4 conditions
  EXPECT_EQ(back.columns.predicted_improvement, 3.5 + 1.5);
  EXPECT_TRUE(std::isnan(back.columns.actual_improvement));
  EXPECT_EQ(back.columns.seconds, 0.25 + 0.125 + 1.5);
  // Without distances the curves are left out, everything else is the same.
  std::vector<StoredIteration> light;
  ASSERT_TRUE(store_->reader().AttemptIterations(job, 1, false, &light).ok());
  ASSERT_EQ(light.size(), 1u);
  EXPECT_EQ(light[0].result.conditions(0).sample_distance_size(), 0);
  EXPECT_EQ(light[0].result.conditions(0).sample_cost_size(), 5);

  // What the sqlite3 shell sees: NaN as null, inf as inf, the policy variance's mean.
  EXPECT_EQ(QueryInt(path_, "SELECT json_extract(sample_costs, '$[4]') IS NULL FROM iterations"),
            1);
  EXPECT_EQ(QueryInt(path_, "SELECT json_extract(sample_costs, '$[3]') > 1e308 FROM iterations"),
            1);
  EXPECT_EQ(QueryText(path_, "SELECT json_extract(sample_costs, '$[5]') FROM iterations"), "105");
  EXPECT_EQ(QueryInt(path_, "SELECT test_unstable IS NULL FROM iterations"), 1);
  EXPECT_EQ(QueryInt(path_, "SELECT catch_up_s_step FROM iterations"), 1);
  EXPECT_EQ(QueryText(path_, "SELECT policy_variance_mean FROM iterations"), "0.515");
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
  std::vector<JobDetail> running;
  ASSERT_TRUE(store_->reader().ExperimentStatuses("s", &status, &running).ok());
  ASSERT_EQ(status.size(), 2u);
  EXPECT_EQ(status[0].any_job_id, std::min({JobHex(0, 0), JobHex(0, 1), JobHex(0, 2)}));
  // The running job only (E0 seed 1), with the iteration its attempt reached.
  ASSERT_EQ(running.size(), 1u);
  EXPECT_EQ(running[0].job_id, JobHex(0, 1));
  EXPECT_EQ(running[0].state, JobState::kRunning);
  EXPECT_EQ(running[0].last_iteration, 4);
  EXPECT_EQ(status[0].experiment, "E0");
  EXPECT_EQ(status[0].done, 1);
  EXPECT_EQ(status[0].running, 1);
  EXPECT_EQ(status[0].queued, 1);
  ASSERT_EQ(status[0].running_iterations.size(), 1u);
  EXPECT_EQ(status[0].running_iterations[0], (std::pair<std::int64_t, int>{1, 4}));
  EXPECT_EQ(status[1].failed, 1);
  EXPECT_EQ(status[1].queued, 2);

  JobDetail failed;
  ASSERT_TRUE(store_->reader().FindJob(JobHex(1, 0), &failed).ok());
  EXPECT_EQ(failed.state, JobState::kFailed);
  EXPECT_EQ(failed.attempts_used, 2);
  EXPECT_EQ(failed.error,
            "attempt 1 on w1: lost: lease expired; attempt 2 on w2: lost: lease expired again");
  JobDetail handed;
  ASSERT_TRUE(store_->reader().FindJob(JobHex(1, 1), &handed).ok());
  EXPECT_EQ(handed.attempts_used, 0);
  EXPECT_EQ(handed.current_attempt, 1);
  GrantOk(JobHex(1, 1), 2);  // the next attempt number, with the budget intact
  ASSERT_TRUE(store_->Requeue(JobHex(1, 1), 2, AttemptOutcome::kLost, "lost", kT0).ok());
  GrantOk(JobHex(1, 1), 3);
  EXPECT_EQ(store_->Requeue(JobHex(1, 1), 3, AttemptOutcome::kLost, "lost", kT0).code(), Code::kOk);
  EXPECT_EQ(store_->Grant(JobHex(1, 1), 4, "w1", kT0, kT0).code(),
            Code::kWrongState);  // budget spent

  std::vector<JobDetail> details;
  ASSERT_TRUE(store_->reader().JobDetails("s", "E0", &details).ok());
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
  ASSERT_TRUE(store_->reader().ActiveJobs(&active).ok());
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
  std::unique_ptr<StoreWriter> store;
  Status s = StoreWriter::Open(path, StoreOptions(), &store);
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
  std::unique_ptr<StoreWriter> store;
  Status s = StoreWriter::Open(path, StoreOptions(), &store);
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
  std::unique_ptr<StoreWriter> store;
  Status s = StoreWriter::Open(path, StoreOptions(), &store);
  EXPECT_EQ(s.code(), Code::kSchemaMismatch) << s.ToString();
  EXPECT_NE(s.message().find("newer gpsfarm"), std::string::npos) << s.message();
  EXPECT_EQ(ReadBytes(path), before);
}

TEST(ResultsStoreRefusalTest, EmptyFileBecomesAStore) {
  TempDir dir;
  const std::string path = dir.File("empty.db");
  std::ofstream(path).close();
  std::unique_ptr<StoreWriter> store = OpenOrDie(path);
  EXPECT_NE(store, nullptr);
}

}  // namespace
}  // namespace gps::store
