# Farm tests: real coordinator / worker / client processes on loopback with ephemeral ports
# (LABEL farm), plus in-process unit tests of the framing and the stored configuration text.
find_package(cppzmq REQUIRED)
find_package(SQLite3 REQUIRED)

gps_add_test(farm_wire_test SOURCES wire_test.cc
  LIBS gps::farm gps::server gps::config gps::results)

gps_add_test(farm_curve_test SOURCES curve_test.cc LIBS gps::farm gps::app CLI11::CLI11 cppzmq)

gps_add_test(farm_process_test SOURCES farm_process_test.cc
  LIBS gps::farm gps::proto gps::policy cppzmq SQLite::SQLite3 LABEL farm)
# The tests drive the real `gpsfarm` binary.
target_compile_definitions(farm_process_test PRIVATE FARM_NODE="$<TARGET_FILE:gpsfarm>")
add_dependencies(farm_process_test gpsfarm)

# Scripted peers against a real coordinator (huge submits, workers that lie) and a
# scripted coordinator against a real worker (bounded un-acknowledged results).
gps_add_test(farm_untrusted_peer_test SOURCES untrusted_peer_test.cc
  LIBS gps::farm gps::proto gps::config cppzmq SQLite::SQLite3 LABEL farm)
target_compile_definitions(farm_untrusted_peer_test PRIVATE FARM_NODE="$<TARGET_FILE:gpsfarm>")
add_dependencies(farm_untrusted_peer_test gpsfarm)
