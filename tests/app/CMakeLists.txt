gps_add_test(app_sweep_show_test SOURCES sweep_show_test.cc LIBS gps::app gps::config)
# The test reads sweeps/thesis.yaml from the source tree.
target_compile_definitions(app_sweep_show_test PRIVATE GPS_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
gps_add_test(app_exit_status_test SOURCES exit_status_test.cc LIBS gps::app)
