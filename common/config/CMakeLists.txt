gps_add_library(config
  SOURCES src/experiment.cc src/yaml_config.cc src/sweep.cc
  PUBLIC_DEPS gps::proto gps::base
  PRIVATE_DEPS PkgConfig::YAMLCPP)
