// The command line of `gpsfarm run` (gps::embedded::RunEmbedded).

#include <unistd.h>

#include <CLI/CLI.hpp>

#include <iostream>
#include <stdexcept>
#include <string>

#include "gps/app/args.h"
#include "gps/app/commands.h"
#include "gps/app/exit_codes.h"
#include "gps/app/exit_status.h"
#include "gps/config/sweep.h"
#include "gps/embedded/run.h"

namespace gps::app {

void AddRunCommand(CLI::App& app, int* exit_code) {
  static embedded::RunOptions options;
  static std::string workers = "0";
  CLI::App* command = app.add_subcommand(
      "run", "Run a whole sweep on this machine: coordinator, N workers, summary and report");
  command->add_option("sweep", options.sweep_path, "Sweep file (YAML)")->required();
  command->add_option("--workers", workers, "Local worker processes (default: number of cores)");
  command->add_option("--db", options.db_path, "Results store (default: <sweep name>.db)");
  command->add_option("--out", options.out_dir, "Report directory (default: <sweep name>-report)");
  AddDerivationOptions(command, &options.derivation);
  command
      ->add_option("--dashboard", options.dashboard,
                   std::string("Serve the live web dashboard on HOST:PORT (alone: ") +
                       embedded::kDefaultDashboard +
                       "; port 0 picks a free one); the URL is printed")
      ->expected(0, 1);
  command->add_option("--dashboard-token-file", options.dashboard_token_file,
                      "File (mode 0600) with the token a non-loopback dashboard requires");
  command->add_flag("--dashboard-insecure", options.dashboard_insecure,
                    "Allow a non-loopback dashboard without a token (warns)");
  command
      ->add_option("--launcher", options.launcher,
                   "Where the workers run: local (child processes) or slurm (one Slurm job array "
                   "of --workers tasks, scripts/slurm/gpsfarm-worker.sbatch)")
      ->capture_default_str();
  command->add_option(
      "--bind", options.bind,
      "The coordinator's address (default: a free loopback port; with --launcher slurm a free "
      "port on this host's name, which needs --keys or --insecure)");
  command->add_option("--keys", options.keys_dir,
                      "CURVE keys: DIR/coordinator.key/.pub, DIR/allowed/, DIR/slurm-workers.key "
                      "(docs/farm-guide.md, \"Under Slurm\")");
  command->add_flag("--insecure", options.insecure,
                    "Allow a non-loopback --bind without CURVE keys (warns)");
  command
      ->add_option("--cpus-per-task", options.slurm.cpus_per_task,
                   "Slurm: CPUs of each array task = job slots of its worker")
      ->capture_default_str();
  command->add_option("--partition", options.slurm.partition, "Slurm: sbatch --partition");
  command->add_option("--account", options.slurm.account, "Slurm: sbatch --account");
  command->add_option("--time", options.slurm.time,
                      "Slurm: sbatch --time of each task (e.g. 04:00:00; the script's default)");
  command
      ->add_option("--sbatch-option", options.slurm.sbatch_options,
                   "Slurm: one more sbatch option, repeatable (--sbatch-option=--qos=long)")
      ->allow_extra_args(false);
  AddSweepLimitOptions(command, &options.limits);
  command->callback([command, exit_code] {
    if (command->count("--dashboard") > 0 && options.dashboard.empty()) {
      options.dashboard = embedded::kDefaultDashboard;
    }
    int count = 0;
    try {
      std::size_t used = 0;
      count = std::stoi(workers, &used);
      if (used != workers.size() || count < 0) throw std::invalid_argument(workers);
    } catch (const std::exception&) {
      std::cerr << "gpsfarm run: --workers: expected a count >= 1, got '" << workers << "'\n";
      *exit_code = kExitUsage;
      return;
    }
    options.workers = count;
    options.tty_progress = isatty(STDERR_FILENO) == 1;
    *exit_code = ExitStatus(embedded::RunEmbedded(options, std::cout, std::cerr));
  });
}

}  // namespace gps::app
