# Benchmark programs: each prints a table. They are built, never run by ctest.
if(NOT GPS_BUILD_BENCHMARKS)
  return()
endif()

function(gps_add_bench name)
  cmake_parse_arguments(ARG "" "" "LIBS" ${ARGN})
  add_executable(${name} ${name}.cc)
  target_link_libraries(${name} PRIVATE gps::warnings ${ARG_LIBS})
endfunction()

# One line per benchmark program: gps_add_bench(<file stem> LIBS <targets>)
gps_add_bench(sim_bench LIBS gps::sim gps::control)
gps_add_bench(mdgps_bench LIBS gps::mdgps gps::proto)
