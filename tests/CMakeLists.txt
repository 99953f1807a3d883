# Test suites mirror the library layout: tests/<lib>/<file>_test.cc (tests/farm: the farm end to
# end, several real processes).
# Labels: "unit" (fast, in-process), "farm" (several real processes on loopback), "soak" and
# "hosts" (the farm across network namespaces, tests/hosts/), so that
# `ctest -L unit` runs the quick ones alone; the README's test command runs everything.

add_library(gps_testing INTERFACE)
target_include_directories(gps_testing INTERFACE ${CMAKE_CURRENT_SOURCE_DIR}/testing/include)
target_link_libraries(gps_testing INTERFACE Eigen3::Eigen GTest::gtest)
add_library(gps::testing ALIAS gps_testing)

# gps/testing/schema_defaults.h: the schema's defaults of the option structs (they hold none).
add_library(gps_schema_defaults INTERFACE)
target_link_libraries(gps_schema_defaults INTERFACE gps::testing gps::mdgps)
add_library(gps::schema_defaults ALIAS gps_schema_defaults)

# gps_add_test(NAME SOURCES ... LIBS ... [LABEL unit|farm])
function(gps_add_test name)
  cmake_parse_arguments(ARG "" "LABEL" "SOURCES;LIBS" ${ARGN})
  if(NOT ARG_LABEL)
    set(ARG_LABEL unit)
  endif()
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE ${ARG_LIBS} gps::testing GTest::gtest_main gps::warnings)
  gtest_discover_tests(${name} PROPERTIES LABELS ${ARG_LABEL} DISCOVERY_TIMEOUT 120)
endfunction()

foreach(dir IN ITEMS base sim control config traj dynamics policy mdgps imitation store scheduler
                    report cli farm server embedded app bench reference soak dashboard slurm hosts)
  add_subdirectory(${dir})
endforeach()
