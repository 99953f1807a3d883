// Step-size rule (thesis eqs. 16–17; reference _stepadjust with step_rule 'laplace' and
// _set_new_mult) held to the reference's outputs. gpsfarm's step 5 (worker/mdgps/src/mdgps.cc)
// is not callable on its own, so its arithmetic is composed here from the same public pieces it
// uses: traj::EstimateCost per condition, the condition average, traj::UpdateStepMultiplier.
// Data: tests/data/reference/step_size.json.

#include <gtest/gtest.h>

#include <algorithm>
#include <vector>

#include "gps/traj/marginals.h"
#include "gps/traj/step_size.h"
#include "reference_data.h"

namespace gps::reference {
namespace {

using traj::StepSizeOptions;

// The reference clips the per-iteration factor to [0.1, 5.0] (hard-coded); gpsfarm to [1/f, f].
// f = 5 reproduces the upper clip; the lower one is 0.2 instead of 0.1 (deliberate: the thesis
// sets the decrease factor to the inverse of the increase factor).
StepSizeOptions ReferenceLikeOptions(const Json& j) {
  StepSizeOptions o;
  o.adaptation_factor = 5.0;
  o.min_step_mult = j["min_step_mult"];
  o.max_step_mult = j["max_step_mult"];
  o.improvement_floor = 1e-4;
  return o;
}

// Expected costs are sums of forward-pass quadratic forms (see c_step_test.cc): rounding only.
constexpr double kSameArithmetic = 1e-9;

TEST(ReferenceStepSizeTest, SetNewMultMatchesReference) {
  const Json j = LoadReference("step_size.json");
  const StepSizeOptions options = ReferenceLikeOptions(j);
  for (const Json& c : j["set_new_mult"]) {
    const double predicted = c["predicted"], actual = c["actual"], step_mult = c["step_mult"];
    const double expected = c["new_step_mult"];
    SCOPED_TRACE(::testing::Message() << predicted << " " << actual << " " << step_mult);
    const double got = traj::UpdateStepMultiplier(step_mult, predicted, actual, options);
    const double factor = predicted / (2.0 * std::max(1e-4, predicted - actual));
    if (factor >= 1.0 / options.adaptation_factor) {
      EXPECT_NEAR(got, expected, 1e-15 * expected);
    } else {
      // Below gpsfarm's lower clip: the reference multiplies by max(0.1, factor), gpsfarm by
      // 1/f = 0.2 (both then clipped to [min_step_mult, max_step_mult]).
      const double lo = options.min_step_mult, hi = options.max_step_mult;
      EXPECT_NEAR(expected, std::clamp(std::max(0.1, factor) * step_mult, lo, hi), 1e-15);
      EXPECT_NEAR(got, std::clamp(0.2 * step_mult, lo, hi), 1e-15);
    }
  }
}

TEST(ReferenceStepSizeTest, LaplaceRuleMatchesReference) {
  // Two conditions, one multiplier: the five expected costs averaged over conditions, then
  // predicted = prev_laplace − prev_predicted, actual = prev_laplace − cur_laplace.
  const Json j = LoadReference("step_size.json");
  const StepSizeOptions options = ReferenceLikeOptions(j);
  const traj::LinearGaussianDynamics prev_dynamics = Dynamics(j["prev_dynamics"]);
  const traj::LinearGaussianDynamics dynamics = Dynamics(j["current_dynamics"]);
  const traj::LinearGaussianPolicy linearization = Policy(j["policy_linearization"]);
  const int M = static_cast<int>(j["conditions"].size());
  double previous = 0.0, predicted_new = 0.0, actual_new = 0.0;
  for (const Json& c : j["conditions"]) {
    const traj::QuadraticCost cost = Cost(c["cost"]);
    const double prev_laplace =
        traj::EstimateCost(Policy(c["prev_policy_linearization"]), prev_dynamics, cost);
    const double prev_predicted = traj::EstimateCost(Policy(c["sub_policy"]), prev_dynamics, cost);
    const double cur_laplace = traj::EstimateCost(linearization, dynamics, cost);
    EXPECT_NEAR(prev_laplace, c["prev_laplace"].get<double>(), kSameArithmetic * prev_laplace);
    EXPECT_NEAR(prev_predicted, c["prev_predicted"].get<double>(),
                kSameArithmetic * prev_predicted);
    EXPECT_NEAR(cur_laplace, c["cur_laplace"].get<double>(), kSameArithmetic * cur_laplace);
    std::printf("[ measured ] laplace costs rel diff %.3e %.3e %.3e\n",
                std::abs(prev_laplace / c["prev_laplace"].get<double>() - 1.0),
                std::abs(prev_predicted / c["prev_predicted"].get<double>() - 1.0),
                std::abs(cur_laplace / c["cur_laplace"].get<double>() - 1.0));
    previous += prev_laplace / M;
    predicted_new += prev_predicted / M;
    actual_new += cur_laplace / M;
  }
  const double predicted = previous - predicted_new, actual = previous - actual_new;
  // The factor must lie inside gpsfarm's clip range for the comparison to be meaningful.
  const double factor = predicted / (2.0 * std::max(1e-4, predicted - actual));
  ASSERT_GT(factor, 1.0 / options.adaptation_factor);
  for (const Json& c : j["conditions"]) {
    const double expected = c["step_mult_after"];
    const double got =
        traj::UpdateStepMultiplier(c["step_mult_before"], predicted, actual, options);
    // The factor is a quotient of differences of ~20-unit costs: rounding 1e-14 relative in each
    // cost becomes ~1e-13 in the factor.
    EXPECT_NEAR(got, expected, kSameArithmetic * expected);
    std::printf("[ measured ] step_mult %.15g (ref %.15g), rel %.3e\n", got, expected,
                std::abs(got / expected - 1.0));
  }
}

}  // namespace
}  // namespace gps::reference
