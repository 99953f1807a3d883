gps_add_test(dynamics_gmm_test SOURCES gmm_test.cc LIBS gps::dynamics gps::schema_defaults)
gps_add_test(dynamics_fit_test SOURCES dynamics_fit_test.cc LIBS gps::dynamics gps::schema_defaults)
gps_add_test(dynamics_policy_fit_test SOURCES policy_fit_test.cc LIBS gps::dynamics gps::schema_defaults)
gps_add_test(dynamics_allocation_test SOURCES allocation_test.cc LIBS gps::dynamics gps::schema_defaults)

# Timing program (thesis sizes); built with the benchmarks, never run by ctest.
if(GPS_BUILD_BENCHMARKS)
  add_executable(dynamics_bench dynamics_bench.cc)
  target_link_libraries(dynamics_bench PRIVATE gps::dynamics gps::schema_defaults gps::warnings GTest::gtest)
endif()

# The ODR check of the GMM's per-level kernels (tests/policy/check_level_symbols.sh): every
# external symbol of a level's object carries the level's name; the policy's control object must
# fail it; in the linked GMM test only the levels' code uses AVX registers.
if(TARGET gps_dynamics_kernels_x86_64_v3)
  add_test(NAME dynamics_level_symbols
           COMMAND bash ${PROJECT_SOURCE_DIR}/tests/policy/check_level_symbols.sh ${CMAKE_NM}
                   "x86_64_v3=$<TARGET_OBJECTS:gps_dynamics_kernels_x86_64_v3>"
                   "x86_64_v4=$<TARGET_OBJECTS:gps_dynamics_kernels_x86_64_v4>"
                   --expect-violation "baseline=$<TARGET_OBJECTS:gps_policy_odr_control>"
                   --linked ${CMAKE_OBJDUMP} $<TARGET_FILE:dynamics_gmm_test> x86_64_v3 x86_64_v4)
  set_tests_properties(dynamics_level_symbols PROPERTIES LABELS unit)
endif()
