gps_add_library(traj
  SOURCES src/linear_gaussian.cc
          src/marginals.cc
          src/policy_kl.cc
          src/lqr.cc
          src/c_step.cc
          src/step_size.cc
  PUBLIC_DEPS gps::base Eigen3::Eigen)
