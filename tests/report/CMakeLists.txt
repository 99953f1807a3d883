gps_add_test(report_aggregate_test SOURCES aggregate_test.cc LIBS gps::report)
