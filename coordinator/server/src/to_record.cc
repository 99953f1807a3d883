#include "to_record.h"

#include <cmath>
#include <cstdint>
#include <optional>
#include <vector>

namespace gps::server::internal {

namespace {

// Mean of the finite values; NaN if there are none (the store keeps one value where the report has
// one per condition; the per-condition values travel in the wire message).
double MeanOf(const google::protobuf::RepeatedField<double>& values) {
  double sum = 0;
  int n = 0;
  for (double v : values) {
    if (std::isfinite(v)) {
      sum += v;
      ++n;
    }
  }
  return n == 0 ? std::nan("") : sum / n;
}

std::vector<double> ToVector(const google::protobuf::RepeatedField<double>& values) {
  return std::vector<double>(values.begin(), values.end());
}

// The wire's IterationResult as the store's row (docs/store-schema.md).
}  // namespace

store::IterationRecord ToRecord(const farm::IterationResult& r) {
  store::IterationRecord record;
  record.iteration = r.iteration();
  record.sampler = r.sampler();
  record.anchor = r.anchor();
  record.sample_cost = ToVector(r.sample_cost());
  record.sample_unstable = r.sample_unstable();
  record.policy_cost = ToVector(r.policy_cost());
  record.policy_unstable = r.policy_unstable();
  record.test_cost = ToVector(r.test_cost());
  record.test_unstable = r.test_unstable();
  record.demonstration_cost = r.demonstration_cost();
  record.step_mult = MeanOf(r.step_mult());
  record.predicted_improvement = MeanOf(r.predicted_improvement());
  record.actual_improvement = MeanOf(r.actual_improvement());
  // One row per condition; a shorter optional array (an older worker) leaves the field unknown.
  record.conditions.resize(static_cast<size_t>(r.epsilon_size()));
  for (int c = 0; c < r.epsilon_size(); ++c) {
    store::ConditionRecord& cr = record.conditions[static_cast<size_t>(c)];
    auto real = [c](const google::protobuf::RepeatedField<double>& v) {
      return c < v.size() ? v[c] : std::nan("");
    };
    auto count = [c](const google::protobuf::RepeatedField<std::int32_t>& v) -> std::optional<int> {
      if (c < v.size()) return v[c];
      return std::nullopt;
    };
    cr.epsilon = r.epsilon(c);
    cr.eta = real(r.eta());
    cr.kl = real(r.kl());
    cr.step_mult = real(r.step_mult());
    cr.predicted_improvement = real(r.predicted_improvement());
    cr.actual_improvement = real(r.actual_improvement());
    cr.predicted_cost = real(r.predicted_cost());
    if (c < r.dual_converged_size()) cr.dual_converged = r.dual_converged(c);
    cr.dual_iterations = count(r.dual_iterations());
    cr.pd_fixes = count(r.pd_fixes());
    cr.dynamics_repairs = count(r.dynamics_repairs());
    if (c < r.c_step_status_size()) cr.c_step_status = r.c_step_status(c);
  }
  record.s_step = r.s_step();
  if (r.has_s_step_loss_before()) record.s_step_loss_before = r.s_step_loss_before();
  if (r.has_s_step_loss_after()) record.s_step_loss_after = r.s_step_loss_after();
  double total = 0;
  for (const farm::PhaseSeconds& p : r.seconds()) {
    record.phase_seconds.emplace_back(p.phase(), p.seconds());
    total += p.seconds();
  }
  record.seconds_total = total;
  auto add_curves = [&record](store::TrajectoryKind kind,
                              const google::protobuf::RepeatedPtrField<farm::DistanceCurve>& curves) {
    for (int i = 0; i < curves.size(); ++i) {
      store::DistanceCurve curve;
      curve.kind = kind;
      curve.index = i;
      curve.distances_m.assign(curves[i].distance_m().begin(), curves[i].distance_m().end());
      record.distances.push_back(std::move(curve));
    }
  };
  add_curves(store::TrajectoryKind::kSample, r.sample_distance());
  add_curves(store::TrajectoryKind::kPolicy, r.policy_distance());
  add_curves(store::TrajectoryKind::kTest, r.test_distance());
  return record;
}

}  // namespace gps::server::internal
