gps_add_library(control
  SOURCES src/tilt_controller.cc src/demonstration.cc
  PUBLIC_DEPS gps::sim gps::traj gps::base Eigen3::Eigen)
