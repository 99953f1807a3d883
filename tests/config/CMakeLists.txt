gps_add_test(config_experiment_test SOURCES experiment_test.cc LIBS gps::config PkgConfig::SODIUM)
gps_add_test(config_sweep_test SOURCES sweep_test.cc LIBS gps::config)
# The sweep tests read sweeps/*.yaml from the source tree.
target_compile_definitions(config_sweep_test PRIVATE GPS_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
