#include "result_check.h"

#include <set>

#include "gps/farm/iteration.h"

namespace gps::server::internal {

namespace {

std::string Count(std::size_t n, const char* what) { return std::to_string(n) + " " + what; }

}  // namespace

ExpectedResults ExpectedResults::Of(const config::ExperimentConfig& config) {
  const config::ExperimentConfig c = config::Resolved(config);
  ExpectedResults e;
  e.iterations = c.iterations();
  e.conditions = c.conditions().training();
  e.samples_per_condition = c.samples_per_condition();
  e.held_out = c.conditions().held_out();
  return e;
}

std::string SamplesPerConditionProblem(const farm::IterationResult& result,
                                       const ExpectedResults& expected) {
  for (int m = 0; m < result.conditions_size(); ++m) {
    const int samples = result.conditions(m).sample_cost_size();
    if (samples != expected.samples_per_condition) {
      return "iteration " + std::to_string(result.iteration()) + ": condition " +
             std::to_string(m + 1) + " of " + std::to_string(result.conditions_size()) + " has " +
             Count(static_cast<std::size_t>(samples), "sample costs") +
             ", but the configuration asks for N = " +
             std::to_string(expected.samples_per_condition);
    }
  }
  return "";
}

std::string RecordProblem(const farm::IterationResult& result, const ExpectedResults& expected) {
  const std::string at = "iteration " + std::to_string(result.iteration()) + ": ";
  if (result.iteration() < 1 || result.iteration() > expected.iterations) {
    return at + "outside 1.." + std::to_string(expected.iterations) +
           ", the iterations the configuration asks for";
  }
  const auto m = static_cast<std::size_t>(expected.conditions);
  const auto samples = m * static_cast<std::size_t>(expected.samples_per_condition);
  const std::vector<double> sample_cost = farm::SampleCosts(result);
  if (sample_cost.size() != samples) {
    return at + Count(sample_cost.size(), "sample costs") +
           ", but the configuration asks for M*N = " + std::to_string(expected.conditions) + "*" +
           std::to_string(expected.samples_per_condition) + " = " + std::to_string(samples);
  }
  const auto conditions = static_cast<std::size_t>(result.conditions_size());
  if (conditions != m) {
    return at + Count(conditions, "condition rows") +
           ", but the configuration has M = " + std::to_string(m) + " training conditions";
  }
  std::size_t policy_costs = 0;
  for (const farm::ConditionResult& c : result.conditions()) policy_costs += c.has_policy_cost();
  if (policy_costs != m) {
    return at + Count(policy_costs, "policy costs") +
           ", but the configuration has M = " + std::to_string(m) + " training conditions";
  }
  const auto test_costs = static_cast<std::size_t>(result.test_size());
  if (test_costs != static_cast<std::size_t>(expected.held_out)) {
    return at + Count(test_costs, "test costs") + ", but the configuration has " +
           std::to_string(expected.held_out) + " held-out conditions";
  }
  return "";
}

std::string CompletionProblem(const std::vector<store::StoredIteration>& stored,
                              const ExpectedResults& expected) {
  std::set<int> present;
  for (const store::StoredIteration& it : stored) {
    if (std::string problem = RecordProblem(it.result, expected); !problem.empty()) return problem;
    present.insert(it.result.iteration());
  }
  if (static_cast<int>(present.size()) == expected.iterations) return "";
  // Name the first missing iteration (and how many are missing): enough to debug a worker.
  int first_missing = 1;
  while (present.count(first_missing)) ++first_missing;
  return std::to_string(present.size()) + " of the " + std::to_string(expected.iterations) +
         " iterations stored (iteration " + std::to_string(first_missing) + " is missing)";
}

}  // namespace gps::server::internal
