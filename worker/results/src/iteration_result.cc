#include "gps/results/iteration_result.h"

#include <google/protobuf/descriptor.h>

#include "gps/base/check.h"
#include "gps/farm/iteration.h"
#include "json_writer.h"

namespace gps::results {

namespace {

void SetCurve(const Eigen::Ref<const Eigen::VectorXd>& distance, farm::DistanceCurve* curve) {
  curve->mutable_distance_m()->Reserve(static_cast<int>(distance.size()));
  for (Eigen::Index t = 0; t < distance.size(); ++t) curve->add_distance_m(distance[t]);
}

void WriteCurve(const farm::DistanceCurve& curve, JsonWriter* json) {
  json->BeginArray();
  for (double d : curve.distance_m()) json->Number(d);
  json->EndArray();
}

// One value of a singular scalar field of `message`, by its type.
void WriteField(const google::protobuf::Message& message,
                const google::protobuf::FieldDescriptor& field, JsonWriter* json) {
  using google::protobuf::FieldDescriptor;
  const google::protobuf::Reflection& reflection = *message.GetReflection();
  if (field.has_presence() && !reflection.HasField(message, &field)) {
    json->Null();  // not reported (an algorithm without this quantity)
    return;
  }
  switch (field.cpp_type()) {
    case FieldDescriptor::CPPTYPE_DOUBLE:
      json->Number(reflection.GetDouble(message, &field));
      break;
    case FieldDescriptor::CPPTYPE_INT32: json->Int(reflection.GetInt32(message, &field)); break;
    case FieldDescriptor::CPPTYPE_BOOL: json->Bool(reflection.GetBool(message, &field)); break;
    case FieldDescriptor::CPPTYPE_STRING:
      json->String(reflection.GetString(message, &field));
      break;
    default: GPS_DEMAND(false && "ConditionResult step fields are double, int32, bool or string");
  }
}

}  // namespace

farm::IterationResult ToIterationResult(const mdgps::IterationReport& report) {
  farm::IterationResult r;
  r.set_iteration(report.iteration);
  r.set_sampler(mdgps::SamplerKindName(report.sampler));
  if (report.trajectory_optimisation) {
    r.set_anchor(mdgps::AnchorKindName(report.anchor));
    r.set_demonstration_cost(report.demonstration_cost);
  }
  for (const mdgps::ConditionReport& c : report.conditions) {
    farm::ConditionResult* out = r.add_conditions();
    for (double cost : c.sample_costs) out->add_sample_cost(cost);
    for (bool unstable : c.sample_unstable) out->add_sample_unstable(unstable);
    for (Eigen::Index n = 0; n < c.sample_distances.rows(); ++n) {
      SetCurve(c.sample_distances.row(n).transpose(), out->add_sample_distance());
    }
    out->set_policy_cost(c.policy.cost);
    out->set_policy_unstable(c.policy.unstable);
    SetCurve(c.policy.distance, out->mutable_policy_distance());
    if (!report.trajectory_optimisation) continue;  // no C-step or step rule: absent
    out->set_step_mult(c.step_mult);
    out->set_epsilon(c.epsilon);
    out->set_eta(c.eta);
    out->set_kl(c.kl);
    out->set_predicted_improvement(c.predicted_improvement);
    out->set_actual_improvement(c.actual_improvement);
    out->set_predicted_cost(c.predicted_cost);
    out->set_dual_converged(c.dual_converged);
    out->set_dual_iterations(c.dual_iterations);
    out->set_pd_fixes(c.pd_fixes);
    out->set_dynamics_repairs(c.dynamics_repairs);
    out->set_c_step_status(c.c_step_status);
  }
  for (const mdgps::PolicyEvaluation& e : report.test) {
    farm::HeldOutResult* out = r.add_test();
    out->set_cost(e.cost);
    out->set_unstable(e.unstable);
    SetCurve(e.distance, out->mutable_distance());
  }
  r.set_s_step(report.s_step);
  r.set_catch_up_s_step(report.catch_up_s_step);
  if (report.s_step) {
    r.set_s_step_loss_before(report.s_step_loss_before);
    r.set_s_step_loss_after(report.s_step_loss_after);
  }
  for (Eigen::Index j = 0; j < report.policy_variance.size(); ++j) {
    r.add_policy_variance(report.policy_variance(j));
  }
  for (int p = 0; p < mdgps::kNumPhases; ++p) {
    farm::PhaseSeconds* phase = r.add_seconds();
    phase->set_phase(mdgps::PhaseName(static_cast<mdgps::Phase>(p)));
    phase->set_seconds(report.seconds[p]);
  }
  return r;
}

std::string IterationJson(const farm::IterationResult& r) {
  JsonWriter json;
  json.BeginObject();
  json.Key("iteration").Int(r.iteration());
  json.Key("sampler").String(r.sampler());
  json.Key("anchor");
  if (r.has_anchor())
    json.String(r.anchor());
  else
    json.Null();
  json.Key("demonstration_cost");
  if (r.has_demonstration_cost())
    json.Bool(r.demonstration_cost());
  else
    json.Null();

  json.Key("sample_cost").BeginArray();
  for (double cost : farm::SampleCosts(r)) json.Number(cost);
  json.EndArray();
  json.Key("sample_unstable").Int(farm::SampleUnstableCount(r));
  json.Key("sample_distance").BeginArray();
  for (const farm::ConditionResult& c : r.conditions()) {
    for (const farm::DistanceCurve& curve : c.sample_distance()) WriteCurve(curve, &json);
  }
  json.EndArray();

  json.Key("policy_cost").BeginArray();
  for (double cost : farm::PolicyCosts(r)) json.Number(cost);
  json.EndArray();
  json.Key("policy_unstable").Int(farm::PolicyUnstableCount(r));
  json.Key("policy_distance").BeginArray();
  for (const farm::ConditionResult& c : r.conditions()) WriteCurve(c.policy_distance(), &json);
  json.EndArray();

  json.Key("test_cost").BeginArray();
  for (double cost : farm::TestCosts(r)) json.Number(cost);
  json.EndArray();
  json.Key("test_unstable");
  if (const std::optional<int> n = farm::TestUnstableCount(r))
    json.Int(*n);
  else
    json.Null();
  json.Key("test_distance").BeginArray();
  for (const farm::HeldOutResult& h : r.test()) WriteCurve(h.distance(), &json);
  json.EndArray();

  // The per-condition step quantities, each an array over conditions under its proto name, so a
  // field added to ConditionResult appears here without a second list to keep in step.
  const google::protobuf::Descriptor& condition = *farm::ConditionResult::descriptor();
  for (int f = 0; f < condition.field_count(); ++f) {
    const google::protobuf::FieldDescriptor& field = *condition.field(f);
    if (field.number() < farm::ConditionResult::kStepMultFieldNumber) continue;  // trajectories
    json.Key(field.name()).BeginArray();
    for (const farm::ConditionResult& c : r.conditions()) {
      if (c.GetReflection()->HasField(c, &field))
        WriteField(c, field, &json);
      else
        json.Null();  // does not apply (an imitation baseline has no C-step)
    }
    json.EndArray();
  }

  json.Key("s_step").Bool(r.s_step());
  json.Key("catch_up_s_step").Bool(r.catch_up_s_step());
  json.Key("policy_variance").BeginArray();
  for (double v : r.policy_variance()) json.Number(v);
  json.EndArray();
  json.Key("s_step_loss_before");
  if (r.has_s_step_loss_before())
    json.Number(r.s_step_loss_before());
  else
    json.Null();
  json.Key("s_step_loss_after");
  if (r.has_s_step_loss_after())
    json.Number(r.s_step_loss_after());
  else
    json.Null();
  json.Key("seconds").BeginObject();
  for (const farm::PhaseSeconds& phase : r.seconds())
    json.Key(phase.phase()).Number(phase.seconds());
  json.EndObject();
  json.EndObject();
  return json.str();
}

}  // namespace gps::results
