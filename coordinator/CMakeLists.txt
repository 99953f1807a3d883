# The farm side, one library each: the results store (store/), the job state machine (scheduler/),
# the report (report/), wire framing and clients (client/), the coordinator process (server/), the
# embedded `run` (embedded/); and the `gpsfarm` binary (app/), which also hosts worker/'s commands.
foreach(lib IN ITEMS store scheduler report client server embedded)
  add_subdirectory(${lib})
endforeach()

add_executable(gpsfarm app/gpsfarm_main.cc app/report_command.cc)
target_link_libraries(gpsfarm PRIVATE gps::fly gps::train gps::config gps::report gps::store gps::server
                                      gps::farm_worker gps::client gps::embedded CLI11::CLI11
                                      gps::warnings)
set_target_properties(gpsfarm PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})
