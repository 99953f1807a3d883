#pragma once

#include <spdlog/spdlog.h>

#include <memory>

namespace gps::server::internal {

/// The coordinator's log ("coord"): gps::ProcessLogger, level from GPSFARM_LOG.
std::shared_ptr<spdlog::logger> Log();

}  // namespace gps::server::internal
