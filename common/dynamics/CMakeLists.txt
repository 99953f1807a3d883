gps_add_library(dynamics
  SOURCES src/gmm.cc src/gmm_prior.cc src/gaussian_fit.cc src/dynamics_fit.cc src/policy_fit.cc
  PUBLIC_DEPS gps::traj gps::base Eigen3::Eigen)
