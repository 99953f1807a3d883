#pragma once

// What a farm worker runs for one assigned job. The transport (worker.h) only sees this interface,
// so it can be exercised with any runner; the production runner is MD-GPS (MdgpsJobRunner).

#include <functional>
#include <string>

#include "gps/mdgps/mdgps.h"
#include "proto/farm.pb.h"

namespace gps::farm_worker {

/// How a job's run ended.
struct JobOutcome {
  enum class Kind {
    kCompleted,  ///< every iteration ran
    kStopped,    ///< should_stop() turned true and the run stopped between iterations
    kFailed,     ///< see `deterministic` and `message`
  };
  Kind kind = Kind::kCompleted;
  std::string message;
  /// kFailed: the same configuration and seed fail again (numerical failure, invalid config).
  bool deterministic = false;
};

class JobRunner {
 public:
  virtual ~JobRunner() = default;
  /// Runs `job` on the calling thread. Calls `on_iteration` after each completed iteration (in
  /// order, from this thread) and polls `should_stop` between iterations. Thread-safe: several jobs
  /// run at once on different threads.
  virtual JobOutcome Run(const farm::Assign& job,
                         const std::function<void(farm::IterationResult)>& on_iteration,
                         const std::function<bool()>& should_stop) = 0;
};

/// Runs the job's experiment with gps::imitation::RunExperiment: MdgpsRun for `algorithm: mdgps`
/// (the default), the BC or DAgger baseline otherwise.
class MdgpsJobRunner final : public JobRunner {
 public:
  JobOutcome Run(const farm::Assign& job,
                 const std::function<void(farm::IterationResult)>& on_iteration,
                 const std::function<bool()>& should_stop) override;
};

}  // namespace gps::farm_worker
