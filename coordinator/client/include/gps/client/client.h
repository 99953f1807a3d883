#pragma once

// The command-line clients of a running coordinator (issue 4, item 4):
//   gpsfarm submit SWEEP [--coordinator ADDR] [--max-attempts N]
//   gpsfarm status [--sweep NAME] [--seeds] [--coordinator ADDR]
//   gpsfarm cancel (--sweep NAME | --job ID) [--coordinator ADDR]
// each with [--curve-secret FILE --server-key FILE] for a CURVE coordinator (curve.h).
// Each sends one request over a DEALER socket and waits (bounded) for the reply.

#include <iosfwd>
#include <optional>
#include <string>

#include "gps/client/curve.h"
#include "gps/client/wire.h"
#include "gps/config/sweep.h"

namespace CLI {
class App;
}  // namespace CLI

namespace gps::client {

/// Exit statuses of the client commands.
inline constexpr int kExitOk = 0;
inline constexpr int kExitUsage = 2;        ///< bad arguments or a sweep the coordinator refused
inline constexpr int kExitUnreachable = 4;  ///< no reply from the coordinator within the timeout

/// Sends `request` to the coordinator at `endpoint` and returns its reply, or nullopt (with the
/// reason in `*why`) when nothing valid arrived within `timeout_ms` or the reply was an Error.
/// With enabled `curve` keys the socket is a CURVE client. A failed security handshake (our key
/// refused, CURVE on one side only) ends the wait at once with that reason.
std::optional<farm::Envelope> Request(const std::string& endpoint, const farm::Envelope& request,
                                      int timeout_ms, std::string* why,
                                      const CurveClientKeys& curve = {});

struct ClientOptions {
  std::string coordinator = kDefaultEndpoint;
  int timeout_ms = 10'000;
  std::string curve_secret_file;  ///< own secret key (NAME.key); empty: no CURVE
  std::string server_key_file;    ///< the coordinator's public key (NAME.pub)
};

/// Adds `--name NAME` and repeatable `--set key=value` (a sweep derived from the file) to a
/// command (submit, run).
void AddDerivationOptions(CLI::App* command, config::SweepDerivation* derivation);

/// `gpsfarm submit`: reads the file, sends it, prints "<sweep>: N new jobs, M already exist".
/// A non-empty `derivation` (--name/--set) sends the derived text (config::DeriveSweepText).
int RunSubmit(const ClientOptions& options, const std::string& sweep_path, int max_attempts,
              std::ostream& out, std::ostream& err,
              const config::SweepDerivation& derivation = {});
/// `gpsfarm status`: per experiment done / running (with iterations) / queued / failed, optional
/// per-seed lines, throughput and ETA.
int RunStatus(const ClientOptions& options, const std::string& sweep, bool seeds, std::ostream& out,
              std::ostream& err);
/// `gpsfarm cancel`: cancels a whole sweep or one job; prints how many jobs were cancelled.
int RunCancel(const ClientOptions& options, const std::string& sweep, const std::string& job_id,
              std::ostream& out, std::ostream& err);

/// Formats a StatusReply as `gpsfarm status` prints it.
std::string FormatStatus(const farm::StatusReply& reply, bool seeds);

/// Registers `submit`, `status` and `cancel` on `app`; the chosen command's exit status is written
/// to `*exit_code`. The option storage lives as long as the process (static).
void AddClientCommands(CLI::App& app, int* exit_code);

/// A duration as "1h02m", "3m05s" or "42s"; `unknown` for a negative or non-finite value.
std::string FormatDuration(double seconds, const char* unknown = "unknown");

}  // namespace gps::client
