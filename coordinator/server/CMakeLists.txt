# gps::server: the coordinator process (ROUTER loop, scheduler + store). ZeroMQ, SQLite, spdlog and
# protobuf stay in the .cc file.
find_package(cppzmq REQUIRED)
find_package(SQLite3 REQUIRED)
gps_add_library(server
  SOURCES src/coordinator.cc
  PUBLIC_DEPS gps::proto
  PRIVATE_DEPS gps::client gps::config gps::scheduler gps::store cppzmq SQLite::SQLite3
               PkgConfig::SODIUM spdlog::spdlog CLI11::CLI11)
