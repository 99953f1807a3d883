#pragma once

// The table `gpsfarm run` prints when a sweep has ended, computed from the store with the report's
// statistics (gps/report/aggregate.h), so the numbers agree with iterations.csv.

#include <iosfwd>
#include <string>

#include "gps/base/status.h"
#include "gps/config/sweep.h"

namespace gps::embedded {

/// Jobs of the sweep by final state, as the summary counted them.
struct SummaryCounts {
  int total = 0;
  int done = 0;
  int failed = 0;
  int cancelled = 0;
  int unfinished = 0;  ///< queued or running (an interrupted run)
};

/// Writes one row per experiment of `sweep` (file order): jobs done / total, the final iteration,
/// the median and central 68.27 % band of the pooled sample costs there, the unstable percentage of
/// those samples, and the median cost of the global policy on the training conditions; then one
/// line per failed or cancelled job with its reason. Opens the store at `db_path` (no coordinator
/// may be running on it). Fails (the message names the store) if the store cannot be read.
Status WriteSummary(const std::string& db_path, const config::Sweep& sweep, std::ostream& out,
                    SummaryCounts* counts);

}  // namespace gps::embedded
