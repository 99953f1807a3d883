// The coordinator's live state: a snapshot of what only this process knows (connected workers,
// leases as renewed in memory), published to the LiveStateSink it was given
// (gps/server/live_state.h; `gpsfarm coordinator --http` connects the dashboard to it). The loop
// publishes; it never waits for a reader.

#include <algorithm>
#include <utility>

#include "coordinator_impl.h"

namespace gps::server::internal {

namespace {
// How often the loop publishes: often enough for a page that polls every second, rare enough to
// cost the loop nothing measurable (a few workers and leases copied).
constexpr TimeMs kLivePeriodMs = 500;
}  // namespace

Status Coordinator::StartLiveState(const std::string& endpoint) {
  endpoint_ = endpoint;
  if (live_ == nullptr) return Status::Ok();
  // Published before the sink opens: a dashboard's first page already shows the workers table.
  PublishLiveState(clock_.NowMs());
  if (const Status s = live_->Open(); !s.ok()) return Logged(Status::InvalidArgument(s.message()));
  live_open_ = true;
  return Status::Ok();
}

void Coordinator::PublishLiveState(TimeMs now) {
  if (live_ == nullptr || now - live_published_ms_ < kLivePeriodMs) return;
  live_published_ms_ = now;
  live::FarmSnapshot snapshot;
  snapshot.taken_ms = now;
  snapshot.coordinator_started_ms = started_ms_;
  snapshot.endpoint = endpoint_;
  snapshot.lease_ms = options_.lease_ms;
  snapshot.heartbeat_ms = options_.heartbeat_ms;
  snapshot.queued = scheduler_.queued_count();
  snapshot.running = scheduler_.running_count();
  // The rate `gpsfarm status` reports: iterations stored over the last two minutes.
  constexpr TimeMs kWindowMs = 120'000;
  const std::int64_t stored = ingestion_.StoredSince(now - kWindowMs);
  const double span_s = static_cast<double>(std::min(kWindowMs, now - started_ms_)) / 1000.0;
  snapshot.iterations_per_second = span_s > 0 ? static_cast<double>(stored) / span_s : 0.0;
  for (const scheduler::Grant& lease : scheduler_.Running()) {
    const auto progress = lifecycle_.progress().find(lease.job_id);
    snapshot.leases.push_back({lease.job_id, lease.attempt, lease.worker,
                               progress != lifecycle_.progress().end() ? progress->second : 0,
                               lease.lease_deadline_ms});
  }
  for (const auto& [routing_id, peer] : peers_.all()) {
    live::LiveWorker w;
    w.name = peer.name;
    w.host = peer.host;
    w.software_version = peer.software_version;
    w.key_name = peer.key_name;
    w.slots = peer.slots;
    w.draining = peer.draining;
    w.last_seen_ms = peer.last_seen_ms;
    for (const live::LiveLease& lease : snapshot.leases) {
      if (lease.worker == peer.name) w.jobs.push_back(lease.job_id);
    }
    snapshot.workers.push_back(std::move(w));
  }
  std::sort(snapshot.workers.begin(), snapshot.workers.end(),
            [](const live::LiveWorker& a, const live::LiveWorker& b) { return a.name < b.name; });
  live_->Publish(std::move(snapshot));
}

}  // namespace gps::server::internal
