# gps::client: the farm protocol's framing (wire.h, shared by coordinator, workers and clients) and
# the submit / status / cancel commands, and CURVE key files (curve.h, `gpsfarm keys`). ZeroMQ
# stays in the .cc files.
find_package(cppzmq REQUIRED)
gps_add_library(client
  SOURCES src/wire.cc src/client.cc src/curve.cc
  PUBLIC_DEPS gps::proto gps::config
  PRIVATE_DEPS cppzmq CLI11::CLI11)
