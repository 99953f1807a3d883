# gps::farm_worker: the worker process (job threads + DEALER loop) and the MD-GPS job runner.
find_package(cppzmq REQUIRED)
gps_add_library(farm_worker
  SOURCES src/job_runner.cc src/worker.cc
  PUBLIC_DEPS gps::mdgps gps::proto gps::results
  PRIVATE_DEPS gps::imitation gps::farm gps::base gps::config cppzmq spdlog::spdlog
               Threads::Threads)
