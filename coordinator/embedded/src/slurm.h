#pragma once

// `gpsfarm run --launcher slurm`: the workers as one Slurm job array of the shipped batch script
// (scripts/slurm/gpsfarm-worker.sbatch, compiled in), submitted, watched and cancelled with Slurm's
// own commands (sbatch, squeue, scancel) found on PATH (docs/farm-guide.md, "Under Slurm").

#include <string>
#include <vector>

#include "gps/base/status.h"

namespace gps::embedded {

namespace internal {
/// The bytes of scripts/slurm/gpsfarm-worker.sbatch, NUL-terminated (generated at build time).
extern const char kWorkerBatchScript[];
}  // namespace internal

/// What one `sbatch --array` submission asks for.
struct SlurmArraySpec {
  std::string job_name;  ///< --job-name
  int tasks = 1;         ///< --array=0-(tasks-1)
  int cpus_per_task = 1;
  std::string partition, account, time;    ///< empty: the cluster's (or the script's) default
  std::vector<std::string> extra_options;  ///< --sbatch-option values, after the named ones
  std::string output;                      ///< --output pattern (absolute)
  /// NAME=VALUE settings of the script (GPSFARM_COORDINATOR, ...), passed in sbatch's environment.
  std::vector<std::string> environment;
};

/// A finished program: its exit status (128 + signal if killed) and what it printed.
struct ProgramResult {
  int status = -1;
  std::string out, err;
};

/// Runs `program` (looked up on PATH) with `args`, `input` on its stdin and `environment` added to
/// this process's, in its own process group (a terminal's Ctrl-C does not reach it), killed after
/// `timeout_ms`. NotFound if the program is not on PATH; IoError if it could not be run or timed
/// out.
Status RunProgram(const std::string& program, const std::vector<std::string>& args,
                  const std::string& input, const std::vector<std::string>& environment,
                  int timeout_ms, ProgramResult* result);

/// Submits the array with the compiled-in batch script on sbatch's stdin; `*job_id` is the array's
/// job id. NotFound if sbatch is not on PATH; InvalidArgument with sbatch's message if it refused.
Status SubmitWorkerArray(const SlurmArraySpec& spec, std::string* job_id);

/// How many tasks of the array Slurm still lists (pending, running or completing); Unavailable if
/// squeue could not say (the controller did not answer).
Status ArrayTasksLeft(const std::string& job_id, int* tasks);

/// `scancel JOB_ID`: pending tasks are removed, running ones get SIGTERM (then SIGKILL after the
/// cluster's KillWait).
Status CancelArray(const std::string& job_id);

}  // namespace gps::embedded
