#include "gps/mdgps/iteration_steps.h"

#include <Eigen/Core>

#include "gps/base/check.h"
#include "gps/mdgps/pretraining.h"
#include "gps/traj/marginals.h"

namespace gps::mdgps {

std::vector<StepSizeUpdate> AdaptStepMultipliers(StepRule rule,
                                                 const std::vector<StepSizeCondition>& conditions,
                                                 const traj::StepSizeOptions& options) {
  const int M = static_cast<int>(conditions.size());
  std::vector<StepSizeUpdate> updates(conditions.size());
  for (int m = 0; m < M; ++m) {
    const StepSizeCondition& c = conditions[m];
    GPS_DEMAND(c.prev_policy_linearization != nullptr && c.prev_anchor != nullptr &&
               c.sub_policy != nullptr && c.prev_dynamics != nullptr && c.prev_cost != nullptr &&
               c.policy_linearization != nullptr && c.dynamics != nullptr && c.cost != nullptr);
    const traj::LinearGaussianPolicy& previous_policy =
        rule == StepRule::kLaplace ? *c.prev_policy_linearization : *c.prev_anchor;
    StepSizeUpdate& u = updates[m];
    u.previous_cost = traj::EstimateCost(previous_policy, *c.prev_dynamics, *c.prev_cost);
    u.predicted_cost = traj::EstimateCost(*c.sub_policy, *c.prev_dynamics, *c.prev_cost);
    u.actual_cost = rule == StepRule::kClassic
                        ? traj::EstimateCost(*c.sub_policy, *c.dynamics, *c.cost)
                        : traj::EstimateCost(*c.policy_linearization, *c.dynamics, *c.cost);
  }
  double mean_previous = 0.0, mean_predicted = 0.0, mean_actual = 0.0;
  if (rule == StepRule::kLaplace) {
    for (const StepSizeUpdate& u : updates) {
      mean_previous += u.previous_cost / M;
      mean_predicted += u.predicted_cost / M;
      mean_actual += u.actual_cost / M;
    }
  }
  for (int m = 0; m < M; ++m) {
    StepSizeUpdate& u = updates[m];
    const bool averaged = rule == StepRule::kLaplace;
    const double previous = averaged ? mean_previous : u.previous_cost;
    const double predicted_new = averaged ? mean_predicted : u.predicted_cost;
    const double actual_new = averaged ? mean_actual : u.actual_cost;
    u.predicted_improvement = previous - predicted_new;
    u.actual_improvement = previous - actual_new;
    u.step_mult = traj::UpdateStepMultiplier(conditions[m].step_mult, u.predicted_improvement,
                                             u.actual_improvement, options);
  }
  return updates;
}

policy::PolicyTrainingSet SStepTrainingSet(
    const std::vector<const traj::LinearGaussianPolicy*>& targets,
    const std::vector<const traj::TrajectorySamples*>& samples) {
  GPS_DEMAND(targets.size() == samples.size());
  int rows = 0, dX = 0, dU = 0;
  for (std::size_t m = 0; m < targets.size(); ++m) {
    GPS_DEMAND(targets[m] != nullptr && samples[m] != nullptr);
    GPS_DEMAND(targets[m]->T() >= samples[m]->T());
    rows += samples[m]->N() * samples[m]->T();
    dX = targets[m]->dX();
    dU = targets[m]->dU();
  }
  policy::PolicyTrainingSet data(dX, dU, rows);
  int row = 0;
  for (std::size_t m = 0; m < targets.size(); ++m) {
    const traj::LinearGaussianPolicy& p = *targets[m];
    const traj::TrajectorySamples& s = *samples[m];
    const std::vector<Eigen::MatrixXd> precision = SubPolicyPrecisions(p);
    for (int n = 0; n < s.N(); ++n) {
      for (int t = 0; t < s.T(); ++t, ++row) {
        const Eigen::VectorXd x = s.X[n].row(t).transpose();
        data.states.col(row) = x;
        data.target_means.col(row) = p.K[t] * x + p.k[t];
        data.precision(row) = precision[t];
      }
    }
  }
  return data;
}

}  // namespace gps::mdgps
