// farm_node: the farm's subcommands (coordinator, worker, submit, status, cancel) in a binary of
// their own, so that the farm tests run real processes before and independently of the gpsfarm
// main's wiring. It registers exactly the functions gpsfarm registers.

#include <CLI/CLI.hpp>

#include <iostream>

#include "gps/client/client.h"
#include "gps/farm_worker/worker.h"
#include "gps/server/coordinator.h"

int main(int argc, char** argv) {
  CLI::App app{"farm_node: the gpsfarm farm commands"};
  app.require_subcommand(1);
  int exit_code = 0;
  gps::server::AddCoordinatorCommand(app, &exit_code);
  gps::farm_worker::AddWorkerCommand(app, &exit_code);
  gps::client::AddClientCommands(app, &exit_code);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  }
  return exit_code;
}
