// The scheduler driven against the real store, as the coordinator will drive them: every decision
// is persisted with one store call, and a "restarted coordinator" rebuilds the scheduler from the
// store alone.

#include <memory>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "gps/scheduler/job_scheduler.h"
#include "gps/store/writer.h"
#include "store_test_util.h"

namespace gps {
namespace {

using scheduler::JobPhase;
using scheduler::JobScheduler;
using scheduler::Verdict;
using store::testing::JobHex;
using store::testing::MakeRecords;
using store::testing::MakeSweep;
using store::testing::TempDir;

class FakeClock final : public scheduler::Clock {
 public:
  scheduler::TimeMs NowMs() const override { return now_; }
  void Advance(scheduler::TimeMs ms) { now_ += ms; }

 private:
  scheduler::TimeMs now_ = 1'700'000'000'000;
};

constexpr scheduler::TimeMs kLease = 30'000;

// The coordinator's restart conversion: store rows -> scheduler input.
std::vector<scheduler::RestoredJob> ToRestored(const std::vector<store::ActiveJob>& active) {
  std::vector<scheduler::RestoredJob> out;
  for (const store::ActiveJob& j : active) {
    out.push_back({{j.job_id,
                    {j.position.sweep_seq, j.position.experiment_seq, j.position.seed},
                    j.max_attempts,
                    ""},
                   j.state == store::JobState::kRunning ? JobPhase::kRunning : JobPhase::kQueued,
                   j.current_attempt,
                   j.attempts_used,
                   j.worker});
  }
  return out;
}

class Farm {
 public:
  Farm(const std::string& path, FakeClock& clock) : clock_(clock), scheduler_(clock, {kLease, {}}) {
    store::Status s = store::StoreWriter::Open(path, {}, &store_);
    EXPECT_TRUE(s.ok()) << s.ToString();
    std::vector<store::ActiveJob> active;
    EXPECT_TRUE(store_->reader().ActiveJobs(&active).ok());
    scheduler_.Restore(ToRestored(active));
  }
  void Submit(const store::SweepSubmission& sweep) {
    store::AddSweepResult added;
    ASSERT_TRUE(store_->AddSweep(sweep, clock_.NowMs(), &added).ok());
    for (const store::AddedJob& j : added.added) {
      scheduler_.Enqueue({j.job_id,
                          {j.position.sweep_seq, j.position.experiment_seq, j.position.seed},
                          j.max_attempts,
                          ""});
    }
  }
  std::vector<scheduler::Grant> Lease(const std::string& worker, int slots) {
    std::vector<scheduler::Grant> grants = scheduler_.Lease(worker, slots);
    for (const scheduler::Grant& g : grants) {
      store::Status s =
          store_->Grant(g.job_id, g.attempt, g.worker, g.lease_deadline_ms, clock_.NowMs());
      EXPECT_TRUE(s.ok()) << s.ToString();
    }
    return grants;
  }
  // A worker's progress message: heartbeat plus rows; returns whether both layers accepted it.
  bool Progress(const std::string& job, int attempt, int first, int last) {
    const bool fresh = scheduler_.Heartbeat(job, attempt).accepted();
    const store::Status s =
        store_->AppendIterations({job, attempt, MakeRecords(first, last)}, clock_.NowMs());
    EXPECT_EQ(fresh, s.ok()) << "scheduler and store disagree about " << job << "/" << attempt;
    return fresh && s.ok();
  }
  bool Finish(const std::string& job, int attempt) {
    if (!scheduler_.Finished(job, attempt).accepted()) return false;
    EXPECT_TRUE(store_->Complete(job, attempt, clock_.NowMs()).ok());
    return true;
  }
  void Tick() {
    for (const scheduler::LostLease& l : scheduler_.Expire(clock_.NowMs())) {
      store::Status s = l.phase == JobPhase::kFailed
                            ? store_->Fail(l.job_id, l.attempt, store::AttemptOutcome::kLost,
                                           l.reason, clock_.NowMs())
                            : store_->Requeue(l.job_id, l.attempt, store::AttemptOutcome::kLost,
                                              l.reason, clock_.NowMs());
      EXPECT_TRUE(s.ok()) << s.ToString();
    }
  }
  store::StoreWriter& store() { return *store_; }
  JobScheduler& scheduler() { return scheduler_; }

 private:
  FakeClock& clock_;
  JobScheduler scheduler_;
  std::unique_ptr<store::StoreWriter> store_;
};

TEST(StoreSchedulerTest, CoordinatorRestartAndLostWorkerStillCompleteEveryJobOnce) {
  TempDir dir;
  const std::string path = dir.File("farm.db");
  FakeClock clock;
  const std::string a = JobHex(0, 0), b = JobHex(0, 1), c = JobHex(1, 0), d = JobHex(1, 1);
  {
    Farm farm(path, clock);
    farm.Submit(MakeSweep("s", 2, 2));
    std::vector<scheduler::Grant> grants = farm.Lease("w1", 2);
    ASSERT_EQ(grants.size(), 2u);
    EXPECT_EQ(grants[0].job_id, a);
    EXPECT_EQ(grants[1].job_id, b);
    ASSERT_TRUE(farm.Progress(a, 1, 1, 3));
    ASSERT_TRUE(farm.Finish(a, 1));
    ASSERT_TRUE(farm.Progress(b, 1, 1, 2));
  }  // the coordinator dies here; w1 keeps b

  clock.Advance(5'000);
  {
    Farm farm(path, clock);
    EXPECT_EQ(farm.scheduler().running_count(), 1);
    EXPECT_EQ(farm.scheduler().queued_count(), 2);
    farm.Submit(MakeSweep("s", 2, 2));  // resubmitting after the restart adds nothing
    EXPECT_EQ(farm.scheduler().queued_count(), 2);
    // w1 reconnects within the grace lease and continues b's attempt 1.
    clock.Advance(kLease - 1);
    farm.Tick();
    ASSERT_TRUE(farm.Progress(b, 1, 3, 4));
    // w2 takes c and d, then disappears.
    ASSERT_EQ(farm.Lease("w2", 2).size(), 2u);
    ASSERT_TRUE(farm.Progress(c, 1, 1, 1));
    clock.Advance(kLease / 2);
    ASSERT_TRUE(farm.Progress(b, 1, 5, 5));
    ASSERT_TRUE(farm.Finish(b, 1));
    clock.Advance(kLease / 2);
    farm.Tick();  // c and d lose their leases
    std::vector<scheduler::Grant> again = farm.Lease("w1", 2);
    ASSERT_EQ(again.size(), 2u);
    EXPECT_EQ(again[0].job_id, c);
    EXPECT_EQ(again[0].attempt, 2);
    // w2 comes back late: everything from its attempt is refused by both layers.
    EXPECT_FALSE(farm.Progress(c, 1, 2, 3));
    EXPECT_FALSE(farm.Finish(c, 1));
    for (const scheduler::Grant& g : again) {
      ASSERT_TRUE(farm.Progress(g.job_id, g.attempt, 1, 3));
      ASSERT_TRUE(farm.Finish(g.job_id, g.attempt));
    }
  }

  std::unique_ptr<store::StoreWriter> store;
  ASSERT_TRUE(store::StoreWriter::Open(path, {}, &store).ok());
  std::vector<store::CompletedRun> runs;
  ASSERT_TRUE(store->reader().CompletedRuns("s", "", false, &runs).ok());
  ASSERT_EQ(runs.size(), 4u);
  EXPECT_EQ(runs[0].iterations.size(), 3u);  // a
  EXPECT_EQ(runs[1].iterations.size(), 5u);  // b, across the coordinator restart
  EXPECT_EQ(runs[2].attempt, 2);             // c: the dead attempt's iteration is not in its curve
  EXPECT_EQ(runs[2].iterations.size(), 3u);
  EXPECT_EQ(store::testing::QueryInt(path, "SELECT count(*) FROM iterations"), 3 + 5 + 1 + 3 + 3);
  std::vector<store::ExperimentStatus> status;
  ASSERT_TRUE(store->reader().ExperimentStatuses("s", &status).ok());
  ASSERT_EQ(status.size(), 2u);
  EXPECT_EQ(status[0].done, 2);
  EXPECT_EQ(status[1].done, 2);
}

}  // namespace
}  // namespace gps
