gps_add_library(traj
  SOURCES src/linear_gaussian.cc
  PUBLIC_DEPS gps::base Eigen3::Eigen)
