# gps::client: the command-line clients of a running coordinator (submit / status / cancel) and
# their request helper, over gps::farm's transport (their command lines: app/). ZeroMQ stays in the
# .cc file.
find_package(cppzmq REQUIRED)
gps_add_library(client
  SOURCES src/client.cc
  PUBLIC_DEPS gps::farm gps::config gps::base
  PRIVATE_DEPS cppzmq)
