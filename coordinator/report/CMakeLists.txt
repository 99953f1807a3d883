# gps::report: aggregation (median and 68.27 % band, bootstrap), tidy CSV, gnuplot figures and
# index.html for `gpsfarm report`. Takes plain data (gps/report/aggregate.h), not the store.
gps_add_library(report
  SOURCES src/aggregate.cc src/gnuplot.cc src/report.cc
  PUBLIC_DEPS gps::config gps::base)
