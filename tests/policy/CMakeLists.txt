gps_add_test(policy_mlp_test SOURCES mlp_test.cc LIBS gps::policy)
gps_add_test(policy_global_policy_test SOURCES global_policy_test.cc LIBS gps::policy gps::schema_defaults)
gps_add_test(policy_allocation_test SOURCES allocation_test.cc LIBS gps::policy gps::schema_defaults)

# Timing program (prints a table; built, never run by ctest). Lives here rather than in
# tests/bench/ because that folder's CMakeLists.txt belongs to another owner.
if(GPS_BUILD_BENCHMARKS)
  add_executable(policy_bench policy_bench.cc)
  target_link_libraries(policy_bench PRIVATE gps::policy gps::schema_defaults gps::warnings)
endif()

# Compute levels: the levels' kernels against the baseline, determinism per level, the refusal of
# a level the CPU lacks; and the symbol check of the per-level objects (check_level_symbols.sh)
# with a control object it must reject.
gps_add_test(policy_compute_level_test SOURCES compute_level_test.cc LIBS gps::policy gps::schema_defaults)
add_library(gps_policy_odr_control OBJECT odr_control.cc)
target_link_libraries(gps_policy_odr_control PRIVATE Eigen3::Eigen)
get_property(GPS_POLICY_LEVELS GLOBAL PROPERTY GPS_POLICY_LEVELS)
set(level_args)
foreach(level IN LISTS GPS_POLICY_LEVELS)
  list(APPEND level_args "${level}=$<TARGET_OBJECTS:gps_policy_kernels_${level}>")
endforeach()
set(linked_args)
if("x86_64_v3" IN_LIST GPS_POLICY_LEVELS)
  # The linked test binary: only the levels' code may use AVX registers.
  set(linked_args --linked ${CMAKE_OBJDUMP} $<TARGET_FILE:policy_compute_level_test> x86_64_v3
                  x86_64_v4)
endif()
add_test(NAME policy_level_symbols
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/check_level_symbols.sh ${CMAKE_NM} ${level_args}
                 --expect-violation "baseline=$<TARGET_OBJECTS:gps_policy_odr_control>"
                 ${linked_args})
set_tests_properties(policy_level_symbols PROPERTIES LABELS unit)
