// The command line of `gpsfarm keys` (gps::farm::RunKeys).

#include <CLI/CLI.hpp>

#include <iostream>

#include "gps/app/commands.h"
#include "gps/app/exit_status.h"
#include "gps/farm/curve.h"

namespace gps::app {

void AddKeysCommand(CLI::App& app, int* exit_code) {
  static farm::KeysOptions options;
  options = {};  // the storage outlives one registration (tests register it more than once)
  CLI::App* command =
      app.add_subcommand("keys", "Generate a CURVE key pair (NAME.key secret, NAME.pub public)");
  command->add_option("--out", options.out_dir, "Directory for the key files (created if needed)")
      ->required();
  command->add_option("--name", options.name, "File stem of the key pair (default: the host name)");
  command->add_flag("--force", options.force, "Replace existing key files");
  command->callback(
      [exit_code] { *exit_code = ExitStatus(farm::RunKeys(options, std::cout, std::cerr)); });
}

}  // namespace gps::app
