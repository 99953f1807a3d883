# The coordinator (coordinator/server) in-process, through its internal header.
find_package(cppzmq REQUIRED)
find_package(spdlog REQUIRED)
find_package(SQLite3 REQUIRED)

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

# The coordinator's components in-process, each through its own interface (its internal header):
# the table of connected workers (peers_test.cc), admission (admission_test.cc: the ZAP handler
# asked in-process, on its inproc endpoint), result ingestion (ingestion_test.cc: a real store in
# a fresh directory, a fake clock and Sender; component_support.h) and the job lifecycle
# (job_lifecycle_test.cc: over a real scheduler and store, with the other components).
gps_add_test(farm_coordinator_components_test
  SOURCES peers_test.cc admission_test.cc ingestion_test.cc job_lifecycle_test.cc
  LIBS gps::server gps::farm gps::config gps::scheduler gps::store gps::base cppzmq
       spdlog::spdlog SQLite::SQLite3)
target_include_directories(farm_coordinator_components_test PRIVATE
  ${PROJECT_SOURCE_DIR}/coordinator/server/src ${PROJECT_SOURCE_DIR}/tests/bench)
