#pragma once

// Adapter from the results store's rows to the report's plain input. Header-only on purpose:
// gps::report itself does not depend on the store; the programs that read a store (the `report`
// and `run` commands) include this and link both.

#include <map>
#include <string>
#include <vector>

#include "gps/config/experiment.h"
#include "gps/config/sweep.h"
#include "gps/report/aggregate.h"
#include "gps/store/results_store.h"

namespace gps::report {

/// One stored iteration as the aggregation's input. Sample distance curves are taken if the rows
/// were read with them (ResultsStore::CompletedRuns with_distances).
inline IterationData FromStoreRecord(const store::IterationRecord& record) {
  IterationData data;
  data.iteration = record.iteration;
  data.sample_cost = record.sample_cost;
  data.sample_unstable = record.sample_unstable;
  data.policy_cost = record.policy_cost;
  data.policy_unstable = record.policy_unstable;
  data.test_cost = record.test_cost;
  data.test_unstable = record.test_unstable.value_or(-1);
  for (const auto& curve : record.distances) {
    if (curve.kind == store::TrajectoryKind::kSample)
      data.sample_distance.push_back(curve.distances_m);
  }
  return data;
}

/// The report's input from a sweep and its completed runs: one entry per experiment of the sweep in
/// its order (empty `seeds` if none completed), then experiments with runs the sweep lacks. Each
/// entry counts the rollouts its configuration flies before iteration 1 (sample efficiency).
inline std::vector<ExperimentData> FromStoreRuns(const config::Sweep& sweep,
                                                 const std::vector<store::CompletedRun>& runs) {
  std::vector<ExperimentData> out;
  std::map<std::string, std::size_t> index;
  for (const config::SweepExperiment& experiment : sweep.experiments) {
    index[experiment.name] = out.size();
    ExperimentData& data = out.emplace_back();
    data.name = experiment.name;
    data.pretraining_rollouts = config::CountRolloutsBeforeIteration1(experiment.config).total();
  }
  for (const store::CompletedRun& run : runs) {
    auto [it, added] = index.emplace(run.experiment, out.size());
    if (added) out.emplace_back().name = run.experiment;
    SeedRun& seed_run = out[it->second].seeds.emplace_back();
    seed_run.seed = static_cast<std::uint64_t>(run.seed);
    for (const auto& record : run.iterations)
      seed_run.iterations.push_back(FromStoreRecord(record));
  }
  return out;
}

}  // namespace gps::report
