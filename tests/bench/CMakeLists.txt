# Benchmark programs: each prints a table. They are built, never run by ctest.
if(NOT GPS_BUILD_BENCHMARKS)
  return()
endif()

function(gps_add_bench name)
  cmake_parse_arguments(ARG "" "" "LIBS" ${ARGN})
  add_executable(${name} ${name}.cc)
  target_link_libraries(${name} PRIVATE gps::warnings ${ARG_LIBS})
endfunction()

find_package(cppzmq REQUIRED)
find_package(SQLite3 REQUIRED)

# One line per benchmark program: gps_add_bench(<file stem> LIBS <targets>)
gps_add_bench(sim_bench LIBS gps::sim gps::control)
gps_add_bench(mdgps_bench LIBS gps::mdgps gps::proto)
pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET cpp-httplib)
gps_add_bench(farm_bench LIBS gps::client gps::proto cppzmq SQLite::SQLite3 CLI11::CLI11
              PkgConfig::HTTPLIB)

gps_add_bench(scale_bench LIBS gps::client gps::proto cppzmq SQLite::SQLite3 CLI11::CLI11)

gps_add_bench(dashboard_bench LIBS gps::dashboard gps::store gps::config PkgConfig::HTTPLIB
              CLI11::CLI11)
# dashboard_bench builds its store from sweeps/thesis.yaml in the source tree.
target_compile_definitions(dashboard_bench PRIVATE GPS_SOURCE_DIR="${CMAKE_SOURCE_DIR}")

# farm_bench runs the real `gpsfarm` binary as its coordinator (default path compiled in).
target_compile_definitions(farm_bench PRIVATE GPS_GPSFARM_BINARY="$<TARGET_FILE:gpsfarm>")
add_dependencies(farm_bench gpsfarm)
target_compile_definitions(scale_bench PRIVATE GPS_GPSFARM_BINARY="$<TARGET_FILE:gpsfarm>")
add_dependencies(scale_bench gpsfarm)

# roofline_bench: the hot kernels against one core's peak per x86-64 level. The peak loop
# (roofline_peak.cc) is compiled once per level, each object with its own -march and namespace;
# on other architectures the bench runs without peaks.
gps_add_bench(roofline_bench LIBS gps::policy gps::dynamics gps::traj gps::schema_defaults)
if(CMAKE_SYSTEM_PROCESSOR MATCHES "^(x86_64|AMD64|amd64)$")
  foreach(level IN ITEMS sse2 x86_64_v3 x86_64_v4)
    add_library(roofline_peak_${level} OBJECT roofline_peak.cc)
    target_compile_definitions(roofline_peak_${level} PRIVATE GPS_PEAK_LEVEL=${level})
    if(NOT level STREQUAL "sse2")
      string(REPLACE "_" "-" march "${level}")
      target_compile_options(roofline_peak_${level} PRIVATE -march=${march})
    endif()
    target_sources(roofline_bench PRIVATE $<TARGET_OBJECTS:roofline_peak_${level}>)
  endforeach()
  target_compile_definitions(roofline_bench PRIVATE GPS_BENCH_X86_PEAKS=1)
endif()
