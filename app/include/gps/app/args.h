#pragma once

// Argument parsing helpers of the `gpsfarm` command line. Option values are taken as strings and
// converted here, so that every bad value gives one precise line (CLI11's own conversion messages
// are multi-line); a bad value throws UsageError, which main turns into "gpsfarm: <message>" and
// kExitUsage.

#include <cstdint>
#include <stdexcept>
#include <string>

#include "gps/base/status.h"
#include "gps/config/sweep.h"

namespace CLI {
class App;
}  // namespace CLI

namespace gps::app {

/// Bad user input on the command line; what() is one line saying what is wrong.
class UsageError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// A finite double; `what` names the option in the message.
double ParseNumber(const std::string& text, const std::string& what);
/// A non-negative integer (`allow_zero` false: positive).
std::int64_t ParseCount(const std::string& text, const std::string& what, bool allow_zero);

/// Throws UsageError with the message of a failed `status`; nothing if it is ok.
void ThrowIfUsageError(const Status& status);

/// Adds the `--max-...` options of `limits` (in a "Limits" group of the help) to a command: every
/// command that reads sweep files and the coordinator, which reads submitted ones.
void AddSweepLimitOptions(CLI::App* command, config::SweepLimits* limits);

}  // namespace gps::app
