# The GMM's dense kernels exist per compute level above the baseline (src/gmm_kernels.h), one
# object library per level with its own -march, as the policy network's (common/policy); the
# baseline runs gmm.cc's own code. Only on x86-64: elsewhere the baseline alone is built.
set(level_objects)
if(CMAKE_SYSTEM_PROCESSOR MATCHES "^(x86_64|AMD64|amd64)$")
  foreach(level IN ITEMS x86_64_v3 x86_64_v4)
    set(target gps_dynamics_kernels_${level})
    add_library(${target} OBJECT src/gmm_kernels_${level}.cc)
    target_link_libraries(${target} PRIVATE Eigen3::Eigen gps::warnings)
    string(REPLACE "_" "-" march "${level}")
    # No fused multiply-adds but Eigen's own; GCC 12's false maybe-uninitialised warnings inside
    # its AVX-512 intrinsics headers (common/policy/CMakeLists.txt).
    target_compile_options(${target} PRIVATE -march=${march} -ffp-contract=off
                                             $<$<CXX_COMPILER_ID:GNU>:-Wno-maybe-uninitialized>)
    list(APPEND level_objects $<TARGET_OBJECTS:${target}>)
  endforeach()
endif()

gps_add_library(dynamics
  SOURCES src/gmm.cc src/gmm_prior.cc src/gaussian_fit.cc src/dynamics_fit.cc src/policy_fit.cc
          ${level_objects}
  PUBLIC_DEPS gps::traj gps::base Eigen3::Eigen)
if(level_objects)
  target_compile_definitions(gps_dynamics PRIVATE GPS_DYNAMICS_X86_LEVELS=1)
endif()
