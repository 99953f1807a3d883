gps_add_test(mdgps_cost_test SOURCES cost_test.cc LIBS gps::mdgps)
gps_add_test(mdgps_sampler_test SOURCES sampler_test.cc LIBS gps::mdgps)
gps_add_test(mdgps_test SOURCES mdgps_test.cc LIBS gps::mdgps gps::proto)
gps_add_test(config_coverage_test SOURCES config_coverage_test.cc
  LIBS gps::mdgps gps::config gps::proto)
