# gps::server: the coordinator process (ROUTER loop, scheduler + store), by concern: the process
# and its loop (coordinator.cc), ZAP/CURVE admission (admission.cc), the message handlers
# (handlers.cc), a job attempt's lifecycle (job_lifecycle.cc), the checks of results against a
# job's configuration (result_check.cc)
# and the dashboard with its live snapshot (live_state.cc). ZeroMQ, spdlog and protobuf stay in
# the .cc files.
find_package(cppzmq REQUIRED)
gps_add_library(server
  SOURCES src/coordinator.cc src/admission.cc src/handlers.cc src/job_lifecycle.cc
          src/result_check.cc src/live_state.cc
  PUBLIC_DEPS gps::proto gps::config
  PRIVATE_DEPS gps::farm gps::base gps::scheduler gps::store gps::dashboard cppzmq spdlog::spdlog
               CLI11::CLI11)
