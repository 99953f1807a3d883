#pragma once

// The exit statuses of every `gpsfarm` subcommand, in one place (README "Commands"). Libraries
// return a gps::Status; app/ turns it into one of these (gps/app/exit_status.h), and
// gpsfarm_main.cc returns kExitUsage for a command line that does not parse.

namespace gps {

inline constexpr int kExitOk = 0;
/// `run`: some job failed or was cancelled, or the farm broke; `report`: writing the report failed.
inline constexpr int kExitIncomplete = 1;
/// Bad usage or invalid input: bad options, a sweep file that does not load (the message names
/// file, line, column and key), a refused bind, a store that cannot be opened or is busy, a sweep
/// the coordinator refused.
inline constexpr int kExitUsage = 2;
/// `train`: a numerical failure (NaN, or a dual search without a positive-definite solution).
inline constexpr int kExitNumerical = 3;
/// Farm clients: no reply from the coordinator within the timeout.
inline constexpr int kExitUnreachable = 4;
/// `worker`: the coordinator speaks another protocol version.
inline constexpr int kExitRefused = 5;
/// `run`: SIGINT or SIGTERM; the same command continues the run.
inline constexpr int kExitInterrupted = 130;

}  // namespace gps
