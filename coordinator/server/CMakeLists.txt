# gps::server: the coordinator process (ROUTER loop, scheduler + store), by owner (the file map is
# at the top of src/coordinator_impl.h): the process, its loop and the message handlers
# (coordinator.cc, handlers.cc) over the components that own their state: the connected workers
# (peers.cc), ZAP/CURVE admission (admission.cc), result ingestion (ingestion.cc) and a job
# attempt's lifecycle (job_lifecycle.cc); the checks of results against a job's configuration
# (result_check.cc) and the snapshot of its workers and leases it publishes to a LiveStateSink
# (live_state.cc, gps/server/live_state.h; app/ connects the dashboard to it: the server knows
# nothing of the dashboard). Its command line is app/'s. ZeroMQ, spdlog and protobuf stay in the
# .cc files and the private headers.
find_package(cppzmq REQUIRED)
gps_add_library(server
  SOURCES src/coordinator.cc src/handlers.cc src/peers.cc src/admission.cc src/ingestion.cc
          src/job_lifecycle.cc src/result_check.cc src/live_state.cc
  PUBLIC_DEPS gps::proto gps::config gps::live gps::base
  PRIVATE_DEPS gps::farm gps::scheduler gps::store cppzmq spdlog::spdlog)
