#pragma once

// Adapter from the results store's rows to the report's plain input. Header-only on purpose:
// gps::report itself does not depend on the store; the programs that read a store (the `report`
// and `run` commands) include this and link both.

#include "gps/report/aggregate.h"
#include "gps/store/results_store.h"

namespace gps::report {

/// One stored iteration as the aggregation's input. Sample distance curves are taken if the rows
/// were read with them (ResultsStore::CompletedRuns with_distances).
inline IterationData FromStoreRecord(const store::IterationRecord& record) {
  IterationData data;
  data.iteration = record.iteration;
  data.sample_costs = record.sample_cost;
  data.sample_unstable = record.sample_unstable;
  data.policy_costs = record.policy_cost;
  data.policy_unstable = record.policy_unstable;
  data.test_costs = record.test_cost;
  data.test_unstable = record.test_unstable.value_or(-1);
  for (const auto& curve : record.distances) {
    if (curve.kind == store::TrajectoryKind::kSample) data.sample_distances_m.push_back(curve.distances_m);
  }
  return data;
}

}  // namespace gps::report
