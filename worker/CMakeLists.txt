# The per-job runtime: the MD-GPS algorithm (mdgps/), its imitation baselines BC and DAgger
# (imitation/), the single-trajectory `fly` command (fly/),
# one iteration's results as the farm's message and the JSON line (results/), the `train` command
# (train/), and the farm worker process that pulls jobs from a coordinator and
# runs them with mdgps (farm_worker/).
foreach(lib IN ITEMS mdgps imitation fly results train farm_worker)
  add_subdirectory(${lib})
endforeach()
