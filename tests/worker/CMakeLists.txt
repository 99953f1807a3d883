gps_add_test(mdgps_cost_test SOURCES cost_test.cc LIBS gps::mdgps)
gps_add_test(mdgps_sampler_test SOURCES sampler_test.cc LIBS gps::mdgps)
gps_add_test(mdgps_test SOURCES mdgps_test.cc LIBS gps::mdgps gps::proto)
gps_add_test(imitation_test SOURCES imitation_test.cc
             LIBS gps::imitation gps::results gps::farm_worker gps::train gps::config gps::proto)
target_compile_definitions(imitation_test PRIVATE GPS_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
