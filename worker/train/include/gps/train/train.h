#pragma once

// `gpsfarm train SWEEP --experiment NAME --seed S`: one MD-GPS job in the foreground.
// Prints one table row per iteration as it finishes and, with --jsonl, writes one JSON
// object per iteration (schema: IterationJson below).

#include <cstdint>
#include <iosfwd>
#include <string>
#include <vector>

#include "gps/base/status.h"
#include "gps/config/sweep.h"
#include "gps/mdgps/mdgps.h"

namespace gps::train {

struct TrainOptions {
  std::string sweep_path;
  std::string experiment;
  std::uint64_t seed = 0;
  int iterations = 0;             ///< > 0: override the configuration's iteration count
  std::vector<std::string> sets;  ///< `key.path=value` overrides, applied in order
  std::string jsonl_path;         ///< empty: no JSON lines
  bool quiet = false;             ///< no table
  config::SweepLimits limits;     ///< bounds on the sweep file (--max-...)
};

/// One iteration as the single-line JSON object of --jsonl: gps::results::IterationJson of the
/// report's wire message (the keys are listed there).
std::string IterationJson(const mdgps::IterationReport& report);

/// The table header and one row (iteration, sampler, anchor, median and central 68 % range of the
/// sample costs, unstable samples, median global-policy cost, mean step multiplier, mean η, mean
/// KL/ε, seconds).
std::string TableHeader();
std::string TableRow(const mdgps::IterationReport& report);

/// Runs the job, its table to `out`. Returns kInvalidArgument for bad arguments (a sweep file that
/// does not load, an unknown experiment, a bad override, an unwritable --jsonl) and kNumerical
/// for a numerical failure (NaN, or a dual search without a positive-definite solution); the
/// message is the line for the user.
Status RunTrain(const TrainOptions& options, std::ostream& out);

}  // namespace gps::train
