# gps::scheduler: the pure job state machine (leases, attempts, fencing). No SQLite, no ZeroMQ.
gps_add_library(scheduler
  SOURCES src/job_scheduler.cc
  PRIVATE_DEPS gps::base)
