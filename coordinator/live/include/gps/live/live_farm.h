#pragma once

// What only a running coordinator knows and the store does not hold: the workers connected now
// (heartbeat age, slots, the jobs each holds) and the lease of every running attempt as renewed
// in memory. The coordinator's event loop builds a FarmSnapshot every few hundred milliseconds and
// publishes it (gps/server/live_state.h); whoever started the coordinator hands it to a LiveFarm,
// which the dashboard's HTTP threads read. Publishing swaps one shared_ptr under a mutex held for
// that swap only, so a reader can never stall the loop, and a snapshot, once published, is
// immutable.

#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

namespace gps::live {

using TimeMs = std::int64_t;

/// A running attempt and its lease.
struct LiveLease {
  std::string job_id;
  int attempt = 0;
  std::string worker;
  int iteration = 0;             ///< the last iteration the worker reported (heartbeat or results)
  TimeMs lease_deadline_ms = 0;  ///< the job is taken away if no progress arrives before this
};

/// A connected worker.
struct LiveWorker {
  std::string name;
  std::string host;
  std::string software_version;  ///< its `gpsfarm --version`; empty if it did not say
  std::string key_name;          ///< the CURVE key it was admitted with; empty without CURVE
  int slots = 0;
  bool draining = false;
  TimeMs last_seen_ms = 0;        ///< its last message (heartbeats come every heartbeat period)
  std::vector<std::string> jobs;  ///< job ids of the attempts it holds
};

/// The coordinator's state at one moment.
struct FarmSnapshot {
  std::int64_t sequence = 0;  ///< set by LiveFarm::Publish: 1, 2, ... (the page polls for a change)
  TimeMs taken_ms = 0;
  TimeMs coordinator_started_ms = 0;
  std::string endpoint;  ///< the ZeroMQ endpoint workers connect to
  std::int64_t lease_ms = 0;
  std::int64_t heartbeat_ms = 0;
  int queued = 0;
  int running = 0;
  double iterations_per_second = 0.0;  ///< stored over the last two minutes
  std::vector<LiveWorker> workers;     ///< by name
  std::vector<LiveLease> leases;       ///< every running attempt, earliest deadline first
};

/// The hand-over point between the coordinator's loop and the dashboard (thread-safe).
class LiveFarm {
 public:
  /// Makes `snapshot` the latest (numbering it). Constant time: one move and one pointer swap.
  void Publish(FarmSnapshot snapshot);
  /// The latest snapshot, or null before the first Publish.
  std::shared_ptr<const FarmSnapshot> Latest() const;

 private:
  mutable std::mutex mutex_;
  std::shared_ptr<const FarmSnapshot> latest_;
  std::int64_t sequence_ = 0;
};

}  // namespace gps::live
