#include "gps/base/log.h"

#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

#include <cstdlib>

namespace gps {

std::shared_ptr<spdlog::logger> ProcessLogger(const std::string& name) {
  if (std::shared_ptr<spdlog::logger> existing = spdlog::get(name)) return existing;
  std::shared_ptr<spdlog::logger> logger = spdlog::stderr_color_mt(name);
  logger->set_pattern("%Y-%m-%dT%H:%M:%S.%e [%n] %l: %v");
  logger->flush_on(spdlog::level::info);
  if (const char* level = std::getenv("GPSFARM_LOG")) {
    logger->set_level(spdlog::level::from_str(level));
  }
  return logger;
}

}  // namespace gps
