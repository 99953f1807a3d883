# MD-GPS (worker/mdgps): the cost, the sampler, the algorithm, every configuration key read, and
# same (experiment, seed, compute level) -> same bits.
gps_add_test(mdgps_cost_test SOURCES cost_test.cc LIBS gps::mdgps)
gps_add_test(mdgps_sampler_test SOURCES sampler_test.cc LIBS gps::mdgps gps::schema_defaults)
gps_add_test(mdgps_test SOURCES mdgps_test.cc LIBS gps::mdgps gps::proto)
# Same (experiment, seed, compute level) → same bits per level: train twice, and the worker's job
# runner against train (docs/farm-guide.md "Compute levels").
find_package(SQLite3 REQUIRED)
gps_add_test(level_determinism_test SOURCES level_determinism_test.cc
  LIBS gps::train gps::farm_worker gps::results gps::config gps::proto SQLite::SQLite3)
gps_add_test(config_coverage_test SOURCES config_coverage_test.cc
  LIBS gps::mdgps gps::imitation gps::config gps::proto)
