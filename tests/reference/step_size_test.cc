// Step-size rule (thesis eqs. 16–17; reference _stepadjust with step_rule 'laplace' and
// _set_new_mult) held to the reference's outputs: mdgps::AdaptStepMultipliers, the step 5 that
// worker/mdgps/src/mdgps.cc runs, and traj::UpdateStepMultiplier under it.
// Data: tests/data/reference/step_size.json.

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "gps/mdgps/iteration_steps.h"
#include "gps/testing/schema_defaults.h"
#include "gps/traj/step_size.h"
#include "reference_data.h"

namespace gps::reference {
namespace {

using traj::StepSizeOptions;

// The reference clips the per-iteration factor to [0.1, 5.0] (hard-coded); gpsfarm to [1/f, f]
// (deliberate: the thesis sets the decrease factor to the inverse of the increase factor).
StepSizeOptions ReferenceLikeOptions(const Json& j, double adaptation_factor) {
  StepSizeOptions o = gps::testing::DefaultStepSize();
  o.adaptation_factor = adaptation_factor;
  o.min_step_mult = j["min_step_mult"];
  o.max_step_mult = j["max_step_mult"];
  o.min_improvement_gap = 1e-4;
  return o;
}

// f = 5 reproduces the reference's upper clip, f = 10 its lower clip (1/f = 0.1).
constexpr double kUpperClipFactor = 5.0;
constexpr double kLowerClipFactor = 10.0;

// Expected costs are sums of forward-pass quadratic forms (see c_step_test.cc): rounding only.
constexpr double kSameArithmetic = 1e-9;

TEST(ReferenceStepSizeTest, SetNewMultMatchesReference) {
  // Every case is compared with the reference's recorded multiplier under each f whose clip
  // [1/f, f] acts like the reference's [0.1, 5] at the case's factor: f = 5 unless the factor is
  // below 0.2 (where gpsfarm's lower clip 1/5 is not the reference's 0.1), f = 10 unless it is
  // above 5 (where 10 is not 5). Each case falls under at least one of the two.
  const Json j = LoadReference("step_size.json");
  int compared_upper = 0, compared_lower = 0;
  for (const Json& c : j["set_new_mult"]) {
    const double predicted = c["predicted"], actual = c["actual"], step_mult = c["step_mult"];
    const double expected = c["new_step_mult"];
    SCOPED_TRACE(::testing::Message() << predicted << " " << actual << " " << step_mult);
    const double factor = predicted / (2.0 * std::max(1e-4, predicted - actual));
    bool compared = false;
    for (const double f : {kUpperClipFactor, kLowerClipFactor}) {
      if (f == kUpperClipFactor ? factor < 1.0 / kUpperClipFactor : factor > kUpperClipFactor) {
        continue;
      }
      const double got =
          traj::UpdateStepMultiplier(step_mult, predicted, actual, ReferenceLikeOptions(j, f));
      EXPECT_NEAR(got, expected, 1e-15 * expected) << "f = " << f;
      compared = true;
      ++(f == kUpperClipFactor ? compared_upper : compared_lower);
    }
    EXPECT_TRUE(compared);
  }
  std::printf("[ measured ] _set_new_mult cases compared: %d with f = 5, %d with f = 10\n",
              compared_upper, compared_lower);
}

TEST(ReferenceStepSizeTest, LaplaceRuleMatchesReference) {
  // Two conditions, one multiplier: the five expected costs averaged over conditions, then
  // predicted = prev_laplace − prev_predicted, actual = prev_laplace − cur_laplace.
  const Json j = LoadReference("step_size.json");
  const StepSizeOptions options = ReferenceLikeOptions(j, kUpperClipFactor);
  const traj::LinearGaussianDynamics prev_dynamics = Dynamics(j["prev_dynamics"]);
  const traj::LinearGaussianDynamics dynamics = Dynamics(j["current_dynamics"]);
  const traj::LinearGaussianPolicy linearization = Policy(j["policy_linearization"]);
  const std::size_t M = j["conditions"].size();
  std::vector<traj::QuadraticCost> costs;
  std::vector<traj::LinearGaussianPolicy> prev_linearizations, sub_policies;
  for (const Json& c : j["conditions"]) {
    costs.push_back(Cost(c["cost"]));
    prev_linearizations.push_back(Policy(c["prev_policy_linearization"]));
    sub_policies.push_back(Policy(c["sub_policy"]));
  }
  std::vector<mdgps::StepSizeCondition> inputs(M);
  for (std::size_t m = 0; m < M; ++m) {
    // The harness gave the reference one cost per condition for both iterations; the previous
    // anchor is not read by the laplace rule.
    inputs[m] = {&prev_linearizations[m],
                 &prev_linearizations[m],
                 &sub_policies[m],
                 &prev_dynamics,
                 &costs[m],
                 &linearization,
                 &dynamics,
                 &costs[m],
                 j["conditions"][m]["step_mult_before"].get<double>()};
  }
  const std::vector<mdgps::StepSizeUpdate> updates =
      mdgps::AdaptStepMultipliers(mdgps::StepRule::kLaplace, inputs, options);
  ASSERT_EQ(updates.size(), M);
  for (std::size_t m = 0; m < M; ++m) {
    SCOPED_TRACE(m);
    const Json& c = j["conditions"][m];
    const mdgps::StepSizeUpdate& u = updates[m];
    const double prev_laplace = c["prev_laplace"], prev_predicted = c["prev_predicted"],
                 cur_laplace = c["cur_laplace"], expected = c["step_mult_after"];
    EXPECT_NEAR(u.previous_cost, prev_laplace, kSameArithmetic * prev_laplace);
    EXPECT_NEAR(u.predicted_cost, prev_predicted, kSameArithmetic * prev_predicted);
    EXPECT_NEAR(u.actual_cost, cur_laplace, kSameArithmetic * cur_laplace);
    // The factor must lie inside gpsfarm's clip range for the comparison to be meaningful.
    const double factor = u.predicted_improvement /
                          (2.0 * std::max(1e-4, u.predicted_improvement - u.actual_improvement));
    EXPECT_GT(factor, 1.0 / options.adaptation_factor);
    EXPECT_LT(factor, options.adaptation_factor);
    // The factor is a quotient of differences of ~20-unit costs: rounding 1e-14 relative in each
    // cost becomes ~1e-13 in the factor.
    EXPECT_NEAR(u.step_mult, expected, kSameArithmetic * expected);
    std::printf(
        "[ measured ] laplace costs rel diff %.3e %.3e %.3e; step_mult %.15g (ref %.15g), rel "
        "%.3e\n",
        std::abs(u.previous_cost / prev_laplace - 1.0),
        std::abs(u.predicted_cost / prev_predicted - 1.0),
        std::abs(u.actual_cost / cur_laplace - 1.0), u.step_mult, expected,
        std::abs(u.step_mult / expected - 1.0));
  }
}

}  // namespace
}  // namespace gps::reference
