#pragma once

// The log of a long-running process (coordinator, worker): spdlog to stderr, one line per event as
// "2024-05-01T12:00:00.000 [name] level: message", flushed at info and above. The environment
// variable GPSFARM_LOG (trace, debug, info, warn, error, critical, off) sets the level; the default
// is info.

#include <memory>
#include <string>

namespace spdlog {
class logger;  // callers include <spdlog/spdlog.h> (and link spdlog) to write lines
}  // namespace spdlog

namespace gps {

/// The logger called `name`, created with the settings above on first use (thread-safe).
std::shared_ptr<spdlog::logger> ProcessLogger(const std::string& name);

}  // namespace gps
