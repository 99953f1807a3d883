gps_add_library(train
  SOURCES src/train.cc
  PUBLIC_DEPS gps::mdgps gps::config gps::base
  PRIVATE_DEPS gps::results gps::imitation)
