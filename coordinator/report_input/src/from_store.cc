#include "gps/report_input/from_store.h"

#include <cstddef>
#include <cstdint>
#include <map>
#include <string>

#include "gps/config/experiment.h"
#include "gps/farm/iteration.h"

namespace gps::report_input {

report::IterationData FromStoreRecord(const store::StoredIteration& stored) {
  const farm::IterationResult& r = stored.result;
  report::IterationData data;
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

std::vector<report::ExperimentData> FromStoreRuns(const config::Sweep& sweep,
                                                  const std::vector<store::CompletedRun>& runs) {
  std::vector<report::ExperimentData> out;
  std::map<std::string, std::size_t> index;
  for (const config::SweepExperiment& experiment : sweep.experiments) {
    index[experiment.name] = out.size();
    report::ExperimentData& data = out.emplace_back();
    data.name = experiment.name;
    data.pretraining_rollouts = config::CountRolloutsBeforeIteration1(experiment.config).total();
  }
  for (const store::CompletedRun& run : runs) {
    auto [it, added] = index.emplace(run.experiment, out.size());
    if (added) out.emplace_back().name = run.experiment;
    report::SeedRun& seed_run = out[it->second].seeds.emplace_back();
    seed_run.seed = static_cast<std::uint64_t>(run.seed);
    for (const auto& record : run.iterations)
      seed_run.iterations.push_back(FromStoreRecord(record));
  }
  return out;
}

}  // namespace gps::report_input
