gps_add_library(mdgps
  SOURCES src/cost.cc src/sampler.cc
  PUBLIC_DEPS gps::base gps::sim gps::traj Eigen3::Eigen)
