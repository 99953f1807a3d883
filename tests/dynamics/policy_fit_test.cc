#include "gps/dynamics/policy_fit.h"

#include <vector>

#include <gtest/gtest.h>
#include <Eigen/QR>

#include "gps/base/random.h"
#include "gps/testing/numdiff.h"
#include "gps/testing/schema_defaults.h"
#include "test_systems.h"

namespace gps::dynamics {
namespace {

using gps::testing::MatricesNear;
using testing::IsSpd;
using testing::NormalMatrix;

// States of N trajectories from a random stable system driven by random inputs.
std::vector<Eigen::MatrixXd> SampleStates(int N, int T, int dX, RandomStream* rng) {
  RandomStream system_rng(77, "policy test system");
  const testing::LinearSystem sys = testing::MakeSystem(dX, 2, 0.05, &system_rng);
  const traj::TrajectorySamples s = testing::Simulate(sys, N, T, rng);
  return s.X;
}

struct LinearPolicy {
  Eigen::MatrixXd K;
  Eigen::VectorXd k;
  // μ(x) = K x + k on a T × dX block.
  void operator()(const Eigen::Ref<const Eigen::MatrixXd>& states,
                  Eigen::Ref<Eigen::MatrixXd> means) const {
    means = (states * K.transpose()).rowwise() + k.transpose();
  }
};

traj::TrajectorySamples StatesAndMeans(const std::vector<Eigen::MatrixXd>& X,
                                       const LinearPolicy& policy) {
  const int T = static_cast<int>(X[0].rows());
  traj::TrajectorySamples s(static_cast<int>(X.size()), T, static_cast<int>(X[0].cols()),
                            static_cast<int>(policy.K.rows()));
  for (int n = 0; n < s.N(); ++n) {
    s.X[n] = X[n];
    policy(X[n], s.U[n]);
  }
  return s;
}

Eigen::MatrixXd NetworkCovariance(int dU, double scale) {
  Eigen::MatrixXd C = scale * Eigen::MatrixXd::Identity(dU, dU);
  for (int i = 0; i < dU; ++i) C(i, i) *= 1.0 + i;
  C(0, 1) = C(1, 0) = 0.3 * scale;
  return C;
}

// Noiseless points of u = K x + k, thesis sizes (dX = 13, dU = 4, N = 5) with the policy prior
// from 10 buffered trajectories relabelled by the same policy. Every cluster of the prior is
// consistent with u = K x + k up to its covariance jitter, ≈ 1e-6 in every direction, which
// attenuates K̄ by jitter / (smallest within-cluster state variance) — measured worst entry error
// 4e-4 over t, hence 2e-3 — and leaves a residual ≈ 1e-6: S̄_t = network covariance.
// Without the prior, N = 20 > dX + 1 points determine the policy up to the 1e-8 state
// regularisation ε, whose effect is known to first order: K̄ = K (I − ε S_xx⁻¹), so
// |K̄ − K| ≤ ε ‖K‖ ‖S_xx⁻¹‖, and S̄_t = network covariance + ε K Kᵀ.
TEST(PolicyFitTest, RecoversKnownLinearPolicyFromNoiselessPoints) {
  const int dX = 13, dU = 4, T = 10;
  RandomStream rng(1, "policy");
  LinearPolicy policy{0.5 * NormalMatrix(&rng, dU, dX), NormalMatrix(&rng, dU, 1)};
  const Eigen::MatrixXd network_cov = NetworkCovariance(dU, 0.1);

  PolicyPriorGmm prior(dX, dU, gps::testing::DefaultGmmPrior(), PolicySampleMode::kAdd,
                       RandomStream(1, "policy prior"));
  prior.Update(SampleStates(10, T, dX, &rng), policy);
  const std::vector<Eigen::MatrixXd> current_states = SampleStates(5, T, dX, &rng);
  prior.Update(current_states, policy);
  const traj::TrajectorySamples current = StatesAndMeans(current_states, policy);

  PolicyFitter fitter(T, dX, dU, gps::testing::DefaultPolicyFit());
  traj::LinearGaussianPolicy fit(T, dX, dU);
  const FitSummary summary = fitter.Fit(current, network_cov, &prior, &fit);
  EXPECT_EQ(summary.covariance_repairs, 0);
  for (int t = 0; t < T; ++t) {
    SCOPED_TRACE(::testing::Message() << "t " << t);
    EXPECT_TRUE(MatricesNear(fit.K[t], policy.K, 2e-3));
    EXPECT_TRUE(MatricesNear(fit.k[t], policy.k, 2e-3));
    EXPECT_TRUE(MatricesNear(fit.cov[t], network_cov, 1e-5));
    EXPECT_TRUE(IsSpd(fit.cov[t]));
  }

  const traj::TrajectorySamples many = StatesAndMeans(SampleStates(20, T, dX, &rng), policy);
  fitter.Fit(many, network_cov, nullptr, &fit);
  const double epsilon = gps::testing::DefaultPolicyFit().state_regularization;
  for (int t = 0; t < T; ++t) {
    Eigen::MatrixXd states(dX, many.N());
    for (int n = 0; n < many.N(); ++n) states.col(n) = many.X[n].row(t).transpose();
    const Eigen::MatrixXd centered = states.colwise() - states.rowwise().mean();
    const Eigen::MatrixXd S_xx = centered * centered.transpose() / many.N();
    const double bound = 2.0 * epsilon * policy.K.norm() * S_xx.inverse().norm();
    EXPECT_TRUE(MatricesNear(fit.K[t], policy.K, bound));
    EXPECT_TRUE(MatricesNear(fit.k[t], policy.k, 10.0 * bound));
    const Eigen::MatrixXd expected = network_cov + epsilon * policy.K * policy.K.transpose();
    EXPECT_TRUE(MatricesNear(fit.cov[t], expected, 1e-12));
    EXPECT_TRUE(IsSpd(fit.cov[t]));
  }
}

// With noisy means and no prior, the residual is the covariance of the least-squares residuals
// (computed here independently by a QR solve of [x 1] β = u), and S̄_t = residual + network
// covariance (+ ε K Kᵀ from the 1e-8 state regularisation, first order, see above); changing
// the network covariance shifts S̄_t by exactly the difference.
TEST(PolicyFitTest, CovarianceIsResidualPlusNetworkCovariance) {
  const int dX = 5, dU = 3, T = 4, N = 200;
  RandomStream rng(2, "policy");
  LinearPolicy policy{NormalMatrix(&rng, dU, dX), NormalMatrix(&rng, dU, 1)};
  traj::TrajectorySamples s = StatesAndMeans(SampleStates(N, T, dX, &rng), policy);
  for (int n = 0; n < N; ++n) s.U[n] += 0.2 * NormalMatrix(&rng, T, dU);

  PolicyFitter fitter(T, dX, dU, gps::testing::DefaultPolicyFit());
  traj::LinearGaussianPolicy fit1(T, dX, dU), fit2(T, dX, dU);
  const Eigen::MatrixXd C1 = NetworkCovariance(dU, 0.1), C2 = NetworkCovariance(dU, 0.5);
  fitter.Fit(s, C1, nullptr, &fit1);
  fitter.Fit(s, C2, nullptr, &fit2);
  for (int t = 0; t < T; ++t) {
    Eigen::MatrixXd design(N, dX + 1), targets(N, dU);
    for (int n = 0; n < N; ++n) {
      design.row(n) << s.X[n].row(t), 1.0;
      targets.row(n) = s.U[n].row(t);
    }
    const Eigen::MatrixXd beta = design.colPivHouseholderQr().solve(targets);
    const Eigen::MatrixXd residuals = targets - design * beta;
    const Eigen::MatrixXd residual_cov = residuals.transpose() * residuals / N;
    EXPECT_TRUE(MatricesNear(fit1.K[t], beta.topRows(dX).transpose(), 1e-6));
    EXPECT_TRUE(MatricesNear(fit1.k[t], beta.row(dX).transpose(), 1e-6));
    const Eigen::MatrixXd K_ls = beta.topRows(dX).transpose();
    const double epsilon = gps::testing::DefaultPolicyFit().state_regularization;
    EXPECT_TRUE(
        MatricesNear(fit1.cov[t], residual_cov + C1 + epsilon * K_ls * K_ls.transpose(), 1e-12));
    EXPECT_TRUE(MatricesNear(fit2.cov[t] - fit1.cov[t], C2 - C1, 1e-12));
    EXPECT_TRUE(IsSpd(fit1.cov[t]));
    EXPECT_TRUE(IsSpd(fit2.cov[t]));
  }
}

// 'add' keeps the newest max_trajectories; 'replace' keeps only the new batch; every update
// relabels all buffered states with the current network (callback once per buffered trajectory).
TEST(PolicyFitTest, SampleModesAndRelabelling) {
  const int dX = 3, dU = 2, T = 8;
  RandomStream rng(3, "policy");
  LinearPolicy policy{NormalMatrix(&rng, dU, dX), NormalMatrix(&rng, dU, 1)};
  int calls = 0;
  const PolicyMeanFunction counting = [&](const Eigen::Ref<const Eigen::MatrixXd>& x,
                                          Eigen::Ref<Eigen::MatrixXd> u) {
    ++calls;
    policy(x, u);
  };
  PolicyPriorGmm add(dX, dU, gps::testing::DefaultGmmPrior(), PolicySampleMode::kAdd,
                     RandomStream(3, "a"));
  PolicyPriorGmm replace(dX, dU, gps::testing::DefaultGmmPrior(), PolicySampleMode::kReplace,
                         RandomStream(3, "r"));
  for (int batch = 0; batch < 3; ++batch) {
    const std::vector<Eigen::MatrixXd> states = SampleStates(4, T, dX, &rng);
    calls = 0;
    add.Update(states, counting);
    EXPECT_EQ(calls, add.num_trajectories());
    replace.Update(states, counting);
  }
  EXPECT_EQ(add.num_trajectories(), 10);  // 12 added, newest 10 kept (no off-by-one)
  EXPECT_EQ(add.gmm().num_points(), 10 * T);
  EXPECT_EQ(replace.num_trajectories(), 4);
  EXPECT_EQ(replace.gmm().num_points(), 4 * T);
}

}  // namespace
}  // namespace gps::dynamics
