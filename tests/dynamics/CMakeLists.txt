gps_add_test(dynamics_gmm_test SOURCES gmm_test.cc LIBS gps::dynamics)
gps_add_test(dynamics_fit_test SOURCES dynamics_fit_test.cc LIBS gps::dynamics)
gps_add_test(dynamics_policy_fit_test SOURCES policy_fit_test.cc LIBS gps::dynamics)
gps_add_test(dynamics_allocation_test SOURCES allocation_test.cc LIBS gps::dynamics)

# Timing program (thesis sizes); built with the benchmarks, never run by ctest.
if(GPS_BUILD_BENCHMARKS)
  add_executable(dynamics_bench dynamics_bench.cc)
  target_link_libraries(dynamics_bench PRIVATE gps::dynamics gps::warnings GTest::gtest)
endif()
