# gps::results: one MD-GPS iteration's results in the one shape everything downstream reads
# (farm.IterationResult): converted once from the algorithm's report, rendered as the JSON line of
# `gpsfarm train --jsonl`, sent to the coordinator by the farm worker.
gps_add_library(results
  SOURCES src/iteration_result.cc
  PUBLIC_DEPS gps::mdgps gps::proto gps::farm
  PRIVATE_DEPS gps::base)
