# Tools that export a run's inputs for comparison with other implementations. Built, never run by
# ctest.
add_executable(export_run_inputs export_run_inputs.cc)
target_link_libraries(export_run_inputs PRIVATE gps::warnings gps::mdgps gps::config gps::policy
                                                gps::control gps::proto)
