#pragma once

// The report's plain input (gps/report/aggregate.h) from the results store's rows: the one
// conversion the readers of a store share (`gpsfarm report`, `run`'s summary, the dashboard).
// A library of its own because it is the one place that may see both: gps::report takes plain
// data and does not depend on the store, and the store serves rows and knows nothing of the
// report (scripts/check-includes.sh forbids both arrows).

#include <vector>

#include "gps/config/sweep.h"
#include "gps/report/aggregate.h"
#include "gps/store/types.h"

namespace gps::report_input {

/// One stored iteration as the aggregation's input, flattened as everywhere (gps/farm/iteration.h).
/// Sample distance curves are taken if the iterations were read with them (StoreReader::
/// CompletedRuns with_distances); the unstable counts are the row's columns (the only record of
/// them in a store written before the message was kept).
report::IterationData FromStoreRecord(const store::StoredIteration& stored);

/// The report's input from a sweep and its completed runs: one entry per experiment of the sweep in
/// its order (empty `seeds` if none completed), then experiments with runs the sweep lacks. Each
/// entry counts the rollouts its configuration flies before iteration 1 (sample efficiency).
std::vector<report::ExperimentData> FromStoreRuns(const config::Sweep& sweep,
                                                  const std::vector<store::CompletedRun>& runs);

}  // namespace gps::report_input
