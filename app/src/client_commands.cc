// The command lines of `gpsfarm submit`, `status` and `cancel` (gps::client), and the --name/--set
// options that `submit` and `run` share.

#include <CLI/CLI.hpp>

#include <iostream>
#include <string>

#include "gps/app/args.h"
#include "gps/app/commands.h"
#include "gps/app/exit_status.h"
#include "gps/client/client.h"

namespace gps::app {

void AddDerivationOptions(CLI::App* command, config::SweepDerivation* derivation) {
  command->add_option("--name", derivation->name,
                      "Run the file's experiments as a sweep of this name (with --set: a variant)");
  command->add_option("--set", derivation->overrides,
                      "key.path=value applied to every experiment after its own settings "
                      "(repeatable; the sweep keeps them as an 'overrides' block)");
}

void AddClientCommands(CLI::App& app, int* exit_code) {
  static client::ClientOptions submit_options, status_options, cancel_options;
  static std::string sweep_path, status_sweep, cancel_sweep, cancel_job;
  static int max_attempts = 0;
  static bool seeds = false;
  const auto add_connection_options = [](CLI::App* command, client::ClientOptions& options) {
    command->add_option("--coordinator", options.coordinator, "Coordinator endpoint")
        ->capture_default_str();
    command->add_option("--curve-secret", options.curve_secret_file,
                        "Own CURVE secret key file (gpsfarm keys), for a CURVE coordinator");
    command->add_option("--server-key", options.server_key_file,
                        "The coordinator's CURVE public key file (its .pub)");
    command
        ->add_option("--timeout-ms", options.timeout_ms,
                     "Give up after this long without a reply [ms]")
        ->capture_default_str();
  };

  CLI::App* submit = app.add_subcommand("submit", "Submit a sweep file to a running coordinator");
  submit->add_option("sweep", sweep_path, "Sweep file (YAML)")->required();
  add_connection_options(submit, submit_options);
  submit->add_option("--max-attempts", max_attempts,
                     "Attempt budget of the new jobs (0: the coordinator's default)");
  static config::SweepDerivation derivation;
  AddDerivationOptions(submit, &derivation);
  static config::SweepLimits limits;
  AddSweepLimitOptions(submit, &limits);
  submit->callback([exit_code] {
    *exit_code = ExitStatus(client::RunSubmit(submit_options, sweep_path, max_attempts, std::cout,
                                              std::cerr, derivation, limits));
  });

  CLI::App* status = app.add_subcommand("status", "Progress of the sweeps a coordinator runs");
  status->add_option("--sweep", status_sweep, "Only this sweep");
  status->add_flag("--seeds", seeds, "One line per (experiment, seed) job");
  add_connection_options(status, status_options);
  status->callback([exit_code] {
    *exit_code =
        ExitStatus(client::RunStatus(status_options, status_sweep, seeds, std::cout, std::cerr));
  });

  CLI::App* cancel = app.add_subcommand("cancel", "Cancel a sweep's queued and running jobs");
  cancel->add_option("--sweep", cancel_sweep, "Cancel every unfinished job of this sweep");
  cancel->add_option("--job", cancel_job, "Cancel this one job (hex id)");
  add_connection_options(cancel, cancel_options);
  cancel->callback([exit_code] {
    *exit_code = ExitStatus(
        client::RunCancel(cancel_options, cancel_sweep, cancel_job, std::cout, std::cerr));
  });
}

}  // namespace gps::app
