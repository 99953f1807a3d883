#pragma once

#include <spdlog/spdlog.h>

#include <memory>

#include "gps/base/status.h"

namespace gps::server::internal {

/// The coordinator's log ("coord"): gps::ProcessLogger, level from GPSFARM_LOG.
std::shared_ptr<spdlog::logger> Log();

/// Logs a failed `status`'s message as the coordinator's error line and returns it: the failures
/// that end the coordinator are told in its log, where its other lines are, and the caller maps
/// the Status to an exit status without printing it again.
Status Logged(Status status);

}  // namespace gps::server::internal
