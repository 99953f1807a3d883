# The imitation baselines (worker/imitation): behavioural cloning and DAgger.
gps_add_test(imitation_test SOURCES imitation_test.cc
             LIBS gps::imitation gps::results gps::farm_worker gps::train gps::config gps::proto)
target_compile_definitions(imitation_test PRIVATE GPS_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
