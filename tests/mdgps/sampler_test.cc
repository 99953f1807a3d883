#include "gps/mdgps/sampler.h"

#include <cmath>
#include <cstring>
#include <stdexcept>
#include <string>

#include <gtest/gtest.h>

#include "gps/testing/numdiff.h"
#include "gps/testing/schema_defaults.h"

namespace gps::mdgps {
namespace {

// The schema's exploration noise (noise.*), for rollouts and generators.
RolloutSpec DefaultSpec() {
  RolloutSpec spec;
  spec.noise = gps::testing::DefaultNoise();
  return spec;
}
NoiseOptions Unsmoothed() {
  NoiseOptions noise = gps::testing::DefaultNoise();
  noise.smooth = false;
  return noise;
}

bool BitwiseEqual(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b) {
  return a.rows() == b.rows() && a.cols() == b.cols() &&
         std::memcmp(a.data(), b.data(), sizeof(double) * a.size()) == 0;
}

TEST(GaussianFilterTest, KernelRadiusAndNormalisationAsScipy) {
  EXPECT_EQ(GaussianKernel(2.0).size(), 17);  // radius ⌊4·2 + ½⌋ = 8
  EXPECT_EQ(GaussianKernel(0.5).size(), 5);   // radius 2
  EXPECT_NEAR(GaussianKernel(2.0).sum(), 1.0, 1e-15);
}

TEST(GaussianFilterTest, ImpulseAtBoundaryMatchesHandComputation) {
  // σ = 0.5: weights ∝ (e^−8, e^−2, 1, e^−2, e^−8). Reflect mode mirrors about the edge, so index −1
  // reads x[0] and −2 reads x[1].
  const double z = 1.0 + 2.0 * std::exp(-2.0) + 2.0 * std::exp(-8.0);
  const double w0 = 1.0 / z, w1 = std::exp(-2.0) / z, w2 = std::exp(-8.0) / z;
  Eigen::MatrixXd data = Eigen::MatrixXd::Zero(5, 1);
  data(0, 0) = 1.0;
  Eigen::VectorXd scratch(5);
  GaussianFilterColumns(GaussianKernel(0.5), data, scratch);
  Eigen::VectorXd expected(5);
  expected << w0 + w1, w1 + w2, w2, 0.0, 0.0;
  EXPECT_TRUE(testing::MatricesNear(data, expected, 1e-15));
}

TEST(GaussianFilterTest, InteriorValueAndShortSignal) {
  // Interior point of a ramp: a symmetric kernel reproduces a linear signal away from the edges.
  Eigen::MatrixXd ramp(30, 1);
  for (int i = 0; i < 30; ++i) ramp(i, 0) = 0.5 * i - 3.0;
  Eigen::VectorXd scratch(30);
  Eigen::MatrixXd filtered = ramp;
  GaussianFilterColumns(GaussianKernel(2.0), filtered, scratch);
  EXPECT_TRUE(testing::MatricesNear(filtered.middleRows(8, 14), ramp.middleRows(8, 14), 1e-12));
  // A constant signal shorter than the kernel radius stays constant (reflection repeats it).
  Eigen::MatrixXd constant = Eigen::MatrixXd::Constant(3, 2, 1.7);
  Eigen::VectorXd short_scratch(3);
  GaussianFilterColumns(GaussianKernel(2.0), constant, short_scratch);
  EXPECT_TRUE(testing::MatricesNear(constant, Eigen::MatrixXd::Constant(3, 2, 1.7), 1e-14));
}

// The schema holds the defaults (mdgps::DefaultOptions); the struct's own zero state is rejected.
TEST(NoiseGeneratorTest, TheSchemasNoiseIsValidAndTheUnfilledOptionsAreNot) {
  std::string why;
  EXPECT_TRUE(gps::testing::DefaultNoise().IsValid(&why)) << why;
  EXPECT_FALSE(NoiseOptions{}.IsValid(&why));
  EXPECT_NE(why.find("smooth_sigma_steps"), std::string::npos);
  EXPECT_THROW(NoiseGenerator(6, 4, NoiseOptions{}), std::invalid_argument);
}

TEST(NoiseGeneratorTest, UnsmoothedNoiseIsTheStreamInRowMajorOrder) {
  NoiseGenerator generator(6, 4, Unsmoothed());
  Eigen::MatrixXd noise(6, 4);
  RandomStream stream(3, "noise");
  generator.Generate(&stream, noise);
  RandomStream replay(3, "noise");
  for (int t = 0; t < 6; ++t) {
    for (int j = 0; j < 4; ++j) EXPECT_EQ(noise(t, j), replay.Normal());
  }
}

TEST(NoiseGeneratorTest, SmoothedNoiseHasUnitSampleVariancePerDimension) {
  NoiseGenerator generator(80, 4, gps::testing::DefaultNoise());
  Eigen::MatrixXd noise(80, 4);
  RandomStream stream(5, "noise");
  generator.Generate(&stream, noise);
  for (int j = 0; j < 4; ++j) {
    const double mean = noise.col(j).mean();
    EXPECT_NEAR((noise.col(j).array() - mean).square().mean(), 1.0, 1e-12);
  }
  // Smoothing correlates neighbouring steps: lag-1 autocorrelation of a σ = 2 filter is e^{−1/16}
  // ≈ 0.94 in expectation; over 4 × 79 pairs it is far above the ≈ 0 of white noise.
  double lag1 = 0.0;
  for (int j = 0; j < 4; ++j) {
    const Eigen::VectorXd c = noise.col(j).array() - noise.col(j).mean();
    lag1 += c.head(79).dot(c.tail(79)) / c.squaredNorm();
  }
  EXPECT_GT(lag1 / 4.0, 0.7);
}

TEST(LinearGaussianSamplerTest, ActionIsGainTimesStatePlusOffsetPlusCholNoise) {
  traj::LinearGaussianPolicy policy(2, 13, 4, 1.0);
  policy.K[1](0, 0) = 2.0;
  policy.K[1](3, 12) = -1.0;
  policy.k[1] << 1.0, 2.0, 3.0, 4.0;
  policy.cov[1] << 4.0, 2.0, 0.0, 0.0,  //
      2.0, 5.0, 0.0, 0.0,               //
      0.0, 0.0, 9.0, 0.0,               //
      0.0, 0.0, 0.0, 1.0;
  LinearGaussianSampler sampler(policy);
  Eigen::VectorXd x = Eigen::VectorXd::Zero(13);
  x(0) = 0.5;
  x(12) = 2.0;
  Eigen::VectorXd xi(4);
  xi << 1.0, -1.0, 0.5, 2.0;
  Eigen::VectorXd u(4);
  sampler.Act(1, x, xi, u);
  // chol: L = [[2, 0], [1, 2]] on the first block, 3 and 1 on the diagonal after.
  Eigen::VectorXd expected(4);
  expected << 1.0 + 1.0 + 2.0, 2.0 + (1.0 - 2.0), 3.0 + 1.5, 4.0 - 2.0 + 2.0;
  EXPECT_TRUE(testing::MatricesNear(u, expected, 1e-14));
}

TEST(LinearGaussianSamplerTest, RejectsIndefiniteCovariance) {
  traj::LinearGaussianPolicy policy(1, 13, 4, 1.0);
  policy.cov[0](2, 2) = -1.0;
  EXPECT_THROW(LinearGaussianSampler{policy}, std::invalid_argument);
}

// A hover policy: thrust m·g, no feedback.
traj::LinearGaussianPolicy HoverPolicy(int T, double variance) {
  traj::LinearGaussianPolicy policy(T, 13, 4, variance);
  const sim::QuadcopterParams params;
  for (int t = 0; t < T; ++t) policy.k[t](0) = params.mass_kg * params.gravity_mps2;
  return policy;
}

TEST(SampleConditionTest, NoiseFreeHoverStaysAtTarget) {
  const sim::SimplifiedQuadcopter plant;
  const traj::LinearGaussianPolicy policy = HoverPolicy(80, 1.0);
  LinearGaussianSampler sampler(policy);
  RolloutSpec spec = DefaultSpec();
  spec.noisy = false;
  const SampleBatch batch = SampleCondition(
      plant, sampler, sim::StateAtRest(Eigen::Vector3d::Zero()), 2, spec, 1, "s", 1, 0);
  EXPECT_LT(batch.cost.maxCoeff(), 1e-20);
  EXPECT_EQ(batch.UnstableCount(), 0);
  EXPECT_TRUE(BitwiseEqual(batch.trajectories.X[0], batch.trajectories.X[1]));
}

TEST(SampleConditionTest, RecordsDistancesCostsAndUnstableFlag) {
  const sim::SimplifiedQuadcopter plant;
  const traj::LinearGaussianPolicy policy = HoverPolicy(10, 1.0);
  LinearGaussianSampler sampler(policy);
  RolloutSpec spec = DefaultSpec();
  spec.T = 10;
  spec.noisy = false;
  spec.target = Eigen::Vector3d(1.0, 0.0, 0.0);
  const SampleBatch near = SampleCondition(
      plant, sampler, sim::StateAtRest(Eigen::Vector3d(1.0, 2.0, 0.0)), 1, spec, 1, "s", 1, 0);
  EXPECT_NEAR(near.distance(0, 0), 2.0, 1e-15);
  EXPECT_NEAR(near.cost(0, 0), 4.0 / 3.0, 1e-15);
  EXPECT_NEAR(near.MeanCost(0), 4.0 / 3.0, 1e-9);
  EXPECT_FALSE(near.unstable[0]);
  const SampleBatch far = SampleCondition(
      plant, sampler, sim::StateAtRest(Eigen::Vector3d(7.5, 0.0, 0.0)), 1, spec, 1, "s", 1, 0);
  EXPECT_TRUE(far.unstable[0]);
  EXPECT_EQ(far.UnstableCount(), 1);
}

TEST(SampleConditionTest, EachSampleDependsOnlyOnItsStreamName) {
  const sim::SimplifiedQuadcopter plant;
  const traj::LinearGaussianPolicy policy = HoverPolicy(80, 0.5);
  LinearGaussianSampler sampler(policy);
  const RolloutSpec spec = DefaultSpec();
  const sim::State x0 = sim::StateAtRest(Eigen::Vector3d(0.5, -0.5, 1.0));
  const SampleBatch a = SampleCondition(plant, sampler, x0, 3, spec, 42, "sample", 2, 1);
  const SampleBatch b = SampleCondition(plant, sampler, x0, 2, spec, 42, "sample", 2, 1);
  for (int n = 0; n < 2; ++n) {
    EXPECT_TRUE(BitwiseEqual(a.trajectories.U[n], b.trajectories.U[n]));
    EXPECT_TRUE(BitwiseEqual(a.trajectories.X[n], b.trajectories.X[n]));
  }
  EXPECT_FALSE(BitwiseEqual(a.trajectories.U[0], a.trajectories.U[1]));
  const SampleBatch other_iteration =
      SampleCondition(plant, sampler, x0, 1, spec, 42, "sample", 3, 1);
  const SampleBatch other_condition =
      SampleCondition(plant, sampler, x0, 1, spec, 42, "sample", 2, 0);
  const SampleBatch other_seed = SampleCondition(plant, sampler, x0, 1, spec, 43, "sample", 2, 1);
  EXPECT_FALSE(BitwiseEqual(a.trajectories.U[0], other_iteration.trajectories.U[0]));
  EXPECT_FALSE(BitwiseEqual(a.trajectories.U[0], other_condition.trajectories.U[0]));
  EXPECT_FALSE(BitwiseEqual(a.trajectories.U[0], other_seed.trajectories.U[0]));
}

TEST(SampleConditionTest, WhiteNoiseActionsHavePolicyCovariance) {
  // Monte Carlo: 400 rollouts × 80 steps = 32 000 draws of u − k = L ξ. C = S C₀ S with the moment
  // rows scaled by S = diag(1, 0.01, 0.01, 0.01) so the body stays well-behaved; the sample estimate
  // of C₀ is within 0.08 of it entry-wise (standard error ≈ √(2/32000)·2 ≈ 0.016 for the largest).
  const sim::SimplifiedQuadcopter plant;
  traj::LinearGaussianPolicy policy = HoverPolicy(80, 1.0);
  Eigen::Matrix4d C0;
  C0 << 4.0, 1.0, 0.0, 0.0, 1.0, 2.0, 0.5, 0.0, 0.0, 0.5, 1.0, 0.0, 0.0, 0.0, 0.0, 0.25;
  const Eigen::Vector4d scale(1.0, 0.01, 0.01, 0.01);
  for (auto& cov : policy.cov) cov = scale.asDiagonal() * C0 * scale.asDiagonal();
  LinearGaussianSampler sampler(policy);
  RolloutSpec spec = DefaultSpec();
  spec.noise.smooth = false;
  const SampleBatch batch = SampleCondition(
      plant, sampler, sim::StateAtRest(Eigen::Vector3d::Zero()), 400, spec, 9, "mc", 1, 0);
  Eigen::Matrix4d scatter = Eigen::Matrix4d::Zero();
  for (int n = 0; n < 400; ++n) {
    for (int t = 0; t < 80; ++t) {
      const Eigen::Vector4d e =
          (batch.trajectories.U[n].row(t).transpose() - policy.k[t]).cwiseQuotient(scale);
      scatter += e * e.transpose();
    }
  }
  EXPECT_TRUE(testing::MatricesNear(scatter / 32000.0, C0, 0.08));
}

}  // namespace
}  // namespace gps::mdgps
