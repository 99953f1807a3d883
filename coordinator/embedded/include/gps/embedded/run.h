#pragma once

// `gpsfarm run SWEEP [--workers N] [--db PATH] [--out DIR]`: the farm on one machine.
// Starts a coordinator child process on loopback (tcp://127.0.0.1:*), submits the sweep,
// starts N worker child processes of the same binary (one slot each), shows a progress line on
// stderr until every job of the sweep has ended, stops the children, prints a summary table on
// stdout and writes the report (`gpsfarm report`, also a child process).
//
// Children are separate processes so that a crashing job cannot take the coordinator (and the
// store) down with it, exactly as on a real farm. They run in their own process groups, so a
// terminal's Ctrl-C reaches only this process, which then stops them in order: workers first
// (their running jobs are handed back and requeued), then the coordinator (the store is closed
// cleanly). Running the same command again resumes: the coordinator rebuilds its queue from the
// store, done jobs are kept, and the submission adds nothing new. If this process dies without
// that shutdown, the children get SIGKILL (workers) and SIGTERM (coordinator) from the kernel
// (PR_SET_PDEATHSIG); jobs they held return to the queue one lease (10 s) later.
//
// Files (beside the store): `<db stem>-run.log` collects the children's log lines (appended; also
// the lock that keeps two `gpsfarm run` off the same store).
//
// With `--launcher slurm --workers N` the workers are the N tasks of one Slurm job array of the
// shipped batch script (src/slurm.h), which connect to the coordinator at `--bind`; the array is
// cancelled (scancel: SIGTERM, the workers hand their jobs back) when the sweep ends or the run is
// interrupted, and the coordinator stays up until its tasks are gone.
//
// With `--dashboard [ADDR]` the coordinator child serves the web dashboard (its `--http`); the
// URL is printed when the farm starts, and the coordinator stays up two poll periods after the
// last job so that the page shows the final state before the server goes.

#include <iosfwd>
#include <string>
#include <vector>

#include "gps/base/status.h"
#include "gps/config/sweep.h"

namespace gps::embedded {

// Outcomes (app/ maps them to exit statuses, gps/app/exit_status.h): ok (every job of the sweep
// completed, report written), kIncomplete (some job failed or was cancelled, or the farm broke;
// with Slurm also: the job array ended with jobs unfinished), kInvalidArgument (bad options, a
// sweep that does not load, store busy; with Slurm also: sbatch missing or refusing the array),
// kInterrupted (SIGINT or SIGTERM; the run can be continued). Every message is written to the
// progress stream as it arises; the Status repeats the reason in short.

/// The dashboard's address for `--dashboard` without a value.
inline constexpr const char* kDefaultDashboard = "127.0.0.1:8080";

/// `--launcher slurm`: the workers as one Slurm job array of scripts/slurm/gpsfarm-worker.sbatch
/// (compiled in) instead of local child processes (docs/farm-guide.md, "Under Slurm").
struct SlurmLaunchOptions {
  int cpus_per_task = 1;  ///< --cpus-per-task: CPUs of each array task = the worker's job slots
  std::string partition, account, time;     ///< --partition, --account, --time (sbatch's format)
  std::vector<std::string> sbatch_options;  ///< --sbatch-option, repeatable: passed to sbatch last
};

struct RunOptions {
  std::string sweep_path;
  config::SweepDerivation derivation;  ///< --name / --set: a variant of the file (see sweep.h)
  /// Bounds on the sweep file (--max-...), for this process and the coordinator it starts.
  config::SweepLimits limits;
  int workers = 0;      ///< local worker processes; 0 = the number of hardware threads
  std::string db_path;  ///< empty: "<sweep name>.db" in the current directory
  std::string out_dir;  ///< empty: "<sweep name>-report" in the current directory
  /// Path of the gpsfarm binary that provides `coordinator`, `worker` and `report`.
  std::string self_exe = "/proc/self/exe";
  /// Redraw one progress line with '\r' (stderr is a terminal); otherwise a line every 5 s.
  bool tty_progress = false;
  /// Serve the web dashboard on this HOST:PORT while the sweep runs (the coordinator's, with its
  /// workers and leases; URL printed at start); empty: none. `--dashboard` alone: 127.0.0.1:8080.
  std::string dashboard;
  std::string dashboard_token_file;  ///< for a non-loopback address (gps/dashboard/dashboard.h)
  bool dashboard_insecure = false;
  /// Where the workers come from: "local" (child processes) or "slurm" (a job array).
  std::string launcher = "local";
  SlurmLaunchOptions slurm;
  /// The coordinator's bind address; empty: a free loopback port (local), or a free port on this
  /// host's name (slurm: the compute nodes must reach it).
  std::string bind;
  /// CURVE keys for a non-loopback bind, laid out as the guide's `~/.gpsfarm`: DIR/coordinator.key,
  /// DIR/coordinator.pub, the admitted keys DIR/allowed/, and the workers' pair
  /// DIR/slurm-workers.key (this process is a client with it too). Empty: none.
  std::string keys_dir;
  bool insecure = false;  ///< a non-loopback bind without keys (the coordinator's --insecure)
};

/// Runs the whole sweep as described above (its command line is app/'s). Progress and messages
/// go to `err`, the summary table to `out`. Returns one of the outcomes above.
Status RunEmbedded(const RunOptions& options, std::ostream& out, std::ostream& err);

}  // namespace gps::embedded
