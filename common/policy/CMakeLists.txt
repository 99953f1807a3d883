# The network kernels are compiled once per compute level (gps/base/compute_level.h,
# src/mlp_kernels.h): one object library per level, each with its own -march. On x86-64 that is
# baseline, x86-64-v3 and x86-64-v4; on every other architecture (aarch64 …) only the baseline
# object exists and CheckComputeLevel() refuses the x86 levels.
set(GPS_POLICY_LEVELS baseline)
if(CMAKE_SYSTEM_PROCESSOR MATCHES "^(x86_64|AMD64|amd64)$")
  list(APPEND GPS_POLICY_LEVELS x86_64_v3 x86_64_v4)
endif()
# For the tests (tests/policy) and benchmarks that check or time every level.
set_property(GLOBAL PROPERTY GPS_POLICY_LEVELS ${GPS_POLICY_LEVELS})

set(level_objects)
foreach(level IN LISTS GPS_POLICY_LEVELS)
  set(target gps_policy_kernels_${level})
  add_library(${target} OBJECT src/mlp_kernels_${level}.cc)
  target_link_libraries(${target} PRIVATE Eigen3::Eigen gps::warnings)
  if(NOT level STREQUAL "baseline")
    # x86_64_v3 → -march=x86-64-v3. No fused multiply-adds but Eigen's own (see the header).
    string(REPLACE "_" "-" march "${level}")
    # GCC 12 warns of maybe-uninitialised variables inside its own AVX-512 intrinsics headers
    # when Eigen's packet code is inlined (a false positive of the headers, not of this code);
    # clang has no such warning (and rejects the option).
    target_compile_options(${target} PRIVATE -march=${march} -ffp-contract=off
                                             $<$<CXX_COMPILER_ID:GNU>:-Wno-maybe-uninitialized>)
  endif()
  list(APPEND level_objects $<TARGET_OBJECTS:${target}>)
endforeach()

gps_add_library(policy
  SOURCES src/mlp.cc src/global_policy.cc ${level_objects}
  PUBLIC_DEPS gps::base Eigen3::Eigen)
if("x86_64_v3" IN_LIST GPS_POLICY_LEVELS)
  target_compile_definitions(gps_policy PRIVATE GPS_POLICY_X86_LEVELS=1)
endif()
