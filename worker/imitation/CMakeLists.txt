gps_add_library(imitation
  SOURCES src/imitation.cc src/from_config.cc
  PUBLIC_DEPS gps::base gps::sim gps::control gps::policy gps::mdgps Eigen3::Eigen
  PRIVATE_DEPS gps::proto)
