# gps::server: the coordinator process (ROUTER loop, scheduler + store), by concern: the process
# and its loop (coordinator.cc), ZAP/CURVE admission (admission.cc), the message handlers
# (handlers.cc), a job attempt's lifecycle (job_lifecycle.cc), the checks of results against a
# job's configuration (result_check.cc)
# and the snapshot of its workers and leases it publishes to a LiveStateSink (live_state.cc,
# gps/server/live_state.h; app/ connects the dashboard to it: the server knows nothing of the
# dashboard). Its command line is app/'s. ZeroMQ, spdlog and protobuf stay in the .cc files.
find_package(cppzmq REQUIRED)
gps_add_library(server
  SOURCES src/coordinator.cc src/admission.cc src/handlers.cc src/job_lifecycle.cc
          src/result_check.cc src/live_state.cc src/peers.cc src/ingestion.cc
  PUBLIC_DEPS gps::proto gps::config gps::live gps::base
  PRIVATE_DEPS gps::farm gps::scheduler gps::store cppzmq spdlog::spdlog)
