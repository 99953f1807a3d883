#include "to_record.h"

#include <cmath>
#include <cstdint>

namespace gps::server::internal {

namespace {

// Mean of the finite values of one per-condition field; NaN if there are none (the store keeps
// the mean as a column for one-line queries, next to the per-condition rows).
template <typename Field>
double MeanOverConditions(const farm::IterationResult& r, Field field) {
  double sum = 0;
  int n = 0;
  for (const farm::ConditionResult& c : r.conditions()) {
    const double v = field(c);
    if (std::isfinite(v)) {
      sum += v;
      ++n;
    }
  }
  return n == 0 ? std::nan("") : sum / n;
}

}  // namespace

// The wire's IterationResult as the store's row (docs/store-schema.md): trajectories flattened
// condition-major (index = condition·N + sample), one ConditionRecord per condition.
store::IterationRecord ToRecord(const farm::IterationResult& r) {
  using C = farm::ConditionResult;
  store::IterationRecord record;
  record.iteration = r.iteration();
  record.sampler = r.sampler();
  record.anchor = r.has_anchor() ? r.anchor() : "none";  // an imitation baseline: no C-step
  record.demonstration_cost = r.demonstration_cost();
  auto add_curve = [&record](store::TrajectoryKind kind, int index,
                             const farm::DistanceCurve& curve) {
    store::DistanceCurve& out = record.distances.emplace_back();
    out.kind = kind;
    out.index = index;
    out.distances_m.assign(curve.distance_m().begin(), curve.distance_m().end());
  };
  int sample_index = 0;
  int policy_unstable = 0;
  for (const C& c : r.conditions()) {
    for (int n = 0; n < c.sample_cost_size(); ++n) record.sample_cost.push_back(c.sample_cost(n));
    for (bool unstable : c.sample_unstable()) record.sample_unstable += unstable ? 1 : 0;
    for (const farm::DistanceCurve& curve : c.sample_distance()) {
      add_curve(store::TrajectoryKind::kSample, sample_index++, curve);
    }
    record.policy_cost.push_back(c.policy_cost());
    policy_unstable += c.policy_unstable() ? 1 : 0;

    store::ConditionRecord& cr = record.conditions.emplace_back();
    cr.epsilon = c.epsilon();
    cr.eta = c.eta();
    cr.kl = c.kl();
    cr.step_mult = c.step_mult();
    cr.predicted_improvement = c.predicted_improvement();
    cr.actual_improvement = c.actual_improvement();
    cr.predicted_cost = c.predicted_cost();
    cr.dual_converged = c.dual_converged();
    cr.dual_iterations = c.dual_iterations();
    cr.pd_fixes = c.pd_fixes();
    cr.dynamics_repairs = c.dynamics_repairs();
    cr.c_step_status = c.c_step_status();
  }
  record.policy_unstable = policy_unstable;
  for (int m = 0; m < r.conditions_size(); ++m) {
    add_curve(store::TrajectoryKind::kPolicy, m, r.conditions(m).policy_distance());
  }
  int test_unstable = 0;
  for (int h = 0; h < r.test_size(); ++h) {
    record.test_cost.push_back(r.test(h).cost());
    test_unstable += r.test(h).unstable() ? 1 : 0;
    add_curve(store::TrajectoryKind::kTest, h, r.test(h).distance());
  }
  record.test_unstable = test_unstable;
  // Absent (an imitation baseline has no step rule): NaN, which the store keeps as NULL.
  const double absent = std::nan("");
  record.step_mult =
      MeanOverConditions(r, [&](const C& c) { return c.has_step_mult() ? c.step_mult() : absent; });
  record.predicted_improvement = MeanOverConditions(r, [&](const C& c) {
    return c.has_predicted_improvement() ? c.predicted_improvement() : absent;
  });
  record.actual_improvement = MeanOverConditions(
      r, [&](const C& c) { return c.has_actual_improvement() ? c.actual_improvement() : absent; });
  record.s_step = r.s_step();
  if (r.has_s_step_loss_before()) record.s_step_loss_before = r.s_step_loss_before();
  if (r.has_s_step_loss_after()) record.s_step_loss_after = r.s_step_loss_after();
  double total = 0;
  for (const farm::PhaseSeconds& p : r.seconds()) {
    record.phase_seconds.emplace_back(p.phase(), p.seconds());
    total += p.seconds();
  }
  record.seconds_total = total;
  return record;
}

}  // namespace gps::server::internal
