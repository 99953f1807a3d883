gps_add_library(base
  SOURCES src/random.cc
  PUBLIC_DEPS Eigen3::Eigen)
