// The coordinator's result ingestion (server::internal::ResultIngestion) through its own
// interface, on a real store in a fresh directory: results are acknowledged only once their group
// commit stored them, re-sent ones are acknowledged without being stored again, results that
// cannot be part of the job or that the store refuses are not acknowledged, and a full inbox
// drops what comes. The clock is a fake one the test sets; what is sent goes to a fake Sender.

#include <gtest/gtest.h>

#include <cstdlib>
#include <random>
#include <string>
#include <tuple>
#include <vector>

#include "component_support.h"
#include "gps/farm/wire.h"
#include "ingestion.h"

namespace {

using gps::server::internal::ExpectedResults;
using gps::server::internal::ResultIngestion;
using gps::server::testing::FakeClock;
using gps::server::testing::FakeSender;
using gps::server::testing::SmallResults;
using gps::server::testing::StoreDir;

constexpr gps::scheduler::TimeMs kGroupCommitMs = 50;
constexpr const char* kSweep =
    "name: ingest\nseeds: 1\ndefaults:\n  iterations: 3\n  samples_per_condition: 2\n"
    "  conditions: {training: 1, held_out: 0}\nexperiments:\n  A: {}\n";

class IngestionTest : public ::testing::Test {
 protected:
  void SetUp() override {
    setenv("GPSFARM_LOG", "off", 0);
    const auto added = store_.Submit(kSweep, clock_.now);
    ASSERT_EQ(added.size(), 1u);
    job_ = added[0].job_id;
    ASSERT_TRUE(store_.writer->Grant(job_, 1, "w", clock_.now + 600'000, clock_.now).ok());
    expected_.iterations = 3;
    expected_.conditions = 1;
    expected_.samples_per_condition = 2;
    expected_.held_out = 0;
  }

  ResultIngestion Make(int max_pending_batches = 64) {
    return ResultIngestion(
        clock_, *store_.writer, sender_,
        [this](const std::string& routing_id, const std::string& job_id, int attempt,
               const std::string& reason, gps::scheduler::TimeMs) {
          refused_.emplace_back(routing_id, job_id, attempt, reason);
        },
        kGroupCommitMs, max_pending_batches);
  }
  gps::farm::Results Results(const std::vector<int>& iterations, int attempt = 1) {
    return SmallResults(rng_, job_, attempt, iterations);
  }
  static std::string Frame(const gps::farm::Results& results) {
    gps::farm::Envelope e;
    *e.mutable_results() = results;
    return gps::farm::Encode(std::move(e));
  }
  // The iterations acknowledged to `peer` by the messages sent so far (emptied).
  std::vector<int> Acked(const std::string& peer = "w") {
    std::vector<int> out;
    for (const auto& [to, e] : sender_.Take()) {
      EXPECT_EQ(to, peer);
      EXPECT_TRUE(e.has_ack()) << "not an acknowledgement: " << e.ShortDebugString();
      for (int i : e.ack().iterations()) out.push_back(i);
    }
    return out;
  }

  FakeClock clock_;
  FakeSender sender_;
  StoreDir store_{"gps_ingestion_test"};
  std::string job_;
  ExpectedResults expected_;
  std::vector<std::tuple<std::string, std::string, int, std::string>> refused_;
  std::mt19937 rng_{20261221};
};

TEST_F(IngestionTest, ResultsAreAcknowledgedOnlyAfterTheirGroupCommitStoredThem) {
  ResultIngestion ingestion = Make();
  int last = -1;
  EXPECT_EQ(ingestion.Add("w", Results({1, 2}), expected_, &last), "");
  EXPECT_EQ(last, 2);
  EXPECT_TRUE(sender_.sent.empty()) << "acknowledged before the commit";
  EXPECT_FALSE(ingestion.CommitDue(clock_.now + kGroupCommitMs - 1));
  ASSERT_TRUE(ingestion.commit_deadline_ms().has_value());
  EXPECT_EQ(*ingestion.commit_deadline_ms(), clock_.now + kGroupCommitMs);
  EXPECT_TRUE(ingestion.CommitDue(clock_.now + kGroupCommitMs));
  EXPECT_TRUE(store_.Stored(job_, 1).empty());
  bool committed = true;
  EXPECT_TRUE(ingestion.Accepted(job_, 1, 2, &committed));
  EXPECT_FALSE(committed) << "waiting for the commit, not committed";

  clock_.now += kGroupCommitMs;
  ingestion.FlushResults();
  EXPECT_EQ(Acked(), (std::vector<int>{1, 2}));
  EXPECT_EQ(store_.Stored(job_, 1).size(), 2u);
  EXPECT_TRUE(ingestion.Accepted(job_, 1, 2, &committed));
  EXPECT_TRUE(committed);
  EXPECT_FALSE(ingestion.Accepted(job_, 2, 2, &committed)) << "another attempt's iteration";
  EXPECT_FALSE(ingestion.commit_deadline_ms().has_value());
  EXPECT_EQ(ingestion.StoredSince(clock_.now), 2);
  EXPECT_EQ(ingestion.StoredSince(clock_.now + 1), 0);
  EXPECT_EQ(ingestion.TakeStoredSince(clock_.now + 1), 0);
  EXPECT_EQ(ingestion.StoredSince(0), 0) << "TakeStoredSince forgot the older commit";
}

TEST_F(IngestionTest, ReSentIterationsAreAcknowledgedWithoutBeingStoredAgain) {
  ResultIngestion ingestion = Make();
  int last = 0;
  ASSERT_EQ(ingestion.Add("w", Results({1}), expected_, &last), "");
  ingestion.FlushResults();
  ASSERT_EQ(Acked(), std::vector<int>{1});
  const std::string stored = store_.Stored(job_, 1).at(0).result.SerializeAsString();

  // Iteration 1 again with other contents, and iteration 2 waiting for its commit: 1 at once
  // (committed), 2 only after its commit; the stored row of 1 is untouched.
  ASSERT_EQ(ingestion.Add("w", Results({2}), expected_, &last), "");
  gps::farm::Results again = Results({1, 2});
  ASSERT_EQ(ingestion.Add("w", again, expected_, &last), "");
  EXPECT_EQ(last, 0) << "nothing new was queued";
  EXPECT_EQ(Acked(), std::vector<int>{1});
  ingestion.FlushResults();
  EXPECT_EQ(Acked(), (std::vector<int>{2, 2})) << "the commit's ack, then the re-sent one's";
  const auto after = store_.Stored(job_, 1);
  ASSERT_EQ(after.size(), 2u);
  EXPECT_EQ(after[0].result.SerializeAsString(), stored);

  // From the message's header alone, only for an attempt that is current.
  const std::string frame = Frame(Results({1, 2}));
  int renewals = 0;
  const auto current = [&](const std::string& job_id, int attempt) {
    ++renewals;
    return job_id == job_ && attempt == 1;
  };
  EXPECT_TRUE(ingestion.AcknowledgeResent("w", frame.data(), frame.size(), current));
  EXPECT_EQ(renewals, 1);
  EXPECT_EQ(Acked(), (std::vector<int>{1, 2}));
  EXPECT_FALSE(ingestion.AcknowledgeResent("w", frame.data(), frame.size(),
                                           [](const std::string&, int) { return false; }))
      << "a superseded attempt's results must go the whole way";
  const std::string fresh = Frame(Results({2, 3}));
  EXPECT_FALSE(ingestion.AcknowledgeResent("w", fresh.data(), fresh.size(), current));
  EXPECT_EQ(renewals, 1) << "a message with a new iteration renewed a lease unread";
  EXPECT_TRUE(sender_.sent.empty());
}

TEST_F(IngestionTest, AnIterationThatCannotBePartOfTheJobQueuesNothingOfItsMessage) {
  ResultIngestion ingestion = Make();
  gps::farm::Results results = Results({1, 4});  // K = 3
  int last = -1;
  const std::string problem = ingestion.Add("w", results, expected_, &last);
  EXPECT_NE(problem.find("iteration 4"), std::string::npos) << problem;
  EXPECT_EQ(last, 0);
  EXPECT_FALSE(ingestion.commit_deadline_ms().has_value()) << "iteration 1 was queued";
  bool committed = false;
  EXPECT_FALSE(ingestion.Accepted(job_, 1, 1, &committed));
  results = Results({2});
  results.mutable_iterations(0)->mutable_conditions(0)->mutable_sample_cost()->RemoveLast();
  EXPECT_NE(ingestion.Add("w", results, expected_, &last).find("condition 1"), std::string::npos);
  ingestion.FlushResults();
  EXPECT_TRUE(sender_.sent.empty());
  EXPECT_TRUE(store_.Stored(job_, 1).empty());
}

TEST_F(IngestionTest, FencedBatchesAreCancelledAndRowsTheStoreRefusesEndTheAttempt) {
  ResultIngestion ingestion = Make();
  int last = 0;
  ASSERT_EQ(ingestion.Add("old", Results({1}, /*attempt=*/2), expected_, &last), "");
  gps::farm::Results invalid = Results({2});
  invalid.mutable_iterations(0)->set_sampler("nonsense");  // the store validates every record
  ASSERT_EQ(ingestion.Add("w", invalid, expected_, &last), "");
  ingestion.FlushResults();
  const auto sent = sender_.Take();
  ASSERT_EQ(sent.size(), 1u);
  EXPECT_EQ(sent[0].first, "old");
  ASSERT_TRUE(sent[0].second.has_cancel()) << "a fenced batch was not cancelled";
  EXPECT_EQ(sent[0].second.cancel().attempt(), 2);
  ASSERT_EQ(refused_.size(), 1u);
  EXPECT_EQ(std::get<0>(refused_[0]), "w");
  EXPECT_EQ(std::get<1>(refused_[0]), job_);
  EXPECT_EQ(std::get<2>(refused_[0]), 1);
  EXPECT_NE(std::get<3>(refused_[0]).find("refused by the store"), std::string::npos);
  EXPECT_TRUE(store_.Stored(job_, 1).empty());
  bool committed = false;
  EXPECT_FALSE(ingestion.Accepted(job_, 1, 2, &committed));
}

TEST_F(IngestionTest, APeersBatchesBeyondItsLimitCommitThoseBeforeThem) {
  ResultIngestion ingestion = Make(/*max_pending_batches=*/2);
  int last = 0;
  ASSERT_EQ(ingestion.Add("w", Results({1}), expected_, &last), "");
  ASSERT_EQ(ingestion.Add("w", Results({2}), expected_, &last), "");
  EXPECT_TRUE(sender_.sent.empty());
  ASSERT_EQ(ingestion.Add("w", Results({3}), expected_, &last), "");
  EXPECT_EQ(Acked(), (std::vector<int>{1, 2})) << "the third batch did not commit the first two";
  EXPECT_EQ(store_.Stored(job_, 1).size(), 2u);
  ingestion.Forget(job_);
  bool committed = false;
  EXPECT_FALSE(ingestion.Accepted(job_, 1, 1, &committed)) << "Forget kept the committed ones";
  EXPECT_TRUE(ingestion.Accepted(job_, 1, 3, &committed)) << "Forget dropped a waiting one";
}

TEST_F(IngestionTest, TheInboxKeepsMessagesInOrderAndDropsResultsBeyondItsBytes) {
  ResultIngestion ingestion = Make();
  ASSERT_TRUE(ingestion.Keep("a", zmq::message_t(std::string("first")), "key-a", true));
  ASSERT_TRUE(ingestion.Keep("b", zmq::message_t(std::string("second")), "", false));
  // One result message larger than the inbox's bytes is dropped; any other message is not.
  EXPECT_FALSE(
      ingestion.Keep("c", zmq::message_t(gps::server::internal::kMaxInboxBytes), "", true));
  EXPECT_EQ(ingestion.dropped_results(), 1);
  EXPECT_EQ(ingestion.inbox_size(), 2u);
  ResultIngestion::Inbound next;
  ASSERT_TRUE(ingestion.TakeNext(&next));
  EXPECT_EQ(next.routing_id, "a");
  EXPECT_EQ(next.frame.to_string(), "first");
  EXPECT_EQ(next.user_id, "key-a");
  ASSERT_TRUE(ingestion.TakeNext(&next));
  EXPECT_EQ(next.routing_id, "b");
  EXPECT_FALSE(ingestion.TakeNext(&next));
  EXPECT_EQ(ingestion.inbox_size(), 0u);
}

}  // namespace
