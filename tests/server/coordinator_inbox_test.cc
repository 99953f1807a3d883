// The coordinator's inbox (docs/farm-guide.md, "How far one coordinator goes"), in-process: a
// real coordinator (server::internal::Coordinator, its socket never bound, replies collected in
// an outbox) on a fresh store. Client requests and heartbeats are answered while a backlog of
// results waits, before any of it is handled; the backlog is then stored and acknowledged in
// order; results re-sent after their commit are acknowledged without being stored again or
// checked, while new ones are still checked. By the order of the replies, never by the clock.

#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <map>
#include <memory>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include "coordinator_impl.h"
#include "farm_bench_support.h"
#include "gps/farm/wire.h"
#include "gps/store/reader.h"
#include "gps/store/writer.h"

namespace {

namespace fs = std::filesystem;
using gps::server::internal::Coordinator;

// One experiment, one seed, three iterations of one condition with two samples.
constexpr int kIterations = 3;
constexpr const char* kSweep =
    "name: inbox\nseeds: 1\ndefaults:\n  iterations: 3\n  samples_per_condition: 2\n"
    "  conditions: {training: 1, held_out: 0}\nexperiments:\n  A: {}\n";

class InboxTest : public ::testing::Test {
 protected:
  void SetUp() override {
    setenv("GPSFARM_LOG", "off", 0);
    dir_ = fs::temp_directory_path() / ("gps_inbox_test_" + std::to_string(getpid()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    std::unique_ptr<gps::store::StoreWriter> store;
    ASSERT_TRUE(gps::store::StoreWriter::Open((dir_ / "farm.db").string(), {}, &store).ok());
    gps::server::CoordinatorOptions options;
    options.db_path = (dir_ / "farm.db").string();
    options.lease_ms = 600'000;  // nothing expires during a test
    options.group_commit_ms = 0;
    coordinator_ = std::make_unique<Coordinator>(options, std::move(store),
                                                 gps::server::internal::CurveServerKeys{});
    coordinator_->SetOutboxForTesting(&outbox_);
    gps::farm::Envelope submit;
    submit.mutable_submit()->set_sweep_text(kSweep);
    Send("client", submit);
    ASSERT_EQ(Take().at(0).second.submit_reply().new_jobs(), 1);
    gps::farm::Envelope hello;
    hello.mutable_hello()->set_worker("w");
    hello.mutable_hello()->set_slots(1);
    Send("w", hello);
    Pass();
    for (const auto& [peer, e] : Take()) {
      if (e.has_assign()) {
        job_id_ = e.assign().job_id();
        attempt_ = e.assign().attempt();
      }
    }
    ASSERT_FALSE(job_id_.empty()) << "no job was assigned";
  }
  void TearDown() override {
    coordinator_.reset();
    fs::remove_all(dir_);
  }

  void Send(const std::string& peer, gps::farm::Envelope e) {
    const std::string frame = gps::farm::Encode(std::move(e));
    coordinator_->Receive(peer, 1, zmq::message_t(frame.data(), frame.size()), "");
  }
  void Pass() { coordinator_->Pass(gps::scheduler::SystemClock().NowMs(), false); }
  // The replies so far, decoded, in the order they were sent; the outbox is emptied.
  std::vector<std::pair<std::string, gps::farm::Envelope>> Take() {
    std::vector<std::pair<std::string, gps::farm::Envelope>> out;
    for (const auto& [peer, frame] : outbox_) {
      gps::farm::Envelope e;
      EXPECT_TRUE(gps::farm::Decode(frame.data(), frame.size(), &e).ok);
      out.emplace_back(peer, std::move(e));
    }
    outbox_.clear();
    return out;
  }
  // A Results message of the assigned job with `iterations`, valid for its configuration.
  gps::farm::Envelope Results(const std::vector<int>& iterations) {
    gps::bench::IterationShape shape;
    shape.conditions = 1;
    shape.samples_per_condition = 2;
    shape.held_out = 0;
    shape.steps = 5;
    gps::farm::Envelope e;
    e.mutable_results()->set_job_id(job_id_);
    e.mutable_results()->set_attempt(attempt_);
    for (int i : iterations) {
      gps::farm::IterationResult* r = e.mutable_results()->add_iterations();
      *r = gps::bench::SyntheticIteration(rng_, shape);
      r->set_iteration(i);
    }
    return e;
  }
  // Works the inbox off (each Pass handles one slice and commits it).
  std::vector<std::pair<std::string, gps::farm::Envelope>> Settle() {
    std::vector<std::pair<std::string, gps::farm::Envelope>> out;
    for (int pass = 0; pass < 10'000 && coordinator_->inbox_size() > 0; ++pass) {
      Pass();
      for (auto& reply : Take()) out.push_back(std::move(reply));
    }
    Pass();
    for (auto& reply : Take()) out.push_back(std::move(reply));
    EXPECT_EQ(coordinator_->inbox_size(), 0u);
    return out;
  }
  std::vector<gps::store::StoredIteration> Stored() {
    std::unique_ptr<gps::store::StoreReader> store;
    EXPECT_TRUE(gps::store::StoreReader::Open((dir_ / "farm.db").string(), &store).ok());
    std::vector<gps::store::StoredIteration> stored;
    EXPECT_TRUE(store->AttemptIterations(job_id_, attempt_, false, &stored).ok());
    return stored;
  }

  fs::path dir_;
  Coordinator::Outbox outbox_;
  std::unique_ptr<Coordinator> coordinator_;
  std::string job_id_;
  int attempt_ = 0;
  std::mt19937 rng_{20261221};
};

TEST_F(InboxTest, ClientsAndHeartbeatsAreAnsweredBeforeABacklogOfResults) {
  // A backlog: every iteration, sent again and again (as by workers whose acknowledgements are
  // late), before the coordinator handled any of it.
  constexpr int kCopies = 60;
  for (int copy = 0; copy < kCopies; ++copy) {
    for (int i = 1; i <= kIterations; ++i) Send("w", Results({i}));
  }
  ASSERT_EQ(coordinator_->inbox_size(), static_cast<std::size_t>(kCopies * kIterations));
  gps::farm::Envelope status;
  status.mutable_status()->set_sweep("inbox");
  Send("client", status);
  gps::farm::Envelope heartbeat;
  heartbeat.mutable_heartbeat()->add_progress()->set_job_id(job_id_);
  heartbeat.mutable_heartbeat()->mutable_progress(0)->set_attempt(attempt_);
  heartbeat.mutable_heartbeat()->mutable_progress(0)->set_iteration(kIterations);
  Send("w", heartbeat);
  // Answered at once, with the backlog untouched: nothing of it was acknowledged yet.
  auto replies = Take();
  ASSERT_EQ(replies.size(), 2u);
  EXPECT_EQ(replies[0].first, "client");
  ASSERT_TRUE(replies[0].second.has_status_reply());
  EXPECT_TRUE(replies[0].second.status_reply().ok());
  EXPECT_EQ(replies[0].second.status_reply().workers(), 1);
  EXPECT_EQ(replies[1].first, "w");
  EXPECT_TRUE(replies[1].second.has_heartbeat_ack());
  EXPECT_EQ(coordinator_->inbox_size(), static_cast<std::size_t>(kCopies * kIterations));

  // Then the backlog: every copy acknowledged, nothing refused, each iteration stored once.
  std::map<int, int> acks;
  for (const auto& [peer, e] : Settle()) {
    EXPECT_FALSE(e.has_cancel()) << e.cancel().reason();
    EXPECT_FALSE(e.has_error()) << e.error().message();
    if (e.has_ack()) {
      for (int i : e.ack().iterations()) ++acks[i];
    }
  }
  for (int i = 1; i <= kIterations; ++i) EXPECT_EQ(acks[i], kCopies) << "iteration " << i;
  const auto stored = Stored();
  ASSERT_EQ(stored.size(), static_cast<std::size_t>(kIterations));
  for (int i = 0; i < kIterations; ++i) EXPECT_EQ(stored[i].result.iteration(), i + 1);

  // A status request now still goes first, ahead of results that came before it.
  Send("w", Results({1}));
  Send("client", status);
  replies = Take();
  ASSERT_EQ(replies.size(), 1u);
  EXPECT_TRUE(replies[0].second.has_status_reply());
  EXPECT_EQ(coordinator_->dropped_results(), 0);
}

TEST_F(InboxTest, StatusCountsTheIterationsLeftOfRunningAndQueuedJobs) {
  // A second sweep whose two jobs wait (the one worker slot is taken).
  gps::farm::Envelope submit;
  submit.mutable_submit()->set_sweep_text(
      "name: waiting\nseeds: 2\ndefaults:\n  iterations: 4\n  samples_per_condition: 2\n"
      "  conditions: {training: 1, held_out: 0}\nexperiments:\n  B: {}\n");
  Send("client", submit);
  ASSERT_EQ(Take().at(0).second.submit_reply().new_jobs(), 2);
  Send("w", Results({1, 2}));
  Settle();
  const auto status_of = [&](const std::string& sweep, bool seeds) {
    gps::farm::Envelope request;
    request.mutable_status()->set_sweep(sweep);
    request.mutable_status()->set_seeds(seeds);
    Send("client", request);
    auto replies = Take();
    EXPECT_EQ(replies.size(), 1u);
    EXPECT_TRUE(replies.at(0).second.status_reply().ok());
    return replies.at(0).second.status_reply();
  };
  // The running job has reached iteration 2 of 3; each queued job has all 4 of its own left.
  const gps::farm::StatusReply running = status_of("inbox", false);
  ASSERT_EQ(running.experiments_size(), 1);
  EXPECT_EQ(running.experiments(0).running(), 1);
  EXPECT_EQ(running.experiments(0).iterations_per_job(), kIterations);
  ASSERT_EQ(running.experiments(0).running_seeds_size(), 1);
  EXPECT_EQ(running.experiments(0).running_seeds(0).iteration(), 2);
  EXPECT_EQ(running.remaining_iterations(), kIterations - 2);
  EXPECT_EQ(running.seeds_size(), 0);
  const gps::farm::StatusReply waiting = status_of("waiting", false);
  ASSERT_EQ(waiting.experiments_size(), 1);
  EXPECT_EQ(waiting.experiments(0).queued(), 2);
  EXPECT_EQ(waiting.experiments(0).iterations_per_job(), 4);
  EXPECT_EQ(waiting.remaining_iterations(), 2 * 4);
  const gps::farm::StatusReply all = status_of("", true);
  EXPECT_EQ(all.experiments_size(), 2);
  EXPECT_EQ(all.remaining_iterations(), kIterations - 2 + 2 * 4);
  ASSERT_EQ(all.seeds_size(), 3);
  EXPECT_EQ(all.seeds(0).state(), "running");
  EXPECT_EQ(all.seeds(0).iteration(), 2);
  EXPECT_EQ(all.seeds(1).state(), "queued");
}

TEST_F(InboxTest, ResentCommittedIterationsAreAcknowledgedWithoutBeingStoredAgain) {
  Send("w", Results({1, 2}));
  Settle();
  const auto before = Stored();
  ASSERT_EQ(before.size(), 2u);

  // Iteration 1 again, with other contents and one sample short: it is committed already, so the
  // message is acknowledged at once and the stored row is not touched; iteration 3 with the same
  // fault is new, and is checked: the attempt is refused.
  gps::farm::Envelope again = Results({1});
  again.mutable_results()
      ->mutable_iterations(0)
      ->mutable_conditions(0)
      ->mutable_sample_cost()
      ->RemoveLast();
  Send("w", again);
  auto replies = Settle();
  ASSERT_EQ(replies.size(), 1u);
  ASSERT_TRUE(replies[0].second.has_ack());
  ASSERT_EQ(replies[0].second.ack().iterations_size(), 1);
  EXPECT_EQ(replies[0].second.ack().iterations(0), 1);
  const auto after = Stored();
  ASSERT_EQ(after.size(), 2u);
  EXPECT_EQ(after[0].result.SerializeAsString(), before[0].result.SerializeAsString());

  gps::farm::Envelope fresh = Results({3});
  fresh.mutable_results()
      ->mutable_iterations(0)
      ->mutable_conditions(0)
      ->mutable_sample_cost()
      ->RemoveLast();
  Send("w", fresh);
  bool cancelled = false;
  for (const auto& [peer, e] : Settle()) {
    EXPECT_FALSE(e.has_ack()) << "a new iteration missing a sample was acknowledged";
    cancelled = cancelled || (e.has_cancel() && e.cancel().job_id() == job_id_);
  }
  EXPECT_TRUE(cancelled) << "the attempt sending a short iteration was not stopped";
  EXPECT_EQ(Stored().size(), 2u);
}

}  // namespace
