gps_add_library(train
  SOURCES src/train.cc
  PUBLIC_DEPS gps::mdgps gps::config
  PRIVATE_DEPS gps::results gps::imitation)
