#include "gps/traj/step_size.h"
#include "gps/testing/schema_defaults.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

namespace gps::traj {
namespace {

TEST(StepSizeTest, DefaultsAreValidAndBadValuesAreRejected) {
  std::string why;
  EXPECT_TRUE(gps::testing::DefaultStepSize().IsValid(&why));
  StepSizeOptions bad = gps::testing::DefaultStepSize();
  bad.adaptation_factor = 0.9;
  EXPECT_FALSE(bad.IsValid(&why));
  EXPECT_NE(why.find("adaptation_factor"), std::string::npos);
  bad = gps::testing::DefaultStepSize();
  bad.min_step_mult = 2.0;
  bad.max_step_mult = 1.0;
  EXPECT_FALSE(bad.IsValid(nullptr));
  bad = gps::testing::DefaultStepSize();
  bad.min_improvement_gap = 0.0;
  EXPECT_FALSE(bad.IsValid(nullptr));
}

// The schema holds the defaults (mdgps::DefaultOptions); the struct's own zero state is rejected.
TEST(StepSizeTest, DefaultConstructedIsInvalid) {
  std::string why;
  EXPECT_FALSE(StepSizeOptions{}.IsValid(&why));
  EXPECT_NE(why.find("adaptation_factor"), std::string::npos);
}

TEST(StepSizeTest, InteriorValueIsTheQuadraticModelMaximiser) {
  StepSizeOptions options = gps::testing::DefaultStepSize();
  options.adaptation_factor = 4.0;
  // predicted 10, actual 4: r = 10 / (2·6) = 5/6, inside [1/4, 4].
  EXPECT_DOUBLE_EQ(StepMultiplierFactor(10.0, 4.0, options), 10.0 / 12.0);
  EXPECT_DOUBLE_EQ(UpdateStepMultiplier(2.0, 10.0, 4.0, options), 2.0 * 10.0 / 12.0);
}

TEST(StepSizeTest, ActualAtLeastPredictedGrowsByTheFactor) {
  const StepSizeOptions options = gps::testing::DefaultStepSize();  // f = 1.33
  // Denominator floored at 1e-4: r = 10 / 2e-4 → clipped to f.
  EXPECT_DOUBLE_EQ(StepMultiplierFactor(10.0, 10.0, options), 1.33);
  EXPECT_DOUBLE_EQ(StepMultiplierFactor(10.0, 25.0, options), 1.33);
  // Tiny predicted gain with actual ≥ predicted: r = 1e-5 / 2e-4 = 0.05 → clipped to 1/f.
  EXPECT_DOUBLE_EQ(StepMultiplierFactor(1e-5, 1.0, options), 1.0 / 1.33);
}

TEST(StepSizeTest, NegativePredictedShrinksByTheFactor) {
  const StepSizeOptions options = gps::testing::DefaultStepSize();
  EXPECT_DOUBLE_EQ(StepMultiplierFactor(-3.0, -10.0, options), 1.0 / 1.33);  // r = −3/14 < 0
  EXPECT_DOUBLE_EQ(StepMultiplierFactor(-3.0, 5.0, options), 1.0 / 1.33);    // floored denominator
  EXPECT_DOUBLE_EQ(StepMultiplierFactor(0.0, -1.0, options), 1.0 / 1.33);    // r = 0
}

TEST(StepSizeTest, NonFiniteInputsShrink) {
  const StepSizeOptions options = gps::testing::DefaultStepSize();
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  EXPECT_DOUBLE_EQ(StepMultiplierFactor(nan, 1.0, options), 1.0 / 1.33);
  EXPECT_DOUBLE_EQ(StepMultiplierFactor(1.0, nan, options), 1.0 / 1.33);
  EXPECT_DOUBLE_EQ(StepMultiplierFactor(inf, 1.0, options), 1.0 / 1.33);
}

TEST(StepSizeTest, AccumulatedMultiplierIsClippedToItsBounds) {
  StepSizeOptions options =
      gps::testing::DefaultStepSize();  // [0.01, 10]: the reference's generic upper bound
  options.max_step_mult = 10.0;
  EXPECT_DOUBLE_EQ(UpdateStepMultiplier(9.0, 10.0, 10.0, options), 10.0);   // 9·1.33 > 10
  EXPECT_DOUBLE_EQ(UpdateStepMultiplier(0.012, -1.0, 0.0, options), 0.01);  // 0.012/1.33 < 0.01
  double step_mult = 1.0;
  for (int i = 0; i < 100; ++i) step_mult = UpdateStepMultiplier(step_mult, 1.0, 5.0, options);
  EXPECT_DOUBLE_EQ(step_mult, 10.0);
}

TEST(StepSizeTest, KlConstraintIsKlStepTimesMultTimesHorizon) {
  const StepSizeOptions options = gps::testing::DefaultStepSize();  // kl_step 0.1
  EXPECT_DOUBLE_EQ(KlConstraint(2.0, 80, options), 0.1 * 2.0 * 80);
}

}  // namespace
}  // namespace gps::traj
