#pragma once

// The one flattening of an iteration's results (farm.IterationResult, proto/farm.proto) into the
// arrays and counts its readers show: the trajectories condition-major (index = condition·N +
// sample), the global policy per training condition, the held-out conditions in order. `gpsfarm
// train --jsonl`, the store's derived columns (docs/store-schema.md), the report and the dashboard
// all read an iteration through these functions, so a quantity has one name and one order.

#include <cmath>
#include <optional>
#include <vector>

#include "proto/farm.pb.h"

namespace gps::farm {

/// The M·N sample costs, condition-major.
inline std::vector<double> SampleCosts(const IterationResult& r) {
  std::vector<double> out;
  for (const ConditionResult& c : r.conditions())
    out.insert(out.end(), c.sample_cost().begin(), c.sample_cost().end());
  return out;
}

/// The global policy's cost from each training condition (NaN where a condition has none).
inline std::vector<double> PolicyCosts(const IterationResult& r) {
  std::vector<double> out;
  out.reserve(static_cast<std::size_t>(r.conditions_size()));
  for (const ConditionResult& c : r.conditions())
    out.push_back(c.has_policy_cost() ? c.policy_cost() : std::nan(""));
  return out;
}

/// The global policy's cost from each held-out condition (NaN where one has none).
inline std::vector<double> TestCosts(const IterationResult& r) {
  std::vector<double> out;
  out.reserve(static_cast<std::size_t>(r.test_size()));
  for (const HeldOutResult& h : r.test()) out.push_back(h.has_cost() ? h.cost() : std::nan(""));
  return out;
}

/// How many sampled trajectories were unstable (flags not reported count as stable).
inline int SampleUnstableCount(const IterationResult& r) {
  int n = 0;
  for (const ConditionResult& c : r.conditions())
    for (bool unstable : c.sample_unstable()) n += unstable ? 1 : 0;
  return n;
}

/// How many of the global policy's runs from the training conditions were unstable.
inline int PolicyUnstableCount(const IterationResult& r) {
  int n = 0;
  for (const ConditionResult& c : r.conditions()) n += c.policy_unstable() ? 1 : 0;
  return n;
}

/// How many of the held-out runs were unstable; nullopt if any held-out result lacks the flag.
inline std::optional<int> TestUnstableCount(const IterationResult& r) {
  int n = 0;
  for (const HeldOutResult& h : r.test()) {
    if (!h.has_unstable()) return std::nullopt;
    n += h.unstable() ? 1 : 0;
  }
  return n;
}

/// Mean of the finite values of one per-condition field over the conditions that report it; NaN if
/// there are none. `field` maps a ConditionResult to an optional<double>.
template <typename Field>
double MeanOverConditions(const IterationResult& r, Field field) {
  double sum = 0;
  int n = 0;
  for (const ConditionResult& c : r.conditions()) {
    const std::optional<double> v = field(c);
    if (v && std::isfinite(*v)) {
      sum += *v;
      ++n;
    }
  }
  return n == 0 ? std::nan("") : sum / n;
}

/// Mean of the global policy's action variance diag Σ_π (docs/algorithm.md, the S-step); NaN when
/// the iteration does not report it.
inline double MeanPolicyVariance(const IterationResult& r) {
  if (r.policy_variance_size() == 0) return std::nan("");
  double sum = 0;
  for (double v : r.policy_variance()) sum += v;
  return sum / r.policy_variance_size();
}

/// Total wall time of the iteration's phases [s].
inline double TotalSeconds(const IterationResult& r) {
  double total = 0;
  for (const PhaseSeconds& p : r.seconds()) total += p.seconds();
  return total;
}

}  // namespace gps::farm
