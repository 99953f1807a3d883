# gps::farm: the transport shared by the coordinator, the workers and the command-line clients:
# the protocol's framing (wire.h, over proto/farm.proto), CURVE key files, allow-lists and the
# handshake watch (curve.h, and the work of `gpsfarm keys`, whose command line is app/'s), and the
# poll helper (poll.h, header only, for .cc files that use cppzmq). ZeroMQ stays in the .cc files.
find_package(cppzmq REQUIRED)
gps_add_library(farm
  SOURCES src/wire.cc src/curve.cc src/keys_command.cc
  PUBLIC_DEPS gps::proto gps::base
  PRIVATE_DEPS cppzmq)
