gps_add_library(train
  SOURCES src/train.cc
  PUBLIC_DEPS gps::mdgps
  PRIVATE_DEPS gps::config gps::results)
