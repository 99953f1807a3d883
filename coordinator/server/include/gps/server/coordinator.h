#pragma once

// The farm's coordinator process (`gpsfarm coordinator --db PATH --bind ADDR`; its command line,
// and the dashboard it serves with --http, are app/'s).
//
// One thread owns everything: a ROUTER socket polled with zmq::poll (Debian's libzmq has no draft
// poller), the job state machine (gps::scheduler) and the results store (gps::store, the only
// writer). Each wake-up drains every waiting message, stores all iteration results of that pass in
// one transaction (group commit) and only then sends their acknowledgements. Leases: a running
// attempt that gets no progress for lease_ms is taken away; the job is queued for its next attempt
// or failed once max_attempts are spent. Messages of superseded attempts are answered with Cancel.
// Malformed, truncated and wrong-version messages are refused with an Error reply and a log line.
// Security (item 8): loopback binds need no keys; any other bind needs CURVE keys and an allow-list
// (or an explicit --insecure, which warns).
// A restarted coordinator rebuilds its state from the store alone (running jobs keep their worker
// for one lease so that it can reconnect and continue).

#include <cstdint>
#include <iosfwd>
#include <string>

#include "gps/base/status.h"
#include "gps/config/sweep.h"
#include "gps/server/live_state.h"
#include "proto/experiment.pb.h"

namespace gps::server {

struct CoordinatorOptions {
  std::string db_path;
  std::string bind = "tcp://127.0.0.1:5555";  ///< "tcp://127.0.0.1:*" picks a free port
  /// The coordinator's CURVE secret key file (`gpsfarm keys` NAME.key; a NAME.pub beside it must
  /// match). Given together with `allow`, the ROUTER is a CURVE server and an in-process ZAP
  /// handler admits only the listed public keys (refusals are logged with the key).
  std::string curve_secret_file;
  /// Admitted workers' and clients' public keys: a directory of `*.pub` files or a list file with
  /// one Z85 key (and optionally a name) per line (gps::farm::LoadAllowList).
  std::string allow_path;
  /// Allow a non-loopback bind without CURVE keys (warns). Without this flag a non-loopback bind
  /// needs `curve_secret_file` and `allow_path`; loopback binds need neither.
  bool insecure = false;
  std::int64_t lease_ms = 60'000;     ///< job lease without progress
  std::int64_t heartbeat_ms = 1'000;  ///< expected worker heartbeat period
  int max_attempts = 3;               ///< default attempt budget of submitted jobs
  /// Bounds on submitted sweep files, the same --max-... options as every command that reads one
  /// (config::SweepLimits); `jobs` is what one submission may add.
  config::SweepLimits sweep_limits;
  /// Largest message accepted [bytes] (ZMQ_MAXMSGSIZE): libzmq disconnects a peer that sends a
  /// larger one before buffering it. Workers keep their messages near 1 MiB.
  std::int64_t max_message_bytes = std::int64_t{64} << 20;
  /// Result batches of one worker that may wait for the next group commit; one more makes the
  /// coordinator commit (and acknowledge) at once, so a flood costs a bounded amount of memory.
  int max_pending_batches = 64;
  /// Group commit: received results wait at most this long for more before they are committed
  /// (and acknowledged) in one transaction. 0 commits at every wake-up of the loop, which under a
  /// steady trickle of results from many workers is one transaction, with its WAL writes and
  /// fsync, per message (docs/farm-guide.md "How far one coordinator goes").
  std::int64_t group_commit_ms = 50;
  /// Written (atomically) with the bound endpoint once listening, e.g. for tests using port "*".
  std::string endpoint_file;
  /// True if usable; otherwise `why` says what is wrong.
  bool IsValid(std::string* why) const;
};

/// Runs the coordinator until SIGINT or SIGTERM. Log lines go to stderr (gps::ProcessLogger).
/// With `live`, its workers and leases are published there (gps/server/live_state.h; `live` must
/// outlive the call). Returns Ok after a stop signal, and kInvalidArgument when it cannot start
/// (bad options, a refused bind, a store that cannot be opened, a sink that does not open). The
/// error is already in the log: the caller does not print it.
Status RunCoordinator(const CoordinatorOptions& options, LiveStateSink* live = nullptr);

/// The text stored as experiments.config_text: config::ResolvedConfigText (YAML, readable in the
/// sqlite3 shell, and exact when read back).
std::string StoredConfigText(const config::ExperimentConfig& config);
/// Reads StoredConfigText back (config::ParseResolvedConfigText); kInvalidArgument if it is not
/// such a text.
Status ParseStoredConfigText(const std::string& text, config::ExperimentConfig* out);
/// BLAKE2b-128 of config::CanonicalText(config), 32 lower-case hex digits (experiments.config_hash).
std::string ConfigHash(const config::ExperimentConfig& config);

}  // namespace gps::server
