gps_add_library(fly
  SOURCES src/fly.cc
  PUBLIC_DEPS gps::sim gps::base
  PRIVATE_DEPS gps::control)
