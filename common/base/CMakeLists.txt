# The version source is regenerated at every build (write_version.cmake rewrites it only when
# `git describe` changes), so a commit never leaves a stale version in the binary.
set(GPS_VERSION "" CACHE STRING "Source version to report instead of `git describe` (builds without .git)")
set(GPS_VERSION_SOURCE ${CMAKE_CURRENT_BINARY_DIR}/version.cc)
add_custom_target(gps_version_source
  COMMAND ${CMAKE_COMMAND} -DSOURCE_DIR=${PROJECT_SOURCE_DIR} -DOUT=${GPS_VERSION_SOURCE}
          -DVERSION_OVERRIDE=${GPS_VERSION}
          -P ${CMAKE_CURRENT_SOURCE_DIR}/write_version.cmake
  BYPRODUCTS ${GPS_VERSION_SOURCE}
  COMMENT "Checking the source version"
  VERBATIM)

gps_add_library(base
  SOURCES src/random.cc src/smoothed_noise.cc src/status.cc src/hash.cc src/log.cc src/statistics.cc
          src/text.cc src/compute_level.cc
          ${GPS_VERSION_SOURCE}
  PUBLIC_DEPS Eigen3::Eigen
  PRIVATE_DEPS PkgConfig::SODIUM spdlog::spdlog)
add_dependencies(gps_base gps_version_source)
# The x86-64 levels exist in x86-64 builds only (the kernels of common/policy and common/dynamics
# are compiled per level there); CheckComputeLevel refuses them elsewhere.
if(CMAKE_SYSTEM_PROCESSOR MATCHES "^(x86_64|AMD64|amd64)$")
  target_compile_definitions(gps_base PRIVATE GPS_X86_LEVELS=1)
endif()
