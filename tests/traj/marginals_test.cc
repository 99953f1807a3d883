#include "gps/traj/marginals.h"

#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <cmath>

#include "gps/testing/numdiff.h"
#include "traj_test_problems.h"

namespace gps::traj {
namespace {

using gps::testing::MatricesNear;
using testing::RandomCost;
using testing::RandomDynamics;
using testing::RandomPolicy;
using testing::SampleStateActions;

constexpr int kT = 6, kDx = 3, kDu = 2;

// Monte-Carlo check of the propagated marginals. N = 20000 trajectories; each mean entry must lie
// within 5 standard errors sqrt(Σ_ii/N), each covariance entry within 5 standard errors
// sqrt((Σ_ii Σ_jj + Σ_ij²)/N) of the Gaussian sample covariance.
TEST(PropagateMarginalsTest, AgreesWithMonteCarlo) {
  RandomStream rng(11, "marginals/problem");
  const LinearGaussianDynamics dynamics = RandomDynamics(rng, kT, kDx, kDu);
  const LinearGaussianPolicy policy = RandomPolicy(rng, kT, kDx, kDu, 0.3);
  const StateActionMarginals marginals = PropagateMarginals(policy, dynamics);

  constexpr int kSamples = 20000;
  RandomStream sample_rng(11, "marginals/samples");
  const std::vector<Eigen::MatrixXd> Y = SampleStateActions(policy, dynamics, kSamples, sample_rng);
  for (int t = 0; t < kT; ++t) {
    const Eigen::VectorXd mean = Y[t].colwise().mean().transpose();
    const Eigen::MatrixXd centered = Y[t].rowwise() - mean.transpose();
    const Eigen::MatrixXd cov = centered.transpose() * centered / (kSamples - 1);
    const Eigen::MatrixXd& sigma = marginals.cov[t];
    for (int i = 0; i < kDx + kDu; ++i) {
      EXPECT_NEAR(mean(i), marginals.mean[t](i), 5.0 * std::sqrt(sigma(i, i) / kSamples))
          << "t " << t << " i " << i;
      for (int j = 0; j < kDx + kDu; ++j) {
        const double se =
            std::sqrt((sigma(i, i) * sigma(j, j) + sigma(i, j) * sigma(i, j)) / kSamples);
        EXPECT_NEAR(cov(i, j), sigma(i, j), 5.0 * se) << "t " << t << " (" << i << "," << j << ")";
      }
    }
  }
}

TEST(PropagateMarginalsTest, CovariancesAreSymmetricPsdAndDeterministic) {
  RandomStream rng(12, "marginals/problem");
  const LinearGaussianDynamics dynamics = RandomDynamics(rng, 40, 13, 4);
  const LinearGaussianPolicy policy = RandomPolicy(rng, 40, 13, 4, 0.2);
  const StateActionMarginals a = PropagateMarginals(policy, dynamics);
  const StateActionMarginals b = PropagateMarginals(policy, dynamics);
  for (int t = 0; t < 40; ++t) {
    EXPECT_TRUE(a.cov[t] == a.cov[t].transpose()) << "t " << t;
    EXPECT_GT(Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd>(a.cov[t]).eigenvalues().minCoeff(),
              0.0);
    EXPECT_TRUE(a.cov[t] == b.cov[t] && a.mean[t] == b.mean[t]);  // same inputs → same bits
  }
}

// The x-block of step 0 is the initial-state distribution, and the action block follows the policy.
TEST(PropagateMarginalsTest, FirstStepMatchesClosedForm) {
  RandomStream rng(13, "marginals/problem");
  const LinearGaussianDynamics dynamics = RandomDynamics(rng, kT, kDx, kDu);
  const LinearGaussianPolicy policy = RandomPolicy(rng, kT, kDx, kDu, 0.5);
  const StateActionMarginals m = PropagateMarginals(policy, dynamics);
  const Eigen::MatrixXd& K = policy.K[0];
  EXPECT_TRUE(MatricesNear(m.mean[0].head(kDx), dynamics.x0_mean, 0.0));
  EXPECT_TRUE(MatricesNear(m.mean[0].tail(kDu), K * dynamics.x0_mean + policy.k[0], 1e-14));
  EXPECT_TRUE(MatricesNear(m.cov[0].bottomRightCorner(kDu, kDu),
                           K * dynamics.x0_cov * K.transpose() + policy.cov[0], 1e-13));
  EXPECT_TRUE(
      MatricesNear(m.cov[0].topRightCorner(kDx, kDu), dynamics.x0_cov * K.transpose(), 1e-14));
}

// Monte-Carlo check of thesis eq. 16: N = 20000 trajectories, the sample mean of the total cost
// must be within 5 standard errors (sample std / √N) of the analytic expectation.
TEST(ExpectedCostTest, AgreesWithMonteCarlo) {
  RandomStream rng(14, "expected_cost/problem");
  const LinearGaussianDynamics dynamics = RandomDynamics(rng, kT, kDx, kDu);
  const LinearGaussianPolicy policy = RandomPolicy(rng, kT, kDx, kDu, 0.3);
  const QuadraticCost cost = RandomCost(rng, kT, kDx, kDu);
  const double expected = EstimateCost(policy, dynamics, cost);

  constexpr int kSamples = 20000;
  RandomStream sample_rng(14, "expected_cost/samples");
  const std::vector<Eigen::MatrixXd> Y = SampleStateActions(policy, dynamics, kSamples, sample_rng);
  Eigen::VectorXd totals = Eigen::VectorXd::Zero(kSamples);
  for (int n = 0; n < kSamples; ++n) {
    for (int t = 0; t < kT; ++t) {
      const Eigen::VectorXd y = Y[t].row(n).transpose();
      totals(n) += cost.cc[t] + cost.cv[t].dot(y) + 0.5 * y.dot(cost.Cm[t] * y);
    }
  }
  const double mc_mean = totals.mean();
  const double mc_std = std::sqrt((totals.array() - mc_mean).square().sum() / (kSamples - 1));
  EXPECT_NEAR(mc_mean, expected, 5.0 * mc_std / std::sqrt(kSamples));
}

// For a deterministic policy and dynamics (all covariances ~0) the expected cost is the cost of the
// single rollout, computed here step by step.
TEST(ExpectedCostTest, DeterministicRolloutCost) {
  RandomStream rng(15, "expected_cost/deterministic");
  LinearGaussianDynamics dynamics = RandomDynamics(rng, kT, kDx, kDu);
  LinearGaussianPolicy policy = RandomPolicy(rng, kT, kDx, kDu, 0.3);
  const QuadraticCost cost = RandomCost(rng, kT, kDx, kDu);
  dynamics.x0_cov.setZero();
  for (auto& c : dynamics.cov) c.setZero();
  for (auto& c : policy.cov) c.setZero();
  Eigen::VectorXd x = dynamics.x0_mean;
  double rollout_cost = 0.0;
  for (int t = 0; t < kT; ++t) {
    Eigen::VectorXd y(kDx + kDu);
    y << x, policy.K[t] * x + policy.k[t];
    rollout_cost += cost.cc[t] + cost.cv[t].dot(y) + 0.5 * y.dot(cost.Cm[t] * y);
    if (t + 1 < kT) x = dynamics.F[t] * y + dynamics.f[t];
  }
  EXPECT_NEAR(EstimateCost(policy, dynamics, cost), rollout_cost, 1e-10 * std::abs(rollout_cost));
}

}  // namespace
}  // namespace gps::traj
