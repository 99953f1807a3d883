gps_add_library(sim
  SOURCES src/quadcopter.cc src/rotor_quadcopter.cc
  PUBLIC_DEPS gps::base Eigen3::Eigen)
