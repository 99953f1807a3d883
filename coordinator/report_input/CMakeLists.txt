# gps::report_input: the report's plain input (gps/report/aggregate.h) from a results store's rows,
# the one conversion every reader of a store shares (`gpsfarm report`, `run`'s summary, the
# dashboard). Its own library because it is the only place that may see both sides: the report
# does not depend on the store, and the store does not know the report.
gps_add_library(report_input
  SOURCES src/from_store.cc
  PUBLIC_DEPS gps::report gps::store gps::config
  PRIVATE_DEPS gps::farm)
