#pragma once

// The subcommands of `gpsfarm`. Each is registered by one Add…Command function here: the
// libraries behind them take plain option structs and return Status. AddAllCommands registers
// every one of them, in the order `gpsfarm --help` lists them. Exit statuses:
// gps/app/exit_status.h (the mapping from Status) and gps/app/exit_codes.h (their values).

#include <iosfwd>
#include <string>

#include "gps/config/sweep.h"

namespace CLI {
class App;
}  // namespace CLI

namespace gps::app {

/// `gpsfarm fly`: one trajectory as CSV (gps::fly).
void AddFlyCommand(CLI::App& app, int* exit_code);
/// `gpsfarm sweep show`.
void AddSweepCommand(CLI::App& app, int* exit_code);
/// `gpsfarm train` (gps::train).
void AddTrainCommand(CLI::App& app, int* exit_code);
/// `gpsfarm report` (report_command.h).
void AddReportCommand(CLI::App& app, int* exit_code);
/// `gpsfarm coordinator` (gps::server::RunCoordinator, with `--http` the dashboard connected to its
/// live state; src/coordinator_command.cc).
void AddCoordinatorCommand(CLI::App& app, int* exit_code);
/// `gpsfarm worker` (gps::farm_worker::RunWorker; src/worker_command.cc).
void AddWorkerCommand(CLI::App& app, int* exit_code);
/// `gpsfarm submit`, `status` and `cancel` (gps::client; src/client_commands.cc).
void AddClientCommands(CLI::App& app, int* exit_code);
/// `gpsfarm keys` (gps::farm::RunKeys; src/keys_command.cc).
void AddKeysCommand(CLI::App& app, int* exit_code);
/// `gpsfarm run` (gps::embedded::RunEmbedded; src/run_command.cc).
void AddRunCommand(CLI::App& app, int* exit_code);
/// `gpsfarm dashboard` (gps::dashboard::RunDashboard; src/dashboard_command.cc).
void AddDashboardCommand(CLI::App& app, int* exit_code);

/// Adds `--name NAME` and repeatable `--set key=value` (a sweep derived from the file) to a
/// command (submit, run).
void AddDerivationOptions(CLI::App* command, config::SweepDerivation* derivation);

/// Every subcommand of the binary; the chosen one's exit status goes to `*exit_code`.
void AddAllCommands(CLI::App& app, int* exit_code);

/// `gpsfarm sweep show`: without `experiment`, one line per job "<experiment> <seed> <job id>"
/// (columns padded); with `experiment` (a name, or the base name of a grid) only its jobs, or with
/// `resolved` its full resolved configuration (ResolvedConfigText, after a "# experiment" line).
/// Returns kExitOk; kExitUsage after printing the errors on `err` for an invalid file or an
/// unknown experiment.
int RunSweepShow(const std::string& path, const std::string& experiment, bool resolved,
                 std::ostream& out, std::ostream& err, const config::SweepLimits& limits = {});

}  // namespace gps::app
