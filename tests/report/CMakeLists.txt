gps_add_test(report_aggregate_test SOURCES aggregate_test.cc LIBS gps::report)
gps_add_test(report_test SOURCES report_test.cc LIBS gps::report gps::config)
# report_test also checks the private program lookup (coordinator/report/src/gnuplot.h).
target_include_directories(report_test PRIVATE ${CMAKE_SOURCE_DIR}/coordinator/report/src)
# ... and reads sweeps/quickstart.yaml from the source tree.
target_compile_definitions(report_test PRIVATE GPS_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
gps_add_test(report_figures_test SOURCES figures_test.cc LIBS gps::report)
