// The coordinator's table of connected workers (server::internal::PeerTable) through its own
// interface: a reconnect replaces the old connection, a lease loss keeps a worker from grants
// until it is heard from again, and a worker silent for more than five heartbeats is forgotten.
// Times are given, never read from the clock.

#include <gtest/gtest.h>

#include <cstdlib>
#include <string>

#include "peers.h"

namespace {

using gps::server::internal::Peer;
using gps::server::internal::PeerTable;

constexpr gps::scheduler::TimeMs kHeartbeatMs = 1'000;

class PeerTableTest : public ::testing::Test {
 protected:
  void SetUp() override { setenv("GPSFARM_LOG", "off", 0); }
  PeerTable peers_{kHeartbeatMs};
};

TEST_F(PeerTableTest, AWorkerIsFoundByItsConnectionAndByItsName) {
  Peer& w = peers_.Connect("id-1", "w");
  EXPECT_EQ(w.routing_id, "id-1");
  EXPECT_EQ(w.name, "w");
  ASSERT_EQ(peers_.Find("id-1"), &w);
  ASSERT_NE(peers_.RoutingIdOf("w"), nullptr);
  EXPECT_EQ(*peers_.RoutingIdOf("w"), "id-1");
  EXPECT_EQ(peers_.Find("id-2"), nullptr);
  EXPECT_EQ(peers_.RoutingIdOf("v"), nullptr);
  EXPECT_EQ(peers_.size(), 1u);
}

TEST_F(PeerTableTest, AReconnectOfTheSameWorkerForgetsItsOldConnection) {
  peers_.Connect("old", "w").slots = 4;
  peers_.Connect("other", "v");
  Peer& again = peers_.Connect("new", "w");
  EXPECT_EQ(again.slots, 0) << "the new connection is a new peer";
  EXPECT_EQ(peers_.Find("old"), nullptr);
  EXPECT_EQ(*peers_.RoutingIdOf("w"), "new");
  EXPECT_EQ(peers_.size(), 2u);
  // Forgetting a connection that is no longer the worker's keeps the name on the current one.
  peers_.Forget("old");
  EXPECT_EQ(*peers_.RoutingIdOf("w"), "new");
  peers_.Forget("new");
  EXPECT_EQ(peers_.RoutingIdOf("w"), nullptr);
  EXPECT_EQ(peers_.RoutingIds(), std::vector<std::string>{"other"});
}

TEST_F(PeerTableTest, ALeaseLossKeepsAWorkerFromGrantsUntilItIsHeardFromAgain) {
  Peer& w = peers_.Connect("id", "w");
  EXPECT_TRUE(PeerTable::Grantable(w));
  peers_.LeaseLost("w");
  EXPECT_TRUE(w.silent_since_lease_loss);
  EXPECT_FALSE(PeerTable::Grantable(w));
  peers_.LeaseLost("nobody");  // a worker no longer connected: nothing to mark
  peers_.HeardFrom("id", 5'000);
  EXPECT_EQ(w.last_seen_ms, 5'000);
  EXPECT_TRUE(PeerTable::Grantable(w));
  w.draining = true;
  EXPECT_FALSE(PeerTable::Grantable(w));
}

TEST_F(PeerTableTest, AWorkerSilentForMoreThanFiveHeartbeatsIsForgotten) {
  peers_.Connect("a", "a").last_seen_ms = 10'000;
  peers_.Connect("b", "b").last_seen_ms = 12'000;
  peers_.DropSilent(10'000 + 5 * kHeartbeatMs);  // exactly five heartbeats: kept
  EXPECT_EQ(peers_.size(), 2u);
  peers_.DropSilent(10'000 + 5 * kHeartbeatMs + 1);
  EXPECT_EQ(peers_.Find("a"), nullptr);
  EXPECT_EQ(peers_.RoutingIdOf("a"), nullptr);
  ASSERT_NE(peers_.Find("b"), nullptr);
  peers_.HeardFrom("b", 20'000);
  peers_.DropSilent(20'000 + 5 * kHeartbeatMs);
  EXPECT_EQ(peers_.size(), 1u);
}

TEST_F(PeerTableTest, ARefusedComputeLevelIsNoLongerGranted) {
  Peer& w = peers_.Connect("id", "w");
  w.compute_levels = {"baseline", "x86_64_v3"};
  PeerTable::RefuseComputeLevel(w, "x86_64_v3");
  EXPECT_EQ(w.compute_levels, (std::set<std::string>{"baseline"}));
}

}  // namespace
