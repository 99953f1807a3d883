#pragma once

// The one mapping from a library's gps::Status to the exit status of `gpsfarm` (README
// "Commands", "Exit statuses"). The libraries return Status; only app/ knows process exit codes.

#include "gps/base/status.h"

namespace gps::app {

/// The exit status of a subcommand whose work ended with `status`:
///   0    ok;
///   1    kIncomplete (`run`: some job failed or was cancelled, or the farm broke);
///   3    kNumerical (`train`: NaN, or a dual search without a positive-definite solution);
///   4    kUnavailable (farm clients: no reply from the coordinator within the timeout);
///   5    kVersionMismatch (`worker`: the coordinator speaks another protocol version);
///   130  kInterrupted (`run`: SIGINT or SIGTERM; the same command continues the run);
///   2    every other code: bad usage or invalid input (bad options, a sweep file that does not
///        load, a refused bind, a store that cannot be opened or is busy, a refused sweep).
int ExitStatus(const Status& status);

}  // namespace gps::app
