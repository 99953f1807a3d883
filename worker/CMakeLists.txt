# The per-job runtime: the MD-GPS algorithm (mdgps/), the single-trajectory `fly` command (fly/), the `train` command (train/),
# and, later, the worker process that pulls jobs from a coordinator.
foreach(lib IN ITEMS mdgps fly train)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${lib}/CMakeLists.txt)
    add_subdirectory(${lib})
  endif()
endforeach()

# The farm worker process (issue 4): pulls jobs from a coordinator and runs them with mdgps.
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/farm_worker/CMakeLists.txt)
  add_subdirectory(farm_worker)
endif()
