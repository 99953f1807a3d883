// The coordinator's dashboard (--http): started beside the loop on its own threads with its own
// read-only store connection, and fed a snapshot of what only this process knows (connected
// workers, leases as renewed in memory). The loop publishes; it never waits for the dashboard.

#include <algorithm>
#include <cstdio>
#include <fstream>

#include "coordinator_impl.h"

namespace gps::server::internal {

namespace {
// How often the loop publishes: often enough for a page that polls every second, rare enough to
// cost the loop nothing measurable (a few workers and leases copied).
constexpr TimeMs kLivePeriodMs = 500;
}  // namespace

bool Coordinator::StartDashboard(const std::string& endpoint) {
  endpoint_ = endpoint;
  if (options_.http.empty()) return true;
  live_ = std::make_shared<dashboard::LiveFarm>();
  PublishLiveState(clock_.NowMs());  // the first page already shows the workers table
  dashboard::DashboardOptions dashboard_options;
  dashboard_options.db_path = options_.db_path;
  dashboard_options.http = options_.http;
  dashboard_options.token_file = options_.http_token_file;
  dashboard_options.insecure = options_.http_insecure;
  dashboard_options.live = live_;
  if (const Status s = dashboard::Dashboard::Start(dashboard_options, &dashboard_); !s.ok()) {
    Log()->error("dashboard: {}", s.message());
    return false;
  }
  Log()->info("dashboard at {}", dashboard_->url());
  if (!options_.http_url_file.empty()) {
    const std::string tmp = options_.http_url_file + ".tmp";
    {
      std::ofstream f(tmp, std::ios::trunc);
      f << dashboard_->url() << '\n';
    }
    std::rename(tmp.c_str(), options_.http_url_file.c_str());
  }
  return true;
}

void Coordinator::PublishLiveState(TimeMs now) {
  if (!live_ || now - live_published_ms_ < kLivePeriodMs) return;
  live_published_ms_ = now;
  dashboard::FarmSnapshot snapshot;
  snapshot.taken_ms = now;
  snapshot.coordinator_started_ms = started_ms_;
  snapshot.endpoint = endpoint_;
  snapshot.lease_ms = options_.lease_ms;
  snapshot.heartbeat_ms = options_.heartbeat_ms;
  snapshot.queued = scheduler_.queued_count();
  snapshot.running = scheduler_.running_count();
  // The rate `gpsfarm status` reports: iterations stored over the last two minutes.
  constexpr TimeMs kWindowMs = 120'000;
  std::int64_t stored = 0;
  for (const auto& [t, n] : ingested_) {
    if (t >= now - kWindowMs) stored += n;
  }
  const double span_s = static_cast<double>(std::min(kWindowMs, now - started_ms_)) / 1000.0;
  snapshot.iterations_per_second = span_s > 0 ? static_cast<double>(stored) / span_s : 0.0;
  for (const scheduler::Grant& lease : scheduler_.Running()) {
    const auto progress = progress_.find(lease.job_id);
    snapshot.leases.push_back({lease.job_id, lease.attempt, lease.worker,
                               progress != progress_.end() ? progress->second : 0,
                               lease.lease_deadline_ms});
  }
  for (const auto& [routing_id, peer] : peers_) {
    dashboard::LiveWorker w;
    w.name = peer.name;
    w.host = peer.host;
    w.software_version = peer.software_version;
    w.key_name = peer.key_name;
    w.slots = peer.slots;
    w.draining = peer.draining;
    w.last_seen_ms = peer.last_seen_ms;
    for (const dashboard::LiveLease& lease : snapshot.leases) {
      if (lease.worker == peer.name) w.jobs.push_back(lease.job_id);
    }
    snapshot.workers.push_back(std::move(w));
  }
  std::sort(snapshot.workers.begin(), snapshot.workers.end(),
            [](const dashboard::LiveWorker& a, const dashboard::LiveWorker& b) {
              return a.name < b.name;
            });
  live_->Publish(std::move(snapshot));
}

}  // namespace gps::server::internal
