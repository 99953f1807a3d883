// A job attempt's lifecycle in the coordinator (server::internal::JobLifecycle) through its own
// interface, over a real scheduler and a real store in a fresh directory: grants go to free,
// heard-from workers with the job's stored configuration; an expired lease requeues the job and
// keeps its silent worker from grants; Finished is believed only when the store holds every
// iteration; failures, hand-backs and cancels end the attempt in the store as well as in the
// scheduler; a restart restores what the store says. The clock is a fake one the test sets; what
// is sent goes to a fake Sender.

#include <gtest/gtest.h>

#include <cstdlib>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "component_support.h"
#include "ingestion.h"
#include "job_lifecycle.h"
#include "peers.h"

namespace {

using gps::scheduler::JobPhase;
using gps::scheduler::TimeMs;
using gps::server::internal::JobLifecycle;
using gps::server::internal::Peer;
using gps::server::internal::PeerTable;
using gps::server::internal::ResultIngestion;
using gps::server::testing::FakeClock;
using gps::server::testing::FakeSender;
using gps::server::testing::SmallResults;
using gps::server::testing::StoreDir;
using gps::store::JobState;

constexpr TimeMs kLeaseMs = 10'000;
constexpr const char* kSweep =
    "name: life\nseeds: 2\ndefaults:\n  iterations: 2\n  samples_per_condition: 2\n"
    "  conditions: {training: 1, held_out: 0}\nexperiments:\n  A: {}\n";

gps::scheduler::SchedulerOptions Leases() {
  gps::scheduler::SchedulerOptions o;
  o.lease_ms = kLeaseMs;
  return o;
}

class JobLifecycleTest : public ::testing::Test {
 protected:
  void SetUp() override {
    setenv("GPSFARM_LOG", "off", 0);
    added_ = store_.Submit(kSweep, clock_.now);
    ASSERT_EQ(added_.size(), 2u);
    lifecycle_.Enqueue(added_);
  }

  Peer& Connect(const std::string& name, int slots) {
    Peer& peer = peers_.Connect(name + "-id", name);
    peer.slots = slots;
    peer.last_seen_ms = clock_.now;
    peer.compute_levels = {"baseline"};
    return peer;
  }
  // The jobs assigned by the messages sent so far (emptied); other messages fail the test.
  std::vector<gps::farm::Assign> Assigned() {
    std::vector<gps::farm::Assign> out;
    for (const auto& [to, e] : sender_.Take()) {
      EXPECT_TRUE(e.has_assign()) << "to " << to << ": " << e.ShortDebugString();
      if (e.has_assign()) out.push_back(e.assign());
    }
    return out;
  }
  gps::store::JobDetail Job(const std::string& job_id) {
    gps::store::JobDetail detail;
    EXPECT_TRUE(store_.writer->reader().FindJob(job_id, &detail).ok());
    return detail;
  }
  gps::farm::Results Results(const std::string& job_id, int attempt,
                             const std::vector<int>& iterations) {
    return SmallResults(rng_, job_id, attempt, iterations);
  }

  FakeClock clock_;
  FakeSender sender_;
  StoreDir store_{"gps_job_lifecycle_test"};
  gps::scheduler::JobScheduler scheduler_{clock_, Leases()};
  PeerTable peers_{1'000};
  ResultIngestion ingestion_{clock_,
                             *store_.writer,
                             sender_,
                             [this](const std::string& routing_id, const std::string& job_id,
                                    int attempt, const std::string& reason, TimeMs now) {
                               lifecycle_.FailUnbelievedAttempt(routing_id, job_id, attempt, reason,
                                                                now);
                             },
                             /*group_commit_ms=*/0,
                             /*max_pending_batches=*/64};
  JobLifecycle lifecycle_{clock_, kLeaseMs,   scheduler_, *store_.writer,
                          peers_, ingestion_, sender_};
  std::vector<gps::store::AddedJob> added_;
  std::mt19937 rng_{20261221};
};

TEST_F(JobLifecycleTest, QueuedJobsGoToFreeSlotsOfWorkersThatMayBeGrantedWithTheirConfiguration) {
  Connect("draining", 4).draining = true;
  Connect("w", 1);
  lifecycle_.GrantAll();
  const auto assigned = Assigned();
  ASSERT_EQ(assigned.size(), 1u) << "one free slot";
  EXPECT_EQ(assigned[0].job_id(), added_[0].job_id) << "queue order";
  EXPECT_EQ(assigned[0].attempt(), 1);
  EXPECT_EQ(assigned[0].lease_ms(), kLeaseMs);
  EXPECT_EQ(assigned[0].sweep(), "life");
  EXPECT_EQ(assigned[0].config().iterations(), 2);
  EXPECT_EQ(Job(added_[0].job_id).state, JobState::kRunning);
  EXPECT_EQ(Job(added_[0].job_id).worker, "w");
  EXPECT_EQ(Job(added_[1].job_id).state, JobState::kQueued);
  EXPECT_EQ(lifecycle_.progress().at(added_[0].job_id), 0);
  lifecycle_.GrantAll();
  EXPECT_TRUE(Assigned().empty()) << "a full worker or a draining one was granted a job";
  EXPECT_EQ(lifecycle_.IterationsOf("life", "A", added_[0].job_id), 2);
}

TEST_F(JobLifecycleTest, AnExpiredLeaseRequeuesTheJobAndItsSilentWorkerWaitsUntilHeardFrom) {
  Connect("w", 1);
  lifecycle_.GrantAll();
  ASSERT_EQ(Assigned().size(), 1u);
  const std::string job = added_[0].job_id;
  clock_.now += kLeaseMs - 1;
  EXPECT_TRUE(lifecycle_.Renew(job, 1));  // renewed: the lease now ends a lease from here
  clock_.now += kLeaseMs + 1;
  lifecycle_.ExpireLeases(clock_.now);
  const auto sent = sender_.Take();
  ASSERT_EQ(sent.size(), 1u);
  EXPECT_EQ(sent[0].first, "w-id");
  ASSERT_TRUE(sent[0].second.has_cancel());
  EXPECT_EQ(sent[0].second.cancel().reason(), "lease expired");
  EXPECT_EQ(Job(job).state, JobState::kQueued);
  EXPECT_FALSE(lifecycle_.Renew(job, 1)) << "the lost attempt is still current";
  lifecycle_.GrantAll();
  EXPECT_TRUE(Assigned().empty()) << "a worker silent since its lease expired was granted";
  peers_.HeardFrom("w-id", clock_.now);
  lifecycle_.GrantAll();
  const auto again = Assigned();
  ASSERT_EQ(again.size(), 1u);
  EXPECT_EQ(again[0].job_id(), job);
  EXPECT_EQ(again[0].attempt(), 2);
}

TEST_F(JobLifecycleTest, FinishedIsBelievedOnlyWhenTheStoreHoldsEveryIteration) {
  Peer& w = Connect("w", 1);
  lifecycle_.GrantAll();
  ASSERT_EQ(Assigned().size(), 1u);
  const std::string job = added_[0].job_id;
  gps::farm::Finished finished;
  finished.set_job_id(job);
  finished.set_attempt(1);
  finished.set_iterations(2);  // what it reports is not evidence
  gps::server::internal::ExpectedResults expected;
  ASSERT_TRUE(lifecycle_.ExpectedResultsOf(job, &expected).ok());
  EXPECT_EQ(expected.iterations, 2);
  int last = 0;
  ASSERT_EQ(ingestion_.Add("w-id", Results(job, 1, {1}), expected, &last), "");
  lifecycle_.OnFinished(w, finished, clock_.now);
  auto sent = sender_.Take();
  ASSERT_EQ(sent.size(), 2u);
  EXPECT_TRUE(sent[0].second.has_ack()) << "the waiting rows are committed first";
  ASSERT_TRUE(sent[1].second.has_cancel()) << "finished without iteration 2, and believed";
  EXPECT_NE(sent[1].second.cancel().reason().find("iteration 2 is missing"), std::string::npos)
      << sent[1].second.cancel().reason();
  EXPECT_EQ(Job(job).state, JobState::kQueued) << "a transient failure with attempts left";

  peers_.HeardFrom("w-id", clock_.now);
  lifecycle_.GrantAll();
  ASSERT_EQ(Assigned().size(), 1u);
  ASSERT_EQ(ingestion_.Add("w-id", Results(job, 2, {1, 2}), expected, &last), "");
  lifecycle_.ProgressAtLeast(job, last);
  EXPECT_EQ(lifecycle_.progress().at(job), 2);
  finished.set_attempt(2);
  lifecycle_.OnFinished(w, finished, clock_.now);
  sent = sender_.Take();
  ASSERT_EQ(sent.size(), 2u);
  ASSERT_TRUE(sent[1].second.has_ack());
  EXPECT_TRUE(sent[1].second.ack().closed());
  EXPECT_TRUE(sent[1].second.ack().finished());
  EXPECT_EQ(Job(job).state, JobState::kDone);
  EXPECT_EQ(lifecycle_.progress().count(job), 0u);
  // A replay after a lost acknowledgement is acknowledged again, and nothing else changes.
  EXPECT_TRUE(lifecycle_.AlreadyFinished(job, 2));
  EXPECT_FALSE(lifecycle_.AlreadyFinished(job, 1));
  lifecycle_.OnFinished(w, finished, clock_.now);
  sent = sender_.Take();
  ASSERT_EQ(sent.size(), 1u);
  EXPECT_TRUE(sent[0].second.ack().finished());
}

TEST_F(JobLifecycleTest, FailuresHandBacksAndCancelsEndTheAttemptInTheStore) {
  Peer& w = Connect("w", 2);
  lifecycle_.GrantAll();
  ASSERT_EQ(Assigned().size(), 2u);
  gps::farm::Failed failed;
  failed.set_job_id(added_[0].job_id);
  failed.set_attempt(1);
  failed.set_deterministic(true);
  failed.set_reason("diverged");
  lifecycle_.OnFailed(w, failed, clock_.now);
  EXPECT_EQ(Job(added_[0].job_id).state, JobState::kFailed);
  auto sent = sender_.Take();
  ASSERT_EQ(sent.size(), 1u);
  EXPECT_TRUE(sent[0].second.ack().closed());
  EXPECT_FALSE(sent[0].second.ack().finished());

  gps::farm::HandBack hand_back;
  hand_back.set_job_id(added_[1].job_id);
  hand_back.set_attempt(1);
  hand_back.set_reason("this CPU lacks the level");
  hand_back.set_refused_compute_level("baseline");
  lifecycle_.OnHandBack(w, hand_back, clock_.now);
  EXPECT_EQ(Job(added_[1].job_id).state, JobState::kQueued);
  EXPECT_TRUE(w.compute_levels.empty()) << "the refused level is still granted to it";
  sent = sender_.Take();
  ASSERT_EQ(sent.size(), 1u);
  EXPECT_TRUE(sent[0].second.ack().closed());
  lifecycle_.GrantAll();
  EXPECT_TRUE(Assigned().empty()) << "granted a job of a level it refused";

  Connect("v", 1);
  lifecycle_.GrantAll();
  ASSERT_EQ(Assigned().size(), 1u);
  gps::store::CancelledJob cancelled;
  ASSERT_TRUE(store_.writer->CancelJob(added_[1].job_id, clock_.now, &cancelled).ok());
  lifecycle_.Cancelled(cancelled);
  sent = sender_.Take();
  ASSERT_EQ(sent.size(), 1u);
  EXPECT_EQ(sent[0].first, "v-id");
  EXPECT_EQ(sent[0].second.cancel().reason(), "cancelled");
  EXPECT_EQ(scheduler_.Find(added_[1].job_id)->phase, JobPhase::kCancelled);
}

TEST_F(JobLifecycleTest, ARestartRestoresRunningAndQueuedJobsFromTheStore) {
  Connect("w", 1);
  lifecycle_.GrantAll();
  ASSERT_EQ(Assigned().size(), 1u);
  gps::scheduler::JobScheduler restarted(clock_, Leases());
  JobLifecycle again(clock_, kLeaseMs, restarted, *store_.writer, peers_, ingestion_, sender_);
  ASSERT_TRUE(again.Restore().ok());
  EXPECT_EQ(restarted.running_count(), 1);
  EXPECT_EQ(restarted.queued_count(), 1);
  EXPECT_FALSE(again.Resumes("v", added_[0].job_id, 1)) << "another worker resumed the attempt";
  EXPECT_FALSE(again.Resumes("w", added_[0].job_id, 2));
  EXPECT_TRUE(again.Resumes("w", added_[0].job_id, 1));
}

}  // namespace
