// The coordinator's live state, in-process and without the dashboard (this test does not link
// it): a real coordinator (server::internal::Coordinator, its socket never bound, replies
// collected in an outbox) publishes its connected workers and leases through the LiveStateSink
// it was given (gps/server/live_state.h), a fake one here. The times of the passes are given,
// never read from the clock: the publish period is checked by the order of the calls.

#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "coordinator_impl.h"
#include "gps/farm/wire.h"
#include "gps/live/live_farm.h"
#include "gps/server/live_state.h"
#include "gps/store/writer.h"

namespace {

namespace fs = std::filesystem;
using gps::server::internal::Coordinator;

// One experiment, two seeds: one job runs on the one-slot worker, the other waits.
constexpr const char* kSweep =
    "name: live\nseeds: 2\ndefaults:\n  iterations: 3\n  samples_per_condition: 2\n"
    "  conditions: {training: 1, held_out: 0}\nexperiments:\n  A: {}\n";

// Keeps what it is told, in order.
class FakeSink final : public gps::server::LiveStateSink {
 public:
  gps::Status Open() override {
    ++opened;
    return open_status;
  }
  void Publish(gps::live::FarmSnapshot snapshot) override {
    snapshots.push_back(std::move(snapshot));
  }
  void Close() override { ++closed; }

  gps::Status open_status;
  int opened = 0;
  int closed = 0;
  std::vector<gps::live::FarmSnapshot> snapshots;
};

class CoordinatorLiveStateTest : public ::testing::Test {
 protected:
  void SetUp() override {
    setenv("GPSFARM_LOG", "off", 0);
    dir_ = fs::temp_directory_path() / ("gps_live_state_test_" + std::to_string(getpid()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    std::unique_ptr<gps::store::StoreWriter> store;
    ASSERT_TRUE(gps::store::StoreWriter::Open((dir_ / "farm.db").string(), {}, &store).ok());
    options_.db_path = (dir_ / "farm.db").string();
    options_.lease_ms = 600'000;  // nothing expires during a test
    options_.heartbeat_ms = 1'000;
    options_.group_commit_ms = 0;
    coordinator_ = std::make_unique<Coordinator>(options_, std::move(store),
                                                 gps::server::internal::CurveServerKeys{}, &sink_);
    coordinator_->SetOutboxForTesting(&outbox_);
  }
  void TearDown() override {
    coordinator_.reset();
    fs::remove_all(dir_);
  }

  void Send(const std::string& peer, gps::farm::Envelope e) {
    const std::string frame = gps::farm::Encode(std::move(e));
    coordinator_->Receive(peer, 1, zmq::message_t(frame.data(), frame.size()), "");
  }
  // The job ids assigned so far (the outbox is emptied).
  std::vector<std::string> Assigned() {
    std::vector<std::string> out;
    for (const auto& [peer, frame] : outbox_) {
      gps::farm::Envelope e;
      EXPECT_TRUE(gps::farm::Decode(frame.data(), frame.size(), &e).ok);
      if (e.has_assign()) out.push_back(e.assign().job_id());
    }
    outbox_.clear();
    return out;
  }

  fs::path dir_;
  gps::server::CoordinatorOptions options_;
  FakeSink sink_;
  Coordinator::Outbox outbox_;
  std::unique_ptr<Coordinator> coordinator_;
};

TEST_F(CoordinatorLiveStateTest, TheCoordinatorPublishesItsWorkersAndLeasesThroughItsSink) {
  // Listening: the first snapshot comes before the sink is opened (a page's first look already
  // has the workers table), and holds what the coordinator was started with.
  ASSERT_TRUE(coordinator_->StartLiveState("tcp://127.0.0.1:5555").ok());
  EXPECT_EQ(sink_.opened, 1);
  ASSERT_EQ(sink_.snapshots.size(), 1u);
  const gps::live::FarmSnapshot& first = sink_.snapshots[0];
  EXPECT_EQ(first.endpoint, "tcp://127.0.0.1:5555");
  EXPECT_EQ(first.lease_ms, 600'000);
  EXPECT_EQ(first.heartbeat_ms, 1'000);
  EXPECT_EQ(first.queued, 0);
  EXPECT_EQ(first.running, 0);
  EXPECT_TRUE(first.workers.empty());
  EXPECT_TRUE(first.leases.empty());

  gps::farm::Envelope submit;
  submit.mutable_submit()->set_sweep_text(kSweep);
  Send("client", submit);
  gps::farm::Envelope hello;
  hello.mutable_hello()->set_worker("w1");
  hello.mutable_hello()->set_host("node-7");
  hello.mutable_hello()->set_slots(1);
  hello.mutable_hello()->set_software_version("test-build");
  Send("peer-1", hello);
  const gps::scheduler::TimeMs t = gps::scheduler::SystemClock().NowMs();
  coordinator_->Pass(t + 1'000, false);  // a period after the first snapshot: publishes
  const std::vector<std::string> assigned = Assigned();
  ASSERT_EQ(assigned.size(), 1u);
  ASSERT_EQ(sink_.snapshots.size(), 2u);
  {
    const gps::live::FarmSnapshot& s = sink_.snapshots[1];
    EXPECT_EQ(s.taken_ms, t + 1'000);
    EXPECT_EQ(s.queued, 1);
    EXPECT_EQ(s.running, 1);
    ASSERT_EQ(s.workers.size(), 1u);
    EXPECT_EQ(s.workers[0].name, "w1");
    EXPECT_EQ(s.workers[0].host, "node-7");
    EXPECT_EQ(s.workers[0].software_version, "test-build");
    EXPECT_EQ(s.workers[0].slots, 1);
    EXPECT_FALSE(s.workers[0].draining);
    EXPECT_EQ(s.workers[0].jobs, assigned);
    ASSERT_EQ(s.leases.size(), 1u);
    EXPECT_EQ(s.leases[0].job_id, assigned[0]);
    EXPECT_EQ(s.leases[0].attempt, 1);
    EXPECT_EQ(s.leases[0].worker, "w1");
    EXPECT_EQ(s.leases[0].iteration, 0);
    EXPECT_GT(s.leases[0].lease_deadline_ms, t);
  }

  // Within the period nothing is published, however much changed; after it, the change is there.
  gps::farm::Envelope heartbeat;
  gps::farm::JobProgress* progress = heartbeat.mutable_heartbeat()->add_progress();
  progress->set_job_id(assigned[0]);
  progress->set_attempt(1);
  progress->set_iteration(2);
  heartbeat.mutable_heartbeat()->set_draining(true);
  Send("peer-1", heartbeat);
  coordinator_->Pass(t + 1'499, false);
  EXPECT_EQ(sink_.snapshots.size(), 2u);
  coordinator_->Pass(t + 1'500, false);
  ASSERT_EQ(sink_.snapshots.size(), 3u);
  const gps::live::FarmSnapshot& last = sink_.snapshots[2];
  ASSERT_EQ(last.leases.size(), 1u);
  EXPECT_EQ(last.leases[0].iteration, 2);
  ASSERT_EQ(last.workers.size(), 1u);
  EXPECT_TRUE(last.workers[0].draining);
  EXPECT_EQ(sink_.opened, 1);
  EXPECT_EQ(sink_.closed, 0);  // closed at shutdown only (Run)
}

TEST_F(CoordinatorLiveStateTest, ASinkThatDoesNotOpenStopsTheCoordinatorBeforeItServes) {
  sink_.open_status = gps::Status::InvalidArgument("dashboard: --http: no such address");
  const gps::Status started = coordinator_->StartLiveState("tcp://127.0.0.1:5555");
  EXPECT_FALSE(started.ok());
  EXPECT_EQ(started.message(), "dashboard: --http: no such address");
  EXPECT_EQ(sink_.opened, 1);
  EXPECT_EQ(sink_.snapshots.size(), 1u);
  EXPECT_EQ(sink_.closed, 0);
}

}  // namespace
