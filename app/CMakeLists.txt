# The `gpsfarm` binary: main (gpsfarm_main.cc) and gps::app, which owns the command line: the
# argument parsing helpers (args.h), the command lines of fly, sweep show, train, report,
# coordinator (which connects the dashboard to the coordinator's live state for --http), worker,
# submit, status, cancel, keys, run and dashboard over their libraries' entry points, the
# registration of every subcommand (commands.h) and the one mapping from Status to exit status
# (exit_status.h) with the exit codes' values (exit_codes.h).
gps_add_library(app
  SOURCES src/args.cc src/limit_options.cc src/commands.cc src/exit_status.cc src/fly_command.cc
          src/sweep_command.cc
          src/train_command.cc src/report_command.cc src/coordinator_command.cc
          src/worker_command.cc src/client_commands.cc src/keys_command.cc src/run_command.cc src/dashboard_command.cc
  PUBLIC_DEPS gps::base gps::config
  PRIVATE_DEPS gps::fly gps::mdgps gps::train gps::report gps::report_input gps::store gps::server
               gps::farm_worker gps::client gps::farm gps::embedded gps::dashboard gps::live
               CLI11::CLI11 spdlog::spdlog)

add_executable(gpsfarm gpsfarm_main.cc)
target_link_libraries(gpsfarm PRIVATE gps::app CLI11::CLI11 gps::base gps::warnings)
set_target_properties(gpsfarm PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})
