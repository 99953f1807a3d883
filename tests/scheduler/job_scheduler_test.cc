#include "gps/scheduler/job_scheduler.h"

#include <set>
#include <string>
#include <vector>

#include <gtest/gtest.h>

namespace gps::scheduler {
namespace {

// A clock the test moves by hand: no sleeping, exact deadlines.
class FakeClock final : public Clock {
 public:
  TimeMs NowMs() const override { return now_; }
  void Advance(TimeMs ms) { now_ += ms; }

 private:
  TimeMs now_ = 1'000'000;
};

constexpr TimeMs kLease = 10'000;

JobSpec Spec(const std::string& id, std::int64_t sweep, std::int64_t experiment, std::int64_t seed,
             int max_attempts = 3) {
  return JobSpec{id, QueueKey{sweep, experiment, seed}, max_attempts, ""};
}

class JobSchedulerTest : public ::testing::Test {
 protected:
  JobSchedulerTest() : scheduler_(clock_, SchedulerOptions{kLease, std::nullopt}) {}
  FakeClock clock_;
  JobScheduler scheduler_;
};

TEST_F(JobSchedulerTest, LeasesInSweepThenExperimentThenSeedOrder) {
  // Enqueued out of order on purpose.
  EXPECT_TRUE(scheduler_.Enqueue(Spec("s2e1k0", 2, 1, 0)));
  EXPECT_TRUE(scheduler_.Enqueue(Spec("s1e2k0", 1, 2, 0)));
  EXPECT_TRUE(scheduler_.Enqueue(Spec("s1e1k1", 1, 1, 1)));
  EXPECT_TRUE(scheduler_.Enqueue(Spec("s1e1k0", 1, 1, 0)));
  EXPECT_FALSE(scheduler_.Enqueue(Spec("s1e1k0", 9, 9, 9)));  // known id: ignored
  std::vector<Grant> grants = scheduler_.Lease("w1", 3);
  ASSERT_EQ(grants.size(), 3u);
  EXPECT_EQ(grants[0].job_id, "s1e1k0");
  EXPECT_EQ(grants[1].job_id, "s1e1k1");
  EXPECT_EQ(grants[2].job_id, "s1e2k0");
  for (const Grant& g : grants) {
    EXPECT_EQ(g.attempt, 1);
    EXPECT_EQ(g.worker, "w1");
    EXPECT_EQ(g.lease_deadline_ms, clock_.NowMs() + kLease);
  }
  grants = scheduler_.Lease("w2", 5);
  ASSERT_EQ(grants.size(), 1u);
  EXPECT_EQ(grants[0].job_id, "s2e1k0");
  EXPECT_TRUE(scheduler_.Lease("w3", 2).empty());
  EXPECT_EQ(scheduler_.running_count(), 4);
  EXPECT_EQ(scheduler_.queued_count(), 0);
}

TEST_F(JobSchedulerTest, HeartbeatRenewsTheLeaseAndExpiryRequeuesWithTheNextAttempt) {
  scheduler_.Enqueue(Spec("a", 1, 1, 0));
  scheduler_.Enqueue(Spec("b", 1, 1, 1));
  ASSERT_EQ(scheduler_.Lease("w1", 2).size(), 2u);
  clock_.Advance(kLease - 1);
  Decision hb = scheduler_.Heartbeat("a", 1);
  ASSERT_TRUE(hb.accepted());
  EXPECT_EQ(hb.lease_deadline_ms, clock_.NowMs() + kLease);
  EXPECT_TRUE(scheduler_.Expire(clock_.NowMs()).empty());  // b's deadline is 1 ms away
  clock_.Advance(1);
  std::vector<LostLease> lost = scheduler_.Expire(clock_.NowMs());
  ASSERT_EQ(lost.size(), 1u);
  EXPECT_EQ(lost[0].job_id, "b");
  EXPECT_EQ(lost[0].attempt, 1);
  EXPECT_EQ(lost[0].worker, "w1");
  EXPECT_EQ(lost[0].phase, JobPhase::kQueued);
  EXPECT_EQ(scheduler_.next_deadline_ms(), hb.lease_deadline_ms);

  std::vector<Grant> again = scheduler_.Lease("w2", 1);
  ASSERT_EQ(again.size(), 1u);
  EXPECT_EQ(again[0].job_id, "b");
  EXPECT_EQ(again[0].attempt, 2);
  // The old attempt is fenced off in every message; the new one is not.
  EXPECT_EQ(scheduler_.Heartbeat("b", 1).verdict, Verdict::kStale);
  EXPECT_EQ(scheduler_.Finished("b", 1).verdict, Verdict::kStale);
  EXPECT_EQ(scheduler_.Failed("b", 1, "x", FailureKind::kDeterministic).verdict, Verdict::kStale);
  EXPECT_EQ(scheduler_.HandBack("b", 1, "x").verdict, Verdict::kStale);
  EXPECT_EQ(scheduler_.Heartbeat("zzz", 1).verdict, Verdict::kUnknownJob);
  Decision done = scheduler_.Finished("b", 2);
  ASSERT_TRUE(done.accepted());
  EXPECT_EQ(done.phase, JobPhase::kDone);
  EXPECT_EQ(done.worker, "w2");
  EXPECT_EQ(scheduler_.Finished("b", 2).verdict, Verdict::kStale);  // finished once
  EXPECT_EQ(scheduler_.RunningOn("w1").size(), 1u);
  EXPECT_TRUE(scheduler_.RunningOn("w2").empty());
  EXPECT_EQ(scheduler_.RunningCountOn("w1"), 1);
  EXPECT_EQ(scheduler_.RunningCountOn("w2"), 0);
  EXPECT_EQ(scheduler_.RunningCountOn("nobody"), 0);
  // Every lease at once, earliest deadline first (the dashboard's leases table).
  const std::vector<Grant> running = scheduler_.Running();
  ASSERT_EQ(running.size(), 1u);
  EXPECT_EQ(running[0].worker, "w1");
  EXPECT_EQ(running[0].attempt, scheduler_.Find(running[0].job_id)->current_attempt);
  EXPECT_EQ(running[0].lease_deadline_ms, scheduler_.next_deadline_ms());
}

TEST_F(JobSchedulerTest, ExpiryAfterMaxAttemptsFailsWithAllReasons) {
  scheduler_.Enqueue(Spec("a", 1, 1, 0, /*max_attempts=*/2));
  ASSERT_EQ(scheduler_.Lease("w1", 1).size(), 1u);
  clock_.Advance(kLease);
  ASSERT_EQ(scheduler_.Expire(clock_.NowMs()).size(), 1u);
  ASSERT_EQ(scheduler_.Lease("w2", 1).size(), 1u);
  clock_.Advance(kLease);
  std::vector<LostLease> lost = scheduler_.Expire(clock_.NowMs());
  ASSERT_EQ(lost.size(), 1u);
  EXPECT_EQ(lost[0].attempt, 2);
  EXPECT_EQ(lost[0].phase, JobPhase::kFailed);
  EXPECT_NE(lost[0].reasons.find("attempt 1 on w1: lease expired"), std::string::npos)
      << lost[0].reasons;
  EXPECT_NE(lost[0].reasons.find("attempt 2 on w2: lease expired"), std::string::npos)
      << lost[0].reasons;
  EXPECT_TRUE(scheduler_.Lease("w3", 1).empty());  // a failed job is never leased again
  EXPECT_EQ(scheduler_.Find("a")->phase, JobPhase::kFailed);
  EXPECT_EQ(scheduler_.Find("a")->attempts_used, 2);
}

TEST_F(JobSchedulerTest, FailuresAndHandBacksUseTheBudgetAsDocumented) {
  scheduler_.Enqueue(Spec("det", 1, 1, 0, 3));
  scheduler_.Enqueue(Spec("tra", 1, 1, 1, 2));
  scheduler_.Enqueue(Spec("hb", 1, 1, 2, 1));
  ASSERT_EQ(scheduler_.Lease("w1", 3).size(), 3u);
  Decision det = scheduler_.Failed("det", 1, "NaN in C-step", FailureKind::kDeterministic);
  EXPECT_EQ(det.phase, JobPhase::kFailed);  // with budget left: same seed, same failure
  EXPECT_EQ(det.reasons, "attempt 1 on w1: NaN in C-step");
  EXPECT_EQ(scheduler_.Failed("tra", 1, "bad_alloc", FailureKind::kTransient).phase,
            JobPhase::kQueued);
  // A hand-back with a budget of one: the job comes back and can still run.
  Decision hb = scheduler_.HandBack("hb", 1, "draining");
  EXPECT_EQ(hb.phase, JobPhase::kQueued);
  EXPECT_EQ(scheduler_.Find("hb")->attempts_used, 0);
  std::vector<Grant> grants = scheduler_.Lease("w2", 5);
  ASSERT_EQ(grants.size(), 2u);
  EXPECT_EQ(grants[0].job_id, "tra");
  EXPECT_EQ(grants[0].attempt, 2);
  EXPECT_EQ(grants[1].job_id, "hb");
  EXPECT_EQ(grants[1].attempt, 2);  // a new fencing token even though the budget was refunded
  EXPECT_EQ(scheduler_.Failed("tra", 2, "bad_alloc", FailureKind::kTransient).phase,
            JobPhase::kFailed);
}

TEST_F(JobSchedulerTest, CancelRemovesQueuedAndStopsRunningJobs) {
  scheduler_.Enqueue(Spec("a", 1, 1, 0));
  scheduler_.Enqueue(Spec("b", 1, 1, 1));
  ASSERT_EQ(scheduler_.Lease("w1", 1).size(), 1u);  // a runs
  Decision running = scheduler_.Cancel("a");
  ASSERT_TRUE(running.accepted());
  EXPECT_EQ(running.worker, "w1");
  EXPECT_EQ(running.attempt, 1);
  Decision queued = scheduler_.Cancel("b");
  ASSERT_TRUE(queued.accepted());
  EXPECT_EQ(queued.attempt, 0);
  EXPECT_TRUE(scheduler_.Lease("w1", 2).empty());
  EXPECT_EQ(scheduler_.Heartbeat("a", 1).verdict, Verdict::kStale);
  EXPECT_EQ(scheduler_.Cancel("a").verdict, Verdict::kStale);
  clock_.Advance(10 * kLease);
  EXPECT_TRUE(scheduler_.Expire(clock_.NowMs()).empty());
}

TEST_F(JobSchedulerTest, RestartGivesRunningJobsAGraceLeaseForTheirHolder) {
  std::vector<RestoredJob> persisted = {
      {Spec("q", 1, 1, 1), JobPhase::kQueued, 1, 0, ""},  // handed back earlier
      {Spec("r1", 1, 1, 0), JobPhase::kRunning, 2, 2, "w1"},
      {Spec("r2", 1, 2, 0), JobPhase::kRunning, 1, 1, "w2"},
  };
  EXPECT_EQ(scheduler_.Restore(persisted), 3);
  EXPECT_EQ(scheduler_.Restore(persisted), 0);
  EXPECT_EQ(scheduler_.running_count(), 2);
  // The reconnecting holder continues its attempt; a superseded attempt does not.
  EXPECT_EQ(scheduler_.Heartbeat("r1", 1).verdict, Verdict::kStale);
  clock_.Advance(kLease - 1);
  ASSERT_TRUE(scheduler_.Heartbeat("r1", 2).accepted());
  std::vector<Grant> adopted = scheduler_.RunningOn("w1");
  ASSERT_EQ(adopted.size(), 1u);
  EXPECT_EQ(adopted[0].attempt, 2);
  EXPECT_EQ(scheduler_.RunningCountOn("w1"), 1);
  // The queued job resumes its attempt numbering.
  std::vector<Grant> grants = scheduler_.Lease("w3", 1);
  ASSERT_EQ(grants.size(), 1u);
  EXPECT_EQ(grants[0].job_id, "q");
  EXPECT_EQ(grants[0].attempt, 2);
  // r2's worker never came back: re-leased after one lease from the restart.
  clock_.Advance(1);
  std::vector<LostLease> lost = scheduler_.Expire(clock_.NowMs());
  ASSERT_EQ(lost.size(), 1u);
  EXPECT_EQ(lost[0].job_id, "r2");
  EXPECT_EQ(scheduler_.RunningCountOn("w2"), 0);
  EXPECT_TRUE(scheduler_.RunningOn("w2").empty());
  grants = scheduler_.Lease("w3", 1);
  ASSERT_EQ(grants.size(), 1u);
  EXPECT_EQ(grants[0].job_id, "r2");
  EXPECT_EQ(grants[0].attempt, 2);
  EXPECT_EQ(scheduler_.RunningCountOn("w3"), 2);
  EXPECT_EQ(scheduler_.RunningOn("w3").size(), 2u);
}

TEST_F(JobSchedulerTest, GrantsOnlyJobsOfTheComputeLevelsTheWorkerRuns) {
  JobSpec v3 = Spec("a-v3", 1, 1, 0);
  v3.compute_level = "x86_64_v3";
  JobSpec v4 = Spec("b-v4", 1, 1, 1);
  v4.compute_level = "x86_64_v4";
  JobSpec base = Spec("c-base", 1, 1, 2);
  base.compute_level = "baseline";
  JobSpec any = Spec("d-any", 1, 1, 3);  // no level: any worker
  for (const JobSpec& spec : {v3, v4, base, any}) ASSERT_TRUE(scheduler_.Enqueue(spec));

  // A baseline-only worker skips the v3 and v4 jobs at the head of the queue, in order.
  const std::set<std::string> baseline_only = {"baseline"};
  std::vector<Grant> grants = scheduler_.Lease("old-cpu", 4, &baseline_only);
  ASSERT_EQ(grants.size(), 2u);
  EXPECT_EQ(grants[0].job_id, "c-base");
  EXPECT_EQ(grants[1].job_id, "d-any");
  EXPECT_EQ(scheduler_.queued_count(), 2);
  EXPECT_TRUE(scheduler_.Lease("old-cpu", 4, &baseline_only).empty());

  // A v3 worker takes the v3 job only; the v4 job waits for a v4 worker.
  const std::set<std::string> up_to_v3 = {"baseline", "x86_64_v3"};
  grants = scheduler_.Lease("avx2-cpu", 4, &up_to_v3);
  ASSERT_EQ(grants.size(), 1u);
  EXPECT_EQ(grants[0].job_id, "a-v3");
  EXPECT_EQ(scheduler_.Find("b-v4")->phase, JobPhase::kQueued);

  // A refusal (hand-back) is not a spent attempt: the job keeps its whole budget.
  const Decision d = scheduler_.HandBack("a-v3", 1, "worker lacks compute level x86_64_v3");
  EXPECT_TRUE(d.accepted());
  EXPECT_EQ(scheduler_.Find("a-v3")->attempts_used, 0);

  // Without a level set (nullptr) every job is eligible, as before levels existed.
  grants = scheduler_.Lease("any-cpu", 4);
  ASSERT_EQ(grants.size(), 2u);
  EXPECT_EQ(grants[0].job_id, "a-v3");
  EXPECT_EQ(grants[0].attempt, 2);
  EXPECT_EQ(grants[1].job_id, "b-v4");
}

TEST(JobSchedulerRestartTest, CustomGraceAndOptionValidation) {
  FakeClock clock;
  JobScheduler scheduler(clock, SchedulerOptions{kLease, 500});
  scheduler.Restore({{Spec("r", 1, 1, 0), JobPhase::kRunning, 1, 1, "w1"}});
  EXPECT_EQ(scheduler.next_deadline_ms(), clock.NowMs() + 500);
  std::string why;
  EXPECT_FALSE((SchedulerOptions{0, std::nullopt}).IsValid(&why));
  EXPECT_NE(why.find("lease_ms"), std::string::npos);
  EXPECT_FALSE((SchedulerOptions{kLease, -1}).IsValid(&why));
  EXPECT_TRUE((SchedulerOptions{kLease, 0}).IsValid(&why));
}

}  // namespace
}  // namespace gps::scheduler
