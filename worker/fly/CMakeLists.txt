gps_add_library(fly
  SOURCES src/fly.cc
  PUBLIC_DEPS gps::sim
  PRIVATE_DEPS gps::control gps::base)
