#pragma once

// Two steps of an MD-GPS iteration (mdgps.h) as functions of their inputs, so that the run and the
// differential tests (tests/reference) execute the same code: the step-size rule of step 5
// (docs/algorithm.md "Step size"; thesis eqs. 16–17, 5.19–5.21) and the S-step's training rows of
// step 7 (docs/algorithm.md "S-step"; thesis eq. 15).

#include <vector>

#include "gps/mdgps/mdgps.h"
#include "gps/policy/global_policy.h"
#include "gps/traj/linear_gaussian.h"
#include "gps/traj/step_size.h"

namespace gps::mdgps {

/// The inputs of step 5 for one condition at iteration i ≥ 2. Every pointer must be non-null and
/// stay valid during the call; which of them a rule reads is documented at AdaptStepMultipliers.
struct StepSizeCondition {
  const traj::LinearGaussianPolicy* prev_policy_linearization = nullptr;  ///< π̄_{i−1}
  const traj::LinearGaussianPolicy* prev_anchor = nullptr;  ///< the previous C-step's anchor
  const traj::LinearGaussianPolicy* sub_policy = nullptr;   ///< p_i, the previous C-step's result
  const traj::LinearGaussianDynamics* prev_dynamics = nullptr;  ///< fitted at iteration i − 1
  const traj::QuadraticCost* prev_cost = nullptr;               ///< expanded at iteration i − 1
  const traj::LinearGaussianPolicy* policy_linearization = nullptr;  ///< π̄_i
  const traj::LinearGaussianDynamics* dynamics = nullptr;            ///< fitted at iteration i
  const traj::QuadraticCost* cost = nullptr;                         ///< expanded at iteration i
  double step_mult = 1.0;  ///< the multiplier before this iteration's update (> 0)
};

/// What step 5 computed for one condition.
struct StepSizeUpdate {
  /// The condition's own expected costs (traj::EstimateCost), before any averaging: previous
  /// (π̄_{i−1}, or the previous anchor, under the previous dynamics and cost), predicted (p_i under
  /// the previous dynamics and cost) and actual (π̄_i under the current ones, or p_i for classic).
  double previous_cost = 0.0;
  double predicted_cost = 0.0;
  double actual_cost = 0.0;
  /// The improvements the rule forms from them (laplace: from the condition averages).
  double predicted_improvement = 0.0;
  double actual_improvement = 0.0;
  /// traj::UpdateStepMultiplier(step_mult, predicted, actual).
  double step_mult = 0.0;
};

/// Step 5 for all conditions. Per condition m, previous = EstimateCost(laplace ? π̄_{i−1} : previous
/// anchor, prev dynamics, prev cost), predicted = EstimateCost(p_i, prev dynamics, prev cost),
/// actual = EstimateCost(classic ? p_i : π̄_i, dynamics, cost). Laplace (the reference's
/// `_stepadjust`) replaces the three by their means over the conditions, so every condition gets
/// the same multiplier update. Then predicted improvement = previous − predicted, actual
/// improvement = previous − actual, and the multiplier is updated by traj::UpdateStepMultiplier.
/// Returns one update per condition, in order.
std::vector<StepSizeUpdate> AdaptStepMultipliers(StepRule rule,
                                                 const std::vector<StepSizeCondition>& conditions,
                                                 const traj::StepSizeOptions& options);

/// The pooled S-step rows of step 7 (and of the catch-up S-step): for every condition m (in
/// order), sample n and step t, the state x = samples[m].X[n] row t, the target K_t x + k_t of
/// targets[m] and the weight C_t⁻¹ of targets[m] (SubPolicyPrecisions). Rows are ordered
/// (condition, sample, step), as the reference's `_update_policy` stacks them. REQUIRES: the two
/// vectors have the same length, non-null entries, and every policy covers the samples' horizon.
policy::PolicyTrainingSet SStepTrainingSet(
    const std::vector<const traj::LinearGaussianPolicy*>& targets,
    const std::vector<const traj::TrajectorySamples*>& samples);

}  // namespace gps::mdgps
