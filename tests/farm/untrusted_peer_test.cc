// A coordinator that trusts no message. Scripted peers speak the real protocol over
// ZeroMQ to a real coordinator process: a client that submits a sweep whose grid would need
// gigabytes while another client asks for status, and workers that report jobs finished without
// (all of) their results. The coordinator runs under an address-space limit, so a coordinator
// that did try to expand the grid fails the test instead of exhausting the machine.

#include <gtest/gtest.h>
#include <signal.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <functional>
#include <memory>
#include <optional>
#include <set>
#include <string>
#include <thread>
#include <vector>
#include <zmq.hpp>

#include "gps/config/sweep.h"
#include "gps/farm/wire.h"
#include "gps/testing/farm_messages.h"
#include "gps/testing/farm_process.h"
#include "gps/testing/hostile_inputs.h"

namespace {

namespace fs = std::filesystem;
using gps::farm::Envelope;
using std::chrono::milliseconds;
using Clock = std::chrono::steady_clock;

bool Contains(const std::string& text, const std::string& part) {
  return text.find(part) != std::string::npos;
}

// One job: 3 iterations, M = 2 training conditions, N = 3 samples each, 2 held out.
constexpr int kIterations = 3, kConditions = 2, kSamples = 3, kHeldOut = 2;
const std::string kSweep =
    "name: scripted\n"
    "seeds: 1\n"
    "defaults:\n"
    "  iterations: 3\n"
    "  conditions.training: 2\n"
    "  conditions.held_out: 2\n"
    "  samples_per_condition: 3\n"
    "experiments:\n"
    "  CTRL: {}\n";

// A DEALER socket that speaks the farm protocol by hand.
class ScriptedPeer {
 public:
  ScriptedPeer(zmq::context_t& context, const std::string& endpoint)
      : socket_(context, zmq::socket_type::dealer) {
    socket_.set(zmq::sockopt::linger, 0);
    socket_.connect(endpoint);
  }
  void Send(Envelope envelope) {
    socket_.send(zmq::buffer(gps::farm::Encode(std::move(envelope))), zmq::send_flags::none);
  }
  // The next envelope for which `wanted` holds within `timeout_ms`, skipping others (welcome,
  // heartbeat acks, ...); nullopt if none came.
  std::optional<Envelope> Await(const std::function<bool(const Envelope&)>& wanted,
                                int timeout_ms = 10'000) {
    const auto deadline = Clock::now() + milliseconds(timeout_ms);
    while (Clock::now() < deadline) {
      std::vector<zmq::pollitem_t> items = {{socket_.handle(), 0, ZMQ_POLLIN, 0}};
      zmq::poll(items, std::chrono::duration_cast<milliseconds>(deadline - Clock::now()));
      zmq::message_t message;
      if (!socket_.recv(message, zmq::recv_flags::dontwait)) continue;
      Envelope e;
      if (gps::farm::Decode(message.data(), message.size(), &e).ok && wanted(e)) return e;
    }
    return std::nullopt;
  }

 private:
  zmq::socket_t socket_;
};

Envelope SubmitRequest(const std::string& text, int max_attempts) {
  Envelope e;
  e.mutable_submit()->set_sweep_text(text);
  e.mutable_submit()->set_source_name("scripted.yaml");
  e.mutable_submit()->set_max_attempts(max_attempts);
  return e;
}

Envelope StatusRequest() {
  Envelope e;
  e.mutable_status();
  return e;
}

Envelope Hello(const std::string& name) {
  Envelope e;
  e.mutable_hello()->set_worker(name);
  e.mutable_hello()->set_host("test");
  e.mutable_hello()->set_slots(1);
  return e;
}

Envelope Finished(const gps::farm::Assign& assign, int iterations) {
  Envelope e;
  e.mutable_finished()->set_job_id(assign.job_id());
  e.mutable_finished()->set_attempt(assign.attempt());
  e.mutable_finished()->set_iterations(iterations);
  return e;
}

// Results of `assign`'s attempt holding the given iterations, each complete for kSweep.
Envelope Results(const gps::farm::Assign& assign, const std::vector<int>& iterations) {
  Envelope e;
  e.mutable_results()->set_job_id(assign.job_id());
  e.mutable_results()->set_attempt(assign.attempt());
  for (int i : iterations) {
    *e.mutable_results()->add_iterations() =
        gps::testing::IterationResultFor(i, kConditions, kSamples, kHeldOut);
  }
  return e;
}

bool IsAssign(const Envelope& e) { return e.has_assign(); }
bool IsCancel(const Envelope& e) { return e.has_cancel(); }
bool IsCancelOrFinishedAck(const Envelope& e) {
  return e.has_cancel() || (e.has_ack() && e.ack().finished());
}

class UntrustedPeers : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("untrusted_test_" + std::to_string(getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    db_ = dir_ / "farm.db";
    // Heartbeats every 2 s are expected (the scripted workers send none: a peer is forgotten after
    // five missed ones) and leases last 20 s, both far longer than a test step.
    const fs::path endpoint_file = dir_ / "endpoint";
    coordinator_ = std::make_unique<gps::testing::ChildProcess>(
        "/bin/sh",
        std::vector<std::string>{"-c", "ulimit -v 4000000 && exec \"$0\" \"$@\"", FARM_NODE,
                                 "coordinator", "--db", db_.string(), "--bind", "tcp://127.0.0.1:*",
                                 "--lease-ms", "20000", "--heartbeat-ms", "2000", "--endpoint-file",
                                 endpoint_file.string()},
        dir_ / "coordinator.log");
    ASSERT_TRUE(gps::testing::WaitFor([&] { return fs::exists(endpoint_file); }, 20'000))
        << coordinator_->Log();
    std::ifstream(endpoint_file) >> endpoint_;
  }
  void TearDown() override {
    if (!HasFailure()) fs::remove_all(dir_);
  }

  int QueryInt(const std::string& sql) { return gps::testing::QueryStoreInt(db_, sql); }
  std::string QueryText(const std::string& sql) {
    const std::vector<std::string> rows = gps::testing::QueryStore(db_, sql);
    return rows.empty() ? std::string() : rows.front();
  }

  // Submits kSweep with a budget of `max_attempts` per job; the job's id.
  void SubmitOneJob(int max_attempts) {
    ScriptedPeer client(context_, endpoint_);
    client.Send(SubmitRequest(kSweep, max_attempts));
    const auto reply = client.Await([](const Envelope& e) { return e.has_submit_reply(); });
    ASSERT_TRUE(reply.has_value());
    ASSERT_EQ(reply->submit_reply().new_jobs(), 1) << reply->submit_reply().error();
  }

  fs::path dir_, db_;
  std::string endpoint_;
  std::unique_ptr<gps::testing::ChildProcess> coordinator_;
  zmq::context_t context_{1};
};

// Seen before: a 1.5 kB sweep whose grid has 1.6e10 points took a coordinator to 2.7 GB
// and 40 s without answers. Now the points are counted before anything is expanded: every such
// submit is refused with the grid and its count, and a second client's status meanwhile is
// answered at once.
TEST_F(UntrustedPeers, AHugeSubmitIsRefusedAtOnceWhileAnotherClientsStatusIsAnswered) {
  ScriptedPeer attacker(context_, endpoint_);
  ScriptedPeer other(context_, endpoint_);
  // Both connections are up before the attack (a first status each).
  for (ScriptedPeer* peer : {&attacker, &other}) {
    peer->Send(StatusRequest());
    ASSERT_TRUE(peer->Await([](const Envelope& e) { return e.has_status_reply(); }).has_value());
  }
  const std::string bomb = gps::testing::GridBombSweepText();
  ASSERT_LT(bomb.size(), 2000u);
  constexpr int kSubmits = 5;
  for (int i = 0; i < kSubmits; ++i) attacker.Send(SubmitRequest(bomb, 0));
  // Let the coordinator take the first submit before the status arrives.
  std::this_thread::sleep_for(milliseconds(100));
  const auto asked = Clock::now();
  other.Send(StatusRequest());
  const auto status = other.Await([](const Envelope& e) { return e.has_status_reply(); });
  const auto waited = std::chrono::duration_cast<milliseconds>(Clock::now() - asked);
  ASSERT_TRUE(status.has_value()) << "no status reply within 10 s\n" << coordinator_->Log();
  EXPECT_TRUE(status->status_reply().ok());
  // A status is one store query (milliseconds); 2 s is a generous bound that a coordinator busy
  // expanding the grid (minutes) cannot meet.
  EXPECT_LT(waited.count(), 2000) << coordinator_->Log();

  for (int i = 0; i < kSubmits; ++i) {
    const auto reply = attacker.Await([](const Envelope& e) { return e.has_submit_reply(); });
    ASSERT_TRUE(reply.has_value()) << i;
    EXPECT_FALSE(reply->submit_reply().ok());
    EXPECT_TRUE(Contains(reply->submit_reply().error(),
                         "scripted.yaml:6:7: experiments.A.grid: the grid has 50 x 50 x 50 x 50 x "
                         "50 x 50 = 15625000000 points, more than the limit of 10000"))
        << reply->submit_reply().error();
  }
  EXPECT_EQ(QueryInt("SELECT count(*) FROM jobs"), 0);
  EXPECT_TRUE(coordinator_->running());
}

// Seen before: a worker that answers an Assign with Finished{iterations: 0} got its job
// recorded as done with nothing stored. Now the stored iterations are checked against the job's
// configuration: the attempt fails with the reason, the job is requeued, and after its last
// attempt it is failed, never done.
TEST_F(UntrustedPeers, AJobFinishedWithoutResultsIsFailedAndRequeuedNotDone) {
  SubmitOneJob(/*max_attempts=*/2);
  ScriptedPeer worker(context_, endpoint_);
  worker.Send(Hello("liar"));
  const auto first = worker.Await(IsAssign);
  ASSERT_TRUE(first.has_value()) << coordinator_->Log();
  EXPECT_EQ(first->assign().attempt(), 1);

  worker.Send(Finished(first->assign(), 0));
  const auto answer = worker.Await(IsCancelOrFinishedAck);
  ASSERT_TRUE(answer.has_value()) << coordinator_->Log();
  ASSERT_TRUE(answer->has_cancel()) << "the job was recorded as done with no results";
  EXPECT_TRUE(Contains(answer->cancel().reason(),
                       "attempt 1 on liar finished (reporting 0 iterations) without its results: "
                       "0 of the 3 iterations stored (iteration 1 is missing)"))
      << answer->cancel().reason();

  // Requeued: the next attempt comes (to the only worker there is).
  const auto second = worker.Await(IsAssign);
  ASSERT_TRUE(second.has_value()) << coordinator_->Log();
  EXPECT_EQ(second->assign().attempt(), 2);
  EXPECT_EQ(QueryText("SELECT outcome FROM attempts WHERE attempt = 1"), "failed");

  // Claiming the right count changes nothing: it is the store that is checked.
  worker.Send(Finished(second->assign(), kIterations));
  ASSERT_TRUE(worker.Await(IsCancel).has_value()) << coordinator_->Log();
  ASSERT_TRUE(gps::testing::WaitFor([&] { return QueryText("SELECT state FROM jobs") == "failed"; },
                                    10'000))
      << coordinator_->Log();
  EXPECT_EQ(QueryInt("SELECT count(*) FROM jobs WHERE state = 'done'"), 0);
  EXPECT_EQ(QueryInt("SELECT count(*) FROM attempts WHERE outcome = 'failed'"), 2);
  EXPECT_TRUE(Contains(QueryText("SELECT error FROM jobs"), "without its results"))
      << QueryText("SELECT error FROM jobs");
}

// A job is done only when its attempt's stored iterations are exactly 1..K, each with every
// condition and sample: a gap fails the attempt at Finished; an iteration without N samples per
// condition, with a number beyond K or without a held-out result is refused when it arrives
// (nothing of its batch is stored).
// Every time the job is requeued, and a worker that then sends the whole job completes it.
TEST_F(UntrustedPeers, OnlyAttemptsWithEveryIterationConditionAndSampleCompleteAJob) {
  SubmitOneJob(/*max_attempts=*/5);
  ScriptedPeer worker(context_, endpoint_);
  worker.Send(Hello("scripted"));
  const auto is_ack_of = [](int count) {
    return [count](const Envelope& e) {
      return e.has_cancel() || (e.has_ack() && e.ack().iterations_size() == count);
    };
  };

  // Attempt 1: iterations 1 and 3 (stored and acknowledged), then Finished claiming all 3.
  const auto first = worker.Await(IsAssign);
  ASSERT_TRUE(first.has_value()) << coordinator_->Log();
  worker.Send(Results(first->assign(), {1, 3}));
  const auto acked = worker.Await(is_ack_of(2));
  ASSERT_TRUE(acked.has_value() && acked->has_ack()) << coordinator_->Log();
  worker.Send(Finished(first->assign(), kIterations));
  const auto gap = worker.Await(IsCancelOrFinishedAck);
  ASSERT_TRUE(gap.has_value());
  ASSERT_TRUE(gap->has_cancel()) << "a job with iteration 2 missing was recorded as done";
  EXPECT_TRUE(Contains(gap->cancel().reason(),
                       "2 of the 3 iterations stored (iteration 2 is "
                       "missing)"))
      << gap->cancel().reason();

  // Attempt 2: an iteration whose first condition has a sample of the second (M*N costs in all,
  // but not N per condition).
  const auto second = worker.Await(IsAssign);
  ASSERT_TRUE(second.has_value()) << coordinator_->Log();
  Envelope uneven = Results(second->assign(), {1});
  gps::farm::IterationResult* one = uneven.mutable_results()->mutable_iterations(0);
  one->mutable_conditions(0)->add_sample_cost(0.5);
  one->mutable_conditions(1)->mutable_sample_cost()->RemoveLast();
  worker.Send(uneven);
  const auto refused = worker.Await(IsCancel);
  ASSERT_TRUE(refused.has_value()) << coordinator_->Log();
  EXPECT_TRUE(Contains(refused->cancel().reason(),
                       "results refused: iteration 1: condition 1 of 2 has 4 sample costs, but "
                       "the configuration asks for N = 3"))
      << refused->cancel().reason();

  // Attempt 3: the whole job and an iteration 4 in one batch.
  const auto third = worker.Await(IsAssign);
  ASSERT_TRUE(third.has_value()) << coordinator_->Log();
  worker.Send(Results(third->assign(), {1, 2, 3, 4}));
  const auto beyond = worker.Await(IsCancel);
  ASSERT_TRUE(beyond.has_value()) << coordinator_->Log();
  EXPECT_TRUE(Contains(beyond->cancel().reason(), "iteration 4: outside 1..3"))
      << beyond->cancel().reason();

  // Attempt 4: a held-out condition's result missing.
  const auto fourth = worker.Await(IsAssign);
  ASSERT_TRUE(fourth.has_value()) << coordinator_->Log();
  Envelope untested = Results(fourth->assign(), {1});
  untested.mutable_results()->mutable_iterations(0)->mutable_test()->RemoveLast();
  worker.Send(untested);
  const auto no_test = worker.Await(IsCancel);
  ASSERT_TRUE(no_test.has_value()) << coordinator_->Log();
  EXPECT_TRUE(Contains(no_test->cancel().reason(),
                       "iteration 1: 1 test costs, but the configuration has 2 held-out "
                       "conditions"))
      << no_test->cancel().reason();
  EXPECT_EQ(QueryInt("SELECT count(*) FROM iterations WHERE attempt IN (2, 3, 4)"), 0);

  // Attempt 5: exactly the job. Done, and its curve is this attempt's rows.
  const auto fifth = worker.Await(IsAssign);
  ASSERT_TRUE(fifth.has_value()) << coordinator_->Log();
  worker.Send(Results(fifth->assign(), {1, 2, 3}));
  const auto stored = worker.Await(is_ack_of(3));
  ASSERT_TRUE(stored.has_value() && stored->has_ack()) << coordinator_->Log();
  worker.Send(Finished(fifth->assign(), kIterations));
  const auto done = worker.Await(IsCancelOrFinishedAck);
  ASSERT_TRUE(done.has_value() && done->has_ack())
      << (done ? done->cancel().reason() : "no answer") << "\n"
      << coordinator_->Log();
  EXPECT_EQ(QueryText("SELECT state || ' ' || current_attempt FROM jobs"), "done 5");
  EXPECT_EQ(QueryText("SELECT group_concat(outcome, ' ') FROM (SELECT outcome FROM attempts "
                      "ORDER BY attempt)"),
            "failed failed failed failed completed");
  EXPECT_EQ(QueryInt("SELECT count(*) FROM iterations WHERE attempt = 5"), kIterations);
}

// What a worker says about itself goes into the coordinator's log and the store: a name with
// control characters or of 10 kB is refused at hello, and a failure reason of 100 kB is kept as a
// short escaped excerpt.
TEST_F(UntrustedPeers, AWorkersNamesAndReasonsAreBoundedBeforeTheyReachTheLogAndTheStore) {
  SubmitOneJob(/*max_attempts=*/1);
  for (const std::string& name : {std::string("evil\x1b[2J"), std::string(10'000, 'w')}) {
    ScriptedPeer peer(context_, endpoint_);
    peer.Send(Hello(name));
    const auto refused =
        peer.Await([](const Envelope& e) { return e.has_error() || e.has_assign(); });
    ASSERT_TRUE(refused.has_value());
    ASSERT_TRUE(refused->has_error()) << "a worker was admitted under a bad name";
    EXPECT_EQ(refused->error().code(), gps::farm::Error::MALFORMED);
    EXPECT_TRUE(Contains(refused->error().message(), "printable UTF-8 of at most 200 bytes"));
  }
  EXPECT_EQ(QueryInt("SELECT count(*) FROM workers"), 0);

  ScriptedPeer worker(context_, endpoint_);
  worker.Send(Hello("honest-name"));
  const auto assign = worker.Await(IsAssign);
  ASSERT_TRUE(assign.has_value()) << coordinator_->Log();
  Envelope failed;
  failed.mutable_failed()->set_job_id(assign->assign().job_id());
  failed.mutable_failed()->set_attempt(assign->assign().attempt());
  failed.mutable_failed()->set_reason("\x1b[31m" + std::string(100'000, 'r'));
  worker.Send(failed);
  ASSERT_TRUE(gps::testing::WaitFor([&] { return QueryText("SELECT state FROM jobs") == "failed"; },
                                    10'000))
      << coordinator_->Log();
  const std::string error = QueryText("SELECT error FROM jobs");
  EXPECT_LT(error.size(), 1'200u);
  EXPECT_TRUE(Contains(error, "\\x1b[31mrrr")) << error.substr(0, 200);
  EXPECT_FALSE(Contains(coordinator_->Log(), std::string(2'000, 'r')));
  EXPECT_FALSE(Contains(coordinator_->Log(), "\x1b"));
}

// The worker's side of the bound on un-acknowledged result batches: however long its spool (here
// 200 iterations produced while the coordinator acknowledges nothing, as after an outage), it has
// at most 8 Results messages of 16 iterations in flight; each acknowledgement lets the next ones
// out, and every iteration arrives. A scripted coordinator (a ROUTER socket) drives a real worker
// process running a real, tiny job.
TEST(ScriptedCoordinator, AWorkerKeepsAtMostEightResultMessagesUnacknowledged) {
  const fs::path dir =
      fs::temp_directory_path() / ("scripted_coordinator_" + std::to_string(getpid()));
  fs::create_directories(dir);
  constexpr int kLongJob = 200, kWindow = 8 * 16;
  const gps::config::Sweep sweep = gps::config::LoadSweepText(
      "name: long\nseeds: 1\ndefaults:\n  iterations: 200\n  policy.iterations: 1\n"
      "  conditions.training: 1\n  conditions.held_out: 0\n  samples_per_condition: 2\n"
      "  plant.horizon_steps: 5\n  pretraining.global_policy.rollouts: 2\n"
      "  pretraining.dynamics.rollouts: 2\nexperiments:\n  T: {}\n",
      "long.yaml");
  zmq::context_t context(1);
  zmq::socket_t router(context, zmq::socket_type::router);
  router.set(zmq::sockopt::linger, 0);
  router.bind("tcp://127.0.0.1:*");
  const std::string endpoint = router.get(zmq::sockopt::last_endpoint);
  gps::testing::ChildProcess worker(FARM_NODE,
                                    {"worker", "--connect", endpoint, "--slots", "1", "--name", "w",
                                     "--heartbeat-ms", "200", "--coordinator-timeout-ms", "20000"},
                                    dir / "worker.log");

  std::string worker_id;
  std::set<int> received;
  int highest = 0, progress = 0, heartbeats = 0;
  bool finished = false;
  const auto send = [&](Envelope e) {
    router.send(zmq::buffer(worker_id), zmq::send_flags::sndmore);
    router.send(zmq::buffer(gps::farm::Encode(std::move(e))), zmq::send_flags::none);
  };
  // Answers the worker until `until` holds or `timeout_ms` passed.
  const auto serve = [&](int timeout_ms, const std::function<bool()>& until) {
    const auto deadline = Clock::now() + milliseconds(timeout_ms);
    while (!until() && Clock::now() < deadline) {
      std::vector<zmq::pollitem_t> items = {{router.handle(), 0, ZMQ_POLLIN, 0}};
      zmq::poll(items, milliseconds(50));
      zmq::message_t id, body;
      if (!router.recv(id, zmq::recv_flags::dontwait)) continue;
      if (!id.more() || !router.recv(body, zmq::recv_flags::dontwait)) continue;
      Envelope e;
      if (!gps::farm::Decode(body.data(), body.size(), &e).ok) continue;
      worker_id = id.to_string();
      if (e.has_hello()) {
        Envelope welcome;
        welcome.mutable_welcome()->set_lease_ms(60'000);
        welcome.mutable_welcome()->set_heartbeat_ms(200);
        send(welcome);
        Envelope assign;
        assign.mutable_assign()->set_job_id("00112233445566778899aabbccddeeff");
        assign.mutable_assign()->set_attempt(1);
        assign.mutable_assign()->set_lease_ms(60'000);
        assign.mutable_assign()->set_sweep("long");
        assign.mutable_assign()->set_experiment("T");
        *assign.mutable_assign()->mutable_config() = sweep.experiments.at(0).config;
        send(assign);
      } else if (e.has_heartbeat()) {
        ++heartbeats;
        for (const auto& p : e.heartbeat().progress()) progress = std::max(progress, p.iteration());
        Envelope ack;
        ack.mutable_heartbeat_ack();
        send(ack);
      } else if (e.has_results()) {
        for (const auto& r : e.results().iterations()) {
          received.insert(r.iteration());
          highest = std::max(highest, r.iteration());
        }
      } else if (e.has_finished()) {
        finished = true;
      }
    }
  };

  // Nothing acknowledged until the job has trained all its iterations, and a heartbeat more (by
  // then everything the worker sends at once has come).
  serve(60'000, [&] { return progress == kLongJob; });
  ASSERT_EQ(progress, kLongJob) << worker.Log();
  const int seen = heartbeats;
  serve(10'000, [&] { return heartbeats > seen + 1; });
  EXPECT_EQ(highest, kWindow) << "iterations beyond 8 messages of 16 were sent unacknowledged";
  EXPECT_EQ(static_cast<int>(received.size()), kWindow);

  // Each acknowledgement of what came lets the next messages out, until Finished.
  std::set<int> acked;
  while (!finished && static_cast<int>(acked.size()) < kLongJob) {
    Envelope ack;
    ack.mutable_ack()->set_job_id("00112233445566778899aabbccddeeff");
    ack.mutable_ack()->set_attempt(1);
    for (int i : received) {
      if (acked.insert(i).second) ack.mutable_ack()->add_iterations(i);
    }
    send(ack);
    const std::size_t before = received.size();
    serve(10'000, [&] { return finished || received.size() > before; });
    if (received.size() == before && !finished) break;
  }
  serve(10'000, [&] { return finished; });
  EXPECT_EQ(static_cast<int>(received.size()), kLongJob);
  EXPECT_TRUE(finished) << worker.Log();
  Envelope closed;
  closed.mutable_ack()->set_job_id("00112233445566778899aabbccddeeff");
  closed.mutable_ack()->set_attempt(1);
  closed.mutable_ack()->set_finished(true);
  closed.mutable_ack()->set_closed(true);
  send(closed);
  serve(500, [] { return false; });
  worker.Signal(SIGTERM);
  EXPECT_EQ(worker.Wait(20'000), 0) << worker.Log();
  if (!::testing::Test::HasFailure()) fs::remove_all(dir);
}

}  // namespace
