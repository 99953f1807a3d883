# gps::embedded: `gpsfarm run`, the farm on one machine (a coordinator and N worker child processes
# of the gpsfarm binary over loopback), with a progress line, a summary table and the report.
gps_add_library(embedded
  SOURCES src/run.cc src/summary.cc
  PUBLIC_DEPS gps::config
  PRIVATE_DEPS gps::client gps::store gps::report gps::dashboard CLI11::CLI11)
