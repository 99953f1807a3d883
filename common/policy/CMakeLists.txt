gps_add_library(policy
  SOURCES src/mlp.cc src/global_policy.cc
  PUBLIC_DEPS gps::base Eigen3::Eigen)
