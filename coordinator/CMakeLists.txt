# The farm side: the results store (store/), the job state machine (scheduler/), and the `gpsfarm`
# binary (app/), which also hosts the per-job commands of worker/.
foreach(lib IN ITEMS store scheduler report)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${lib}/CMakeLists.txt)
    add_subdirectory(${lib})
  endif()
endforeach()

# The farm processes (issue 4): protocol framing and clients (client/), the coordinator (server/).
foreach(lib IN ITEMS client server embedded)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${lib}/CMakeLists.txt)
    add_subdirectory(${lib})
  endif()
endforeach()

add_executable(gpsfarm app/gpsfarm_main.cc app/report_command.cc)
target_link_libraries(gpsfarm PRIVATE gps::fly gps::train gps::config gps::report gps::store gps::server
                                      gps::farm_worker gps::client gps::embedded CLI11::CLI11
                                      gps::warnings)
set_target_properties(gpsfarm PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})
