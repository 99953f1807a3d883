#include "gps/farm_worker/job_runner.h"

#include <stdexcept>

#include "gps/imitation/imitation.h"
#include "gps/results/iteration_result.h"

namespace gps::farm_worker {

JobOutcome MdgpsJobRunner::Run(const farm::Assign& job,
                               const std::function<void(farm::IterationResult)>& on_iteration,
                               const std::function<bool()>& should_stop) {
  JobOutcome outcome;
  try {
    // MD-GPS or an imitation baseline, as the experiment's `algorithm` says.
    const mdgps::RunStatus status = imitation::RunExperiment(
        job.config(), job.seed(), [&](const mdgps::IterationReport& report) {
          on_iteration(results::ToIterationResult(report));
          return should_stop() ? mdgps::IterationAction::kStop : mdgps::IterationAction::kContinue;
        });
    if (status.stopped) {
      outcome.kind = JobOutcome::Kind::kStopped;
    } else if (!status.ok) {
      outcome.kind = JobOutcome::Kind::kFailed;
      outcome.deterministic = true;  // same (options, seed) give the same numbers
      outcome.message = "numerical failure: " + status.ToString();
    }
  } catch (const std::invalid_argument& e) {
    outcome.kind = JobOutcome::Kind::kFailed;
    outcome.deterministic = true;
    outcome.message = std::string("invalid configuration: ") + e.what();
  } catch (const std::exception& e) {
    outcome.kind = JobOutcome::Kind::kFailed;
    outcome.deterministic = false;
    outcome.message = std::string("worker error: ") + e.what();
  }
  return outcome;
}

}  // namespace gps::farm_worker
