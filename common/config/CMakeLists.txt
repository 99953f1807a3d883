gps_add_library(config
  SOURCES src/experiment.cc src/yaml_config.cc src/sweep.cc src/limit_options.cc
  PUBLIC_DEPS gps::proto gps::base
  PRIVATE_DEPS PkgConfig::YAMLCPP CLI11::CLI11)
