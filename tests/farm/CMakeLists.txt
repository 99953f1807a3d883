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

# The coordinator's inbox in-process (client requests ahead of a backlog of results, re-sent
# results acknowledged without the store): the handlers are internal to gps::server, so the test
# drives them through coordinator_impl.h; valid results come from the benchmarks' helper.
gps_add_test(farm_coordinator_inbox_test SOURCES coordinator_inbox_test.cc
  LIBS gps::server gps::farm gps::config gps::scheduler gps::store gps::base cppzmq
       spdlog::spdlog SQLite::SQLite3)
target_include_directories(farm_coordinator_inbox_test PRIVATE
  ${PROJECT_SOURCE_DIR}/coordinator/server/src ${PROJECT_SOURCE_DIR}/tests/bench)

# The coordinator's live state in-process: its workers and leases published through the
# LiveStateSink it was given (a fake one). Links the coordinator without the dashboard.
gps_add_test(farm_coordinator_live_state_test SOURCES coordinator_live_state_test.cc
  LIBS gps::server gps::farm gps::config gps::scheduler gps::store gps::live gps::base cppzmq
       spdlog::spdlog)
target_include_directories(farm_coordinator_live_state_test PRIVATE
  ${PROJECT_SOURCE_DIR}/coordinator/server/src)
