#pragma once

// Adapter from the results store's rows to the report's plain input. Header-only on purpose:
// gps::report itself does not depend on the store; the programs that read a store (the `report`
// and `run` commands) include this and link both.

#include <map>
#include <string>
#include <vector>

#include "gps/config/experiment.h"
#include "gps/config/sweep.h"
#include "gps/farm/iteration.h"
#include "gps/report/aggregate.h"
#include "gps/store/types.h"

namespace gps::report {

/// One stored iteration as the aggregation's input, flattened as everywhere (gps/farm/iteration.h).
/// Sample distance curves are taken if the iterations were read with them (StoreReader::
/// CompletedRuns with_distances); the unstable counts are the row's columns (the only record of
/// them in a store written before the message was kept).
inline IterationData FromStoreRecord(const store::StoredIteration& stored) {
  const farm::IterationResult& r = stored.result;
  IterationData data;
  data.iteration = r.iteration();
  data.sample_cost = farm::SampleCosts(r);
  data.sample_unstable = stored.columns.sample_unstable;
  data.policy_cost = farm::PolicyCosts(r);
  data.policy_unstable = stored.columns.policy_unstable;
  data.test_cost = farm::TestCosts(r);
  data.test_unstable = stored.columns.test_unstable.value_or(-1);
  data.policy_variance_mean = farm::MeanPolicyVariance(r);
  for (const farm::ConditionResult& c : r.conditions()) {
    for (const farm::DistanceCurve& curve : c.sample_distance()) {
      if (curve.distance_m_size() > 0)
        data.sample_distance.emplace_back(curve.distance_m().begin(), curve.distance_m().end());
    }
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
