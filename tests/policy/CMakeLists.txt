gps_add_test(policy_mlp_test SOURCES mlp_test.cc LIBS gps::policy)
gps_add_test(policy_global_policy_test SOURCES global_policy_test.cc LIBS gps::policy)
gps_add_test(policy_allocation_test SOURCES allocation_test.cc LIBS gps::policy)

# Timing program (prints a table; built, never run by ctest). Lives here rather than in
# tests/bench/ because that folder's CMakeLists.txt belongs to another owner.
if(GPS_BUILD_BENCHMARKS)
  add_executable(policy_bench policy_bench.cc)
  target_link_libraries(policy_bench PRIVATE gps::policy gps::warnings)
endif()
