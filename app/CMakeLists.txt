# The `gpsfarm` binary: main (gpsfarm_main.cc) and gps::app, which owns the command line: the
# argument parsing helpers (args.h), the commands that are a library call away (fly, sweep show,
# train, report) and the registration of every subcommand (commands.h). The exit codes are in
# common/base (gps/base/exit_codes.h), since the libraries behind the commands return them.
gps_add_library(app
  SOURCES src/args.cc src/commands.cc src/fly_command.cc src/sweep_command.cc
          src/train_command.cc src/report_command.cc
  PUBLIC_DEPS gps::base gps::config
  PRIVATE_DEPS gps::fly gps::mdgps gps::train gps::report gps::store gps::server
               gps::farm_worker gps::client gps::farm gps::embedded gps::dashboard CLI11::CLI11)

add_executable(gpsfarm gpsfarm_main.cc)
target_link_libraries(gpsfarm PRIVATE gps::app CLI11::CLI11 gps::base gps::warnings)
set_target_properties(gpsfarm PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})
