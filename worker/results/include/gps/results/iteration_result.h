#pragma once

// One MD-GPS iteration's results in the shape everything downstream reads: the wire message
// farm.IterationResult (proto/farm.proto), one ConditionResult per training condition. The
// algorithm's IterationReport is converted once, here; `gpsfarm train --jsonl` renders the same
// message, and the coordinator converts it once more into the store's row (docs/store-schema.md),
// so the names of every reported quantity come from one definition: the proto.

#include <string>

#include "gps/mdgps/mdgps.h"
#include "proto/farm.pb.h"

namespace gps::results {

/// The report as the wire message: every sampled, policy and held-out trajectory with its
/// distance curve, the C-step and step-size quantities per condition, S-step losses, Σ_π, timings.
farm::IterationResult ToIterationResult(const mdgps::IterationReport& report);

/// One iteration as the single-line JSON object of `gpsfarm train --jsonl`. Keys: iteration,
/// sampler, anchor, demonstration_cost; the trajectories flattened condition-major — sample_cost
/// (M·N), sample_unstable (count), sample_distance (M·N arrays), policy_cost (M), policy_unstable
/// (count), policy_distance (M arrays), test_cost, test_unstable, test_distance (held-out); then
/// every per-condition field of ConditionResult from step_mult on, each an array of M values under
/// its proto name (step_mult, epsilon, eta, kl, predicted_improvement, actual_improvement,
/// predicted_cost, dual_converged, dual_iterations, pd_fixes, dynamics_repairs, c_step_status);
/// then s_step, catch_up_s_step, policy_variance (dU), s_step_loss_before/after (null when no
/// S-step ran) and seconds (object: phase → wall seconds). Non-finite numbers are written as null,
/// and so are fields the message leaves out because they do not apply (anchor, demonstration_cost
/// and the per-condition step quantities of an imitation baseline: each array then holds nulls).
std::string IterationJson(const farm::IterationResult& result);

}  // namespace gps::results
