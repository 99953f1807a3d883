#pragma once

// The command-line clients of a running coordinator:
//   gpsfarm submit SWEEP [--coordinator ADDR] [--max-attempts N]
//   gpsfarm status [--sweep NAME] [--seeds] [--coordinator ADDR]
//   gpsfarm cancel (--sweep NAME | --job ID) [--coordinator ADDR]
// each with [--curve-secret FILE --server-key FILE] for a CURVE coordinator (gps/farm/curve.h).
// Each sends one request over a DEALER socket and waits (bounded) for the reply. The transport
// (framing, keys, polling) is gps::farm's, shared with the coordinator and the workers. Their
// command lines are registered by app/ (app/src/client_commands.cc).

#include <iosfwd>
#include <string>

#include "gps/base/status.h"
#include "gps/config/sweep.h"
#include "gps/farm/curve.h"
#include "gps/farm/wire.h"

namespace gps::client {

// Outcomes of the client commands: ok, kInvalidArgument (bad arguments, keys that do not load, a
// sweep file that does not load or that the coordinator refused), kUnavailable (no reply within
// the timeout, or an unexpected one). Each failure's message is also written to `err`, as the
// command prints it.

/// Sends `request` to the coordinator at `endpoint` and stores its reply in `*reply`. Fails with
/// kUnavailable when nothing valid arrived within `timeout_ms` (or the connection could not be
/// made), and with kInvalidArgument when the reply was an Error or not a farm envelope. With
/// enabled `curve` keys the socket is a CURVE client. A failed security handshake (our key
/// refused, CURVE on one side only) ends the wait at once with that reason.
Status Request(const std::string& endpoint, const farm::Envelope& request, int timeout_ms,
               farm::Envelope* reply, const farm::CurveClientKeys& curve = {});

struct ClientOptions {
  std::string coordinator = farm::kDefaultEndpoint;
  int timeout_ms = 10'000;
  std::string curve_secret_file;  ///< own secret key (NAME.key); empty: no CURVE
  std::string server_key_file;    ///< the coordinator's public key (NAME.pub)
};

/// `gpsfarm submit`: loads the file (within `limits`; kInvalidArgument with the loader's messages
/// and nothing sent if it does not load), sends it, prints "<sweep>: N new jobs, M already exist".
/// A non-empty `derivation` (--name/--set) sends the derived text (config::DeriveSweepText).
Status RunSubmit(const ClientOptions& options, const std::string& sweep_path, int max_attempts,
                 std::ostream& out, std::ostream& err,
                 const config::SweepDerivation& derivation = {},
                 const config::SweepLimits& limits = {});
/// `gpsfarm status`: per experiment done / running (with iterations) / queued / failed, optional
/// per-seed lines, throughput and ETA.
Status RunStatus(const ClientOptions& options, const std::string& sweep, bool seeds,
                 std::ostream& out, std::ostream& err);
/// `gpsfarm cancel`: cancels a whole sweep or one job; prints how many jobs were cancelled.
Status RunCancel(const ClientOptions& options, const std::string& sweep, const std::string& job_id,
                 std::ostream& out, std::ostream& err);

/// Formats a StatusReply as `gpsfarm status` prints it.
std::string FormatStatus(const farm::StatusReply& reply, bool seeds);

/// A duration as "1h02m", "3m05s" or "42s"; `unknown` for a negative or non-finite value.
std::string FormatDuration(double seconds, const char* unknown = "unknown");

}  // namespace gps::client
