#pragma once

// The coordinator's connected workers, keyed by the ROUTER routing id of their current
// connection (and found by name): who they are, how many slots they have, when they were last
// heard from, and whether they may be granted a job now.

#include <cstddef>
#include <set>
#include <string>
#include <unordered_map>
#include <vector>

#include "gps/scheduler/job_scheduler.h"

namespace gps::server::internal {

// A connected worker.
struct Peer {
  std::string routing_id;
  std::string name;
  std::string host;
  std::string key_name;          // the ZAP User-Id of its connection (CURVE), else empty
  std::string software_version;  // from its Hello
  // The compute levels it runs (Hello.compute_levels; "baseline" if it lists none), less any it
  // refused a job of: it is granted only jobs of these.
  std::set<std::string> compute_levels;
  int slots = 0;
  bool draining = false;
  scheduler::TimeMs last_seen_ms = 0;
  // A lease of this worker expired and nothing has come from it since: it is silent (cut off,
  // powered down) or its job stalled. It gets no grant until it is heard from again; otherwise a
  // worker that is still counted as connected (5 heartbeats) would be handed the very job just
  // requeued, into a dead connection, and cost it another lease and attempt.
  bool silent_since_lease_loss = false;
};

class PeerTable {
 public:
  // A peer not heard from for 5 heartbeats of `heartbeat_ms` is forgotten (DropSilent).
  explicit PeerTable(scheduler::TimeMs heartbeat_ms) : heartbeat_ms_(heartbeat_ms) {}

  Peer* Find(const std::string& routing_id);
  // The routing id of the named worker's current connection, or null.
  const std::string* RoutingIdOf(const std::string& name) const;
  // The peer of a Hello on `routing_id` from worker `name`, created if new (its other fields are
  // the caller's to fill). An older connection of the same worker is forgotten: it reconnected.
  Peer& Connect(const std::string& routing_id, const std::string& name);
  void Forget(const std::string& routing_id);

  // Anything came from `routing_id` at `now`: it is not silent (if it is a known peer).
  void HeardFrom(const std::string& routing_id, scheduler::TimeMs now);
  // A lease of worker `name` expired: it gets no grant until it is heard from again.
  void LeaseLost(const std::string& name);
  // Whether `peer` may be granted jobs now: not draining and not silent since a lease loss.
  static bool Grantable(const Peer& peer) {
    return !peer.draining && !peer.silent_since_lease_loss;
  }
  // The worker refused a job of `level` (its CPU lacks it): no more jobs of that level for it.
  static void RefuseComputeLevel(Peer& peer, const std::string& level) {
    peer.compute_levels.erase(level);
  }

  // Forgets the peers silent for more than 5 heartbeats (logged); their jobs keep their leases.
  void DropSilent(scheduler::TimeMs now);

  std::size_t size() const { return peers_.size(); }
  // The routing ids of every peer, in the table's order.
  std::vector<std::string> RoutingIds() const;
  const std::unordered_map<std::string, Peer>& all() const { return peers_; }

 private:
  scheduler::TimeMs heartbeat_ms_;
  std::unordered_map<std::string, Peer> peers_;           // by routing id
  std::unordered_map<std::string, std::string> by_name_;  // worker name -> routing id
};

}  // namespace gps::server::internal
