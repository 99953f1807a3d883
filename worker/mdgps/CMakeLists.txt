gps_add_library(mdgps
  SOURCES src/cost.cc src/sampler.cc src/pretraining.cc src/iteration_steps.cc src/mdgps.cc
          src/from_config.cc
  PUBLIC_DEPS gps::base gps::sim gps::traj gps::control gps::dynamics gps::policy Eigen3::Eigen
  PRIVATE_DEPS gps::config gps::proto)
