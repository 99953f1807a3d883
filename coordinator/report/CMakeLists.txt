# gps::report: aggregation (median and 68.27 % band, bootstrap), tidy CSV, gnuplot figures and
# index.html for `gpsfarm report`, and the same figures as SVG text and CSV (figures.h) for index.html and the
# dashboard. Takes plain data (gps/report/aggregate.h), not the store.
gps_add_library(report
  SOURCES src/aggregate.cc src/gnuplot.cc src/report.cc src/figures.cc
  PUBLIC_DEPS gps::config gps::base)
