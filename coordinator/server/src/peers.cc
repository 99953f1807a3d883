#include "peers.h"

#include "log.h"

namespace gps::server::internal {

Peer* PeerTable::Find(const std::string& routing_id) {
  auto it = peers_.find(routing_id);
  return it == peers_.end() ? nullptr : &it->second;
}

const std::string* PeerTable::RoutingIdOf(const std::string& name) const {
  auto it = by_name_.find(name);
  return it == by_name_.end() ? nullptr : &it->second;
}

Peer& PeerTable::Connect(const std::string& routing_id, const std::string& name) {
  if (auto old = by_name_.find(name); old != by_name_.end() && old->second != routing_id) {
    Forget(old->second);  // the worker reconnected on a new socket
  }
  Peer& peer = peers_[routing_id];
  peer.routing_id = routing_id;
  peer.name = name;
  by_name_[name] = routing_id;
  return peer;
}

void PeerTable::Forget(const std::string& routing_id) {
  auto it = peers_.find(routing_id);
  if (it == peers_.end()) return;
  auto named = by_name_.find(it->second.name);
  if (named != by_name_.end() && named->second == routing_id) by_name_.erase(named);
  peers_.erase(it);
}

void PeerTable::HeardFrom(const std::string& routing_id, scheduler::TimeMs now) {
  if (Peer* peer = Find(routing_id)) {
    peer->last_seen_ms = now;
    peer->silent_since_lease_loss = false;
  }
}

void PeerTable::LeaseLost(const std::string& name) {
  if (const std::string* id = RoutingIdOf(name)) {
    if (Peer* peer = Find(*id)) peer->silent_since_lease_loss = true;
  }
}

void PeerTable::DropSilent(scheduler::TimeMs now) {
  std::vector<std::string> silent;
  for (const auto& [id, peer] : peers_) {
    if (now - peer.last_seen_ms > 5 * heartbeat_ms_) silent.push_back(id);
  }
  for (const std::string& id : silent) {
    // Its jobs keep their leases; they are re-leased only when those expire.
    Log()->info("worker {} silent for {} ms: forgotten", peers_[id].name, 5 * heartbeat_ms_);
    Forget(id);
  }
}

std::vector<std::string> PeerTable::RoutingIds() const {
  std::vector<std::string> ids;
  ids.reserve(peers_.size());
  for (const auto& [id, peer] : peers_) ids.push_back(id);
  return ids;
}

}  // namespace gps::server::internal
