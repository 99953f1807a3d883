// The command line of `gpsfarm dashboard` (gps::dashboard::RunDashboard).

#include <CLI/CLI.hpp>

#include <iostream>

#include "gps/app/commands.h"
#include "gps/app/exit_status.h"
#include "gps/dashboard/dashboard.h"

namespace gps::app {

void AddDashboardCommand(CLI::App& app, int* exit_code) {
  static dashboard::DashboardOptions options;
  CLI::App* command = app.add_subcommand(
      "dashboard", "Serve a read-only web dashboard of a store (live while a farm writes it)");
  command->add_option("--db", options.db_path, "Results store (SQLite file, opened read-only)")
      ->required();
  command
      ->add_option("--http", options.http,
                   "Address to serve, HOST:PORT; port 0 picks a free one. Not loopback: needs "
                   "--token-file or --insecure")
      ->capture_default_str();
  command->add_option("--token-file", options.token_file,
                      "File (mode 0600) with the token every request must carry");
  command->add_flag("--insecure", options.insecure,
                    "Allow a non-loopback address without a token (warns)");
  command->callback([exit_code] {
    *exit_code = ExitStatus(dashboard::RunDashboard(options, std::cout, std::cerr));
  });
}

}  // namespace gps::app
