#include "gps/traj/policy_kl.h"

#include <gtest/gtest.h>

#include <Eigen/Cholesky>
#include <cmath>

#include "traj_test_problems.h"

namespace gps::traj {
namespace {

using testing::LogDensity;
using testing::RandomDynamics;
using testing::RandomPolicy;
using testing::SampleStateActions;

constexpr int kT = 5, kDx = 3, kDu = 2;

struct KlProblem {
  LinearGaussianDynamics dynamics;
  LinearGaussianPolicy new_policy, prev_policy;
};

KlProblem MakeProblem(std::uint64_t seed) {
  RandomStream rng(seed, "policy_kl/problem");
  KlProblem p;
  p.dynamics = RandomDynamics(rng, kT, kDx, kDu);
  p.new_policy = RandomPolicy(rng, kT, kDx, kDu, 0.3);
  p.prev_policy = RandomPolicy(rng, kT, kDx, kDu, 0.3);
  return p;
}

TEST(PolicyKlTest, SelfDivergenceIsZero) {
  const KlProblem p = MakeProblem(1);
  const StateActionMarginals m = PropagateMarginals(p.new_policy, p.dynamics);
  EXPECT_NEAR(PolicyKlDivergence(p.new_policy, p.new_policy, m), 0.0, 1e-12);
  EXPECT_NEAR(PolicyKlDivergenceConditional(p.new_policy, p.new_policy, m), 0.0, 1e-12);
}

// Both forms are expectations of per-step conditional KLs, hence ≥ 0 for any pair of policies; the
// per-step values are non-negative and sum to the total.
TEST(PolicyKlTest, NonNegativeOverManyRandomPairs) {
  for (std::uint64_t seed = 10; seed < 30; ++seed) {
    const KlProblem p = MakeProblem(seed);
    const StateActionMarginals m_new = PropagateMarginals(p.new_policy, p.dynamics);
    const StateActionMarginals m_prev = PropagateMarginals(p.prev_policy, p.dynamics);
    GaussianScratch scratch(kDx, kDu);
    PolicyPrecision new_precision(kT, kDu), prev_precision(kT, kDu);
    ASSERT_LT(ComputePolicyPrecision(p.new_policy, &new_precision, &scratch), 0);
    ASSERT_LT(ComputePolicyPrecision(p.prev_policy, &prev_precision, &scratch), 0);
    Eigen::VectorXd per_step(kT);
    const double kl = PolicyKlDivergence(p.new_policy, new_precision, p.prev_policy, prev_precision,
                                         m_new, &scratch, &per_step);
    EXPECT_GT(kl, 0.0);
    EXPECT_GE(per_step.minCoeff(), 0.0);
    EXPECT_NEAR(per_step.sum(), kl, 1e-12 * kl);
    const double kl_alt = PolicyKlDivergenceConditional(
        p.new_policy, new_precision, p.prev_policy, prev_precision, m_prev, &scratch, &per_step);
    EXPECT_GT(kl_alt, 0.0);
    EXPECT_GE(per_step.minCoeff(), 0.0);
  }
}

// Given the same marginals (those of the new policy), the residual form E[log p_new − log p_prev]
// and the closed-form conditional KL are the same quantity.
TEST(PolicyKlTest, BothFormsAgreeUnderTheSameMarginals) {
  for (std::uint64_t seed = 40; seed < 45; ++seed) {
    const KlProblem p = MakeProblem(seed);
    const StateActionMarginals m_new = PropagateMarginals(p.new_policy, p.dynamics);
    const double kl = PolicyKlDivergence(p.new_policy, p.prev_policy, m_new);
    const double kl_alt = PolicyKlDivergenceConditional(p.new_policy, p.prev_policy, m_new);
    EXPECT_NEAR(kl, kl_alt, 1e-10 * kl);
  }
}

// A one-dimensional case by hand: dX = dU = 1, T = 1, x ~ N(0, s²), p_new = N(a x, c), p_prev =
// N(0, 1): KL = ½(c + a² s² − 1 − log c).
TEST(PolicyKlTest, ScalarClosedForm) {
  LinearGaussianDynamics dynamics(1, 1, 1);
  dynamics.x0_mean << 0.0;
  dynamics.x0_cov << 0.7 * 0.7;
  LinearGaussianPolicy new_policy(1, 1, 1), prev_policy(1, 1, 1);
  new_policy.K[0] << 0.4;
  new_policy.cov[0] << 0.3;
  const StateActionMarginals m = PropagateMarginals(new_policy, dynamics);
  const double expected = 0.5 * (0.3 + 0.16 * 0.49 - 1.0 - std::log(0.3));
  EXPECT_NEAR(PolicyKlDivergence(new_policy, prev_policy, m), expected, 1e-14);
}

// Monte-Carlo check of the default form: N = 20000 trajectories of the new policy, the mean of
// Σ_t [log p_new(u_t|x_t) − log p_prev(u_t|x_t)] within 5 standard errors of the analytic value.
TEST(PolicyKlTest, DefaultFormAgreesWithMonteCarlo) {
  const KlProblem p = MakeProblem(50);
  const StateActionMarginals m_new = PropagateMarginals(p.new_policy, p.dynamics);
  const double kl = PolicyKlDivergence(p.new_policy, p.prev_policy, m_new);
  constexpr int kSamples = 20000;
  RandomStream rng(50, "policy_kl/samples");
  const std::vector<Eigen::MatrixXd> Y =
      SampleStateActions(p.new_policy, p.dynamics, kSamples, rng);
  Eigen::VectorXd log_ratio = Eigen::VectorXd::Zero(kSamples);
  for (int n = 0; n < kSamples; ++n) {
    for (int t = 0; t < kT; ++t) {
      const Eigen::VectorXd x = Y[t].row(n).head(kDx).transpose();
      const Eigen::VectorXd u = Y[t].row(n).tail(kDu).transpose();
      log_ratio(n) += LogDensity(p.new_policy, t, x, u) - LogDensity(p.prev_policy, t, x, u);
    }
  }
  const double mean = log_ratio.mean();
  const double std_dev = std::sqrt((log_ratio.array() - mean).square().sum() / (kSamples - 1));
  EXPECT_NEAR(mean, kl, 5.0 * std_dev / std::sqrt(kSamples));
}

// Monte-Carlo check of the conditional form: x_t from N = 20000 trajectories of the PREVIOUS
// policy, u ~ p_new(·|x_t) drawn afresh, the mean log-ratio within 5 standard errors of the
// analytic value.
TEST(PolicyKlTest, ConditionalFormAgreesWithMonteCarlo) {
  const KlProblem p = MakeProblem(60);
  const StateActionMarginals m_prev = PropagateMarginals(p.prev_policy, p.dynamics);
  const double kl = PolicyKlDivergenceConditional(p.new_policy, p.prev_policy, m_prev);
  constexpr int kSamples = 20000;
  RandomStream rng(60, "policy_kl/samples");
  const std::vector<Eigen::MatrixXd> Y =
      SampleStateActions(p.prev_policy, p.dynamics, kSamples, rng);
  std::vector<Eigen::MatrixXd> L_new(kT);
  for (int t = 0; t < kT; ++t) L_new[t] = p.new_policy.cov[t].llt().matrixL();
  Eigen::VectorXd log_ratio = Eigen::VectorXd::Zero(kSamples);
  Eigen::VectorXd xi(kDu);
  for (int n = 0; n < kSamples; ++n) {
    for (int t = 0; t < kT; ++t) {
      const Eigen::VectorXd x = Y[t].row(n).head(kDx).transpose();
      rng.FillNormal(xi);
      const Eigen::VectorXd u = p.new_policy.K[t] * x + p.new_policy.k[t] + L_new[t] * xi;
      log_ratio(n) += LogDensity(p.new_policy, t, x, u) - LogDensity(p.prev_policy, t, x, u);
    }
  }
  const double mean = log_ratio.mean();
  const double std_dev = std::sqrt((log_ratio.array() - mean).square().sum() / (kSamples - 1));
  EXPECT_NEAR(mean, kl, 5.0 * std_dev / std::sqrt(kSamples));
}

TEST(PolicyKlTest, PrecisionReportsNonPositiveDefiniteStep) {
  LinearGaussianPolicy policy(4, 2, 2);
  policy.cov[2] << 1.0, 2.0, 2.0, 1.0;  // eigenvalues 3, −1
  GaussianScratch scratch(2, 2);
  PolicyPrecision precision(4, 2);
  EXPECT_EQ(ComputePolicyPrecision(policy, &precision, &scratch), 2);
}

}  // namespace
}  // namespace gps::traj
