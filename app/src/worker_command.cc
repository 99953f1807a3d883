// The command line of `gpsfarm worker` (gps::farm_worker::RunWorker with the MD-GPS job runner).

#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>

#include <cstdio>
#include <cstdlib>

#include "gps/app/commands.h"
#include "gps/app/exit_status.h"
#include "gps/farm_worker/job_runner.h"
#include "gps/farm_worker/worker.h"

namespace gps::app {

void AddWorkerCommand(CLI::App& app, int* exit_code) {
  static farm_worker::WorkerOptions options;
  CLI::App* command = app.add_subcommand("worker", "Run jobs for a coordinator");
  command->footer(
      "Signals (docs/farm-guide.md, \"Stopping a worker\"):\n"
      "  SIGTERM  hand every running job back at once (the coordinator requeues it without\n"
      "           spending an attempt) and exit within seconds: scancel, preemption, a Slurm\n"
      "           time limit, docker stop, systemctl stop\n"
      "  SIGINT   (Ctrl-C) drain: take no new jobs, exit when the running ones have finished;\n"
      "           a second SIGINT hands them back at once\n"
      "  SIGUSR1  drain, as the first SIGINT (Slurm: #SBATCH --signal=B:USR1@SECONDS before the\n"
      "           time limit)\n"
      "  SIGKILL, a lost machine: the jobs are re-leased when their lease expires");
  command->add_option("--connect", options.connect, "Coordinator endpoint")->capture_default_str();
  command->add_option("--slots", options.slots, "Jobs at once (default: number of cores)");
  command->add_option("--name", options.name, "Worker name (default: host:pid)");
  command->add_option("--heartbeat-ms", options.heartbeat_ms, "Heartbeat period [ms]")
      ->capture_default_str();
  command
      ->add_option("--coordinator-timeout-ms", options.coordinator_timeout_ms,
                   "Reconnect after this long without a reply [ms]")
      ->capture_default_str();
  command
      ->add_option("--max-backoff-ms", options.max_backoff_ms,
                   "Longest wait between two reconnects (the back-off doubles from 250 ms up to "
                   "this, plus up to a quarter of jitter) [ms]")
      ->capture_default_str();
  command->add_option("--curve-secret", options.curve_secret_file,
                      "Own CURVE secret key file (gpsfarm keys), for a CURVE coordinator");
  command->add_option("--server-key", options.server_key_file,
                      "The coordinator's CURVE public key file (its .pub)");
  // For tests only (docs/farm-guide.md "Compute levels"), hidden from --help.
  command->add_option("--pretend-levels", options.pretend_levels)->delimiter(',')->group("");
  command->add_option("--advertise-levels", options.advertise_levels)->delimiter(',')->group("");
  command->callback([exit_code] {
    farm_worker::MdgpsJobRunner runner;
    *exit_code = ExitStatus(farm_worker::RunWorker(options, runner));
    // Training threads of jobs handed back may still be inside an iteration with `runner`
    // (RunWorker): the process ends here, without unwinding into them.
    spdlog::shutdown();
    std::fflush(nullptr);
    std::_Exit(*exit_code);
  });
}

}  // namespace gps::app
