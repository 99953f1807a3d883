gps_add_library(config
  SOURCES src/experiment.cc src/yaml_config.cc src/sweep.cc src/sweep_show.cc
  PUBLIC_DEPS gps::proto gps::base
  PRIVATE_DEPS PkgConfig::YAMLCPP PkgConfig::SODIUM)
