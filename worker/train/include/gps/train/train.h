#pragma once

// `gpsfarm train SWEEP --experiment NAME --seed S`: one MD-GPS job in the foreground (issue 3,
// item 9). Prints one table row per iteration as it finishes and, with --jsonl, writes one JSON
// object per iteration (schema: IterationJson below).

#include <cstdint>
#include <iosfwd>
#include <string>
#include <vector>

#include "gps/base/exit_codes.h"
#include "gps/config/sweep.h"
#include "gps/mdgps/mdgps.h"

namespace gps::train {

// Exit statuses (gps/base/exit_codes.h): kExitOk, kExitUsage (bad arguments, invalid sweep file
// or override), kExitNumerical (NaN, or a dual search without a PD solution).

struct TrainOptions {
  std::string sweep_path;
  std::string experiment;
  std::uint64_t seed = 0;
  int iterations = 0;                ///< > 0: override the configuration's iteration count
  std::vector<std::string> sets;     ///< `key.path=value` overrides, applied in order
  std::string jsonl_path;            ///< empty: no JSON lines
  bool quiet = false;                ///< no table
  config::SweepLimits limits;        ///< bounds on the sweep file (--max-...)
};

/// One iteration as a single-line JSON object with the keys: iteration (1-based), sampler and
/// anchor ("sub" | "global"), demonstration_cost (bool), sample_cost (M·N, condition-major),
/// sample_unstable (count), sample_distance (M·N arrays of T distances), policy_cost (M),
/// policy_unstable (count), policy_distance (M × T), test_cost (held-out conditions), test_unstable,
/// test_distance, step_mult, epsilon, eta, kl, predicted_improvement, actual_improvement,
/// predicted_cost, dual_converged, dual_iterations, pd_fixes (all arrays, one per condition),
/// s_step_loss_before/after (null when no S-step ran), seconds (object: phase → wall seconds).
/// Non-finite numbers are written as null.
std::string IterationJson(const mdgps::IterationReport& report);

/// The table header and one row (iteration, sampler, anchor, median and central 68 % range of the
/// sample costs, unstable samples, median global-policy cost, mean step multiplier, mean η, mean
/// KL/ε, seconds).
std::string TableHeader();
std::string TableRow(const mdgps::IterationReport& report);

/// Runs the command; messages for the user go to `err`. Returns kExitOk, kExitUsage or kExitNumerical.
int RunTrain(const TrainOptions& options, std::ostream& out, std::ostream& err);

}  // namespace gps::train
