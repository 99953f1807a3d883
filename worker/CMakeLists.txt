# The per-job runtime: the MD-GPS algorithm (mdgps/), the single-trajectory `fly` command (fly/),
# one iteration's results as the farm's message and the JSON line (results/), the `train` command
# (train/), and the farm worker process that pulls jobs from a coordinator and
# runs them with mdgps (farm_worker/).
foreach(lib IN ITEMS mdgps fly results train farm_worker)
  add_subdirectory(${lib})
endforeach()
