#include "gps/dynamics/dynamics_fit.h"

#include <cmath>
#include <stdexcept>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>

#include "gps/base/random.h"
#include "gps/dynamics/policy_fit.h"
#include "gps/testing/numdiff.h"
#include "gps/testing/schema_defaults.h"
#include "test_systems.h"

namespace gps::dynamics {
namespace {

// The schema holds the defaults (mdgps::DefaultOptions); the structs' own unfilled state is
// rejected, so a struct that was not filled from the configuration fails loudly.
TEST(DynamicsOptionsTest, SchemaDefaultsAreValidAndTheUnfilledStateIsNot) {
  std::string why;
  EXPECT_TRUE(gps::testing::DefaultGmm().IsValid(&why)) << why;
  EXPECT_TRUE(gps::testing::DefaultGmmPrior().IsValid(&why)) << why;
  EXPECT_TRUE(gps::testing::DefaultDynamicsFit().IsValid(&why)) << why;
  EXPECT_TRUE(gps::testing::DefaultPolicyFit().IsValid(&why)) << why;
  EXPECT_FALSE(GmmOptions{}.IsValid(&why));
  EXPECT_NE(why.find("em_max_iterations"), std::string::npos);
  EXPECT_FALSE(GmmPriorOptions{}.IsValid(&why));
  EXPECT_NE(why.find("max_trajectories"), std::string::npos);
  EXPECT_FALSE(DynamicsFitOptions{}.IsValid(&why));
  EXPECT_NE(why.find("initial_state_variance"), std::string::npos);
  EXPECT_FALSE(PolicyFitOptions{}.IsValid(&why));
  EXPECT_NE(why.find("state_regularization"), std::string::npos);
  EXPECT_THROW(DynamicsFitter(3, 2, 1, DynamicsFitOptions{}), std::invalid_argument);
}

using gps::testing::MatricesNear;
using testing::IsSpd;
using testing::LinearSystem;
using testing::MakeSystem;
using testing::Simulate;

// Empirical (biased) mean and covariance of a_t = [x_t; u_t] over the samples.
void InputMoments(const traj::TrajectorySamples& s, int t, Eigen::VectorXd* mean,
                  Eigen::MatrixXd* cov) {
  const int dA = s.dX() + s.dU();
  Eigen::MatrixXd A(dA, s.N());
  for (int n = 0; n < s.N(); ++n) A.col(n) << s.X[n].row(t).transpose(), s.U[n].row(t).transpose();
  *mean = A.rowwise().mean();
  const Eigen::MatrixXd C = A.colwise() - *mean;
  *cov = C * C.transpose() / s.N();
}

void ExpectAllSpd(const traj::LinearGaussianDynamics& dyn) {
  for (int t = 0; t + 1 < dyn.T(); ++t) EXPECT_TRUE(IsSpd(dyn.cov[t])) << "t = " << t;
  EXPECT_TRUE(IsSpd(dyn.x0_cov));
}

// Plain regression (no prior) on N samples of a known 4-state, 2-input system. Least-squares
// theory gives the standard errors: Var F̂_ij ≈ Σ_ii (S_aa⁻¹)_jj / N, Var f̂_i ≈ Σ_ii (1 + āᵀ
// S_aa⁻¹ ā)/N (S_aa, ā the inputs' empirical moments), Var Σ̂_ij ≈ (Σ_ii Σ_jj + Σ_ij²)/N, and Σ̂
// (the biased MLE) has bias −(p/N) Σ with p = dX + dU + 1 regressors. Every entry must lie within
// 5 standard errors (plus the bias for Σ) — a C/√N bound whose C is computed, not tuned — and
// the worst error must shrink as N grows tenfold (by ≈ √10 in expectation).
TEST(DynamicsFitTest, RecoversKnownSystemWithErrorShrinkingLikeOneOverSqrtN) {
  const int dX = 4, dU = 2, T = 3;
  RandomStream system_rng(1, "system");
  const LinearSystem sys = MakeSystem(dX, dU, 0.1, &system_rng);
  double previous_worst_F = std::numeric_limits<double>::infinity();
  double previous_worst_Sigma = std::numeric_limits<double>::infinity();
  for (int N : {100, 1000, 10000}) {
    RandomStream rng(N, "samples");
    const traj::TrajectorySamples samples = Simulate(sys, N, T, &rng);
    DynamicsFitter fitter(T, dX, dU, gps::testing::DefaultDynamicsFit());
    traj::LinearGaussianDynamics dyn(T, dX, dU);
    const FitSummary summary = fitter.Fit(samples, nullptr, &dyn);
    EXPECT_EQ(summary.covariance_repairs, 0);
    ExpectAllSpd(dyn);
    double worst_F = 0.0, worst_Sigma = 0.0;
    for (int t = 0; t + 1 < T; ++t) {
      Eigen::VectorXd a_mean;
      Eigen::MatrixXd S_aa;
      InputMoments(samples, t, &a_mean, &S_aa);
      const Eigen::MatrixXd S_aa_inv = S_aa.inverse();
      const Eigen::MatrixXd F_err = dyn.F[t] - sys.F();
      const Eigen::VectorXd f_err = dyn.f[t] - sys.c;
      const Eigen::MatrixXd Sigma_err = dyn.cov[t] - sys.Sigma;
      for (int i = 0; i < dX; ++i) {
        for (int j = 0; j < dX + dU; ++j) {
          const double se = std::sqrt(sys.Sigma(i, i) * S_aa_inv(j, j) / N);
          EXPECT_LE(std::abs(F_err(i, j)), 5.0 * se)
              << "N " << N << " t " << t << " F(" << i << "," << j << ")";
        }
        const double se_f = std::sqrt(sys.Sigma(i, i) * (1.0 + a_mean.dot(S_aa_inv * a_mean)) / N);
        EXPECT_LE(std::abs(f_err(i)), 5.0 * se_f) << "N " << N << " f(" << i << ")";
        for (int j = 0; j < dX; ++j) {
          const double se_S = std::sqrt(
              (sys.Sigma(i, i) * sys.Sigma(j, j) + sys.Sigma(i, j) * sys.Sigma(i, j)) / N);
          const double bias = (dX + dU + 1.0) / N * std::abs(sys.Sigma(i, j));
          EXPECT_LE(std::abs(Sigma_err(i, j)), 5.0 * se_S + bias)
              << "N " << N << " Σ(" << i << "," << j << ")";
        }
      }
      worst_F = std::max(worst_F, F_err.cwiseAbs().maxCoeff());
      worst_Sigma = std::max(worst_Sigma, Sigma_err.cwiseAbs().maxCoeff());
    }
    EXPECT_LT(worst_F, previous_worst_F) << "N " << N;
    EXPECT_LT(worst_Sigma, previous_worst_Sigma) << "N " << N;
    previous_worst_F = worst_F;
    previous_worst_Sigma = worst_Sigma;
  }
}

// The thesis setting: dX = 13, dU = 4, N = 5 samples. [x_t; u_t] has 17 dimensions but 5 points
// span at most 4 of them, so plain regression is singular (only the 1e-6 regularisation makes
// it solvable, and its answer is far off). With the GMM prior from a buffer of 10 trajectories
// of the same system (thesis buffer size and cluster settings), F is close to the truth.
TEST(DynamicsFitTest, PriorMakesFiveSamplesUsableWherePlainRegressionIsSingular) {
  const int dX = 13, dU = 4, T = 30, N = 5;
  RandomStream system_rng(2, "system");
  const LinearSystem sys = MakeSystem(dX, dU, 0.01, &system_rng);
  RandomStream rng(2, "samples");
  const traj::TrajectorySamples pretraining = Simulate(sys, 10, T, &rng);
  const traj::TrajectorySamples current = Simulate(sys, N, T, &rng);

  DynamicsPriorGmm prior(dX, dU, gps::testing::DefaultGmmPrior(),
                         RandomStream(2, "dynamics prior"));
  prior.Update(pretraining);
  prior.Update(current);  // as in the algorithm: the current samples join the buffer first
  EXPECT_EQ(prior.num_trajectories(), 10);

  DynamicsFitter fitter(T, dX, dU, gps::testing::DefaultDynamicsFit());
  traj::LinearGaussianDynamics with_prior(T, dX, dU), plain(T, dX, dU);
  fitter.Fit(current, &prior, &with_prior);
  fitter.Fit(current, nullptr, &plain);
  ExpectAllSpd(with_prior);
  ExpectAllSpd(plain);

  const double F_norm = sys.F().norm();
  double worst_prior = 0.0, best_plain = std::numeric_limits<double>::infinity();
  for (int t = 0; t + 1 < T; ++t) {
    Eigen::VectorXd a_mean;
    Eigen::MatrixXd S_aa;
    InputMoments(current, t, &a_mean, &S_aa);
    const Eigen::VectorXd eig = Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd>(S_aa).eigenvalues();
    const int rank = static_cast<int>((eig.array() > 1e-10 * eig.maxCoeff()).count());
    EXPECT_EQ(rank, N - 1) << "t " << t;  // rank-deficient: 4 of 17
    worst_prior = std::max(worst_prior, (with_prior.F[t] - sys.F()).norm() / F_norm);
    best_plain = std::min(best_plain, (plain.F[t] - sys.F()).norm() / F_norm);
  }
  // Measured (this seed): with the prior the worst relative error over t is 0.036; plain
  // regression's best is 0.81 (a ridge solution confined to the 4-dimensional span of the data).
  EXPECT_LT(worst_prior, 0.15);
  EXPECT_GT(best_plain, 0.5);
}

TEST(DynamicsFitTest, BufferKeepsExactlyMaxTrajectories) {
  const int dX = 2, dU = 1, T = 5;
  RandomStream system_rng(3, "system");
  const LinearSystem sys = MakeSystem(dX, dU, 0.1, &system_rng);
  RandomStream rng(3, "samples");
  GmmPriorOptions options = gps::testing::DefaultGmmPrior();
  options.max_trajectories = 10;
  DynamicsPriorGmm prior(dX, dU, options, RandomStream(3, "prior"));
  for (int batch = 0; batch < 3; ++batch) prior.Update(Simulate(sys, 4, T, &rng));
  EXPECT_EQ(prior.num_trajectories(), 10);  // the reference would keep 9
  EXPECT_EQ(prior.gmm().num_points(), 10 * (T - 1));
}

TEST(DynamicsFitTest, ClusterCountRule) {
  GmmPriorOptions options = gps::testing::DefaultGmmPrior();  // min 20 per cluster, max 1000
  EXPECT_EQ(ClusterCount(10 * 79, options), 39);
  EXPECT_EQ(ClusterCount(30, options), 2);
  EXPECT_EQ(ClusterCount(1, options), 1);
  options.max_clusters = 20;
  EXPECT_EQ(ClusterCount(19 * 99, options), 20);
}

// Initial state, hand-computed. Buffer x_0: (0,0), (2,0), (1,1), (3,1) → μ0 = (1.5, 0.5),
// var0 = (1.25, 0.25); current x_0: (1,1), (3,1) → x̄0 = (2, 1), var = (1, 0); N = 2,
// m0 = n0 = dX = 2, d = (0.5, 0.5), N m0/(N + m0) = 1.
TEST(DynamicsFitTest, InitialStateWithPriorBothForms) {
  const int dX = 2, dU = 1, T = 2;
  traj::TrajectorySamples old_samples(2, T, dX, dU), current(2, T, dX, dU);
  old_samples.X[0].row(0) << 0, 0;
  old_samples.X[1].row(0) << 2, 0;
  current.X[0].row(0) << 1, 1;
  current.X[1].row(0) << 3, 1;
  current.X[0].row(1) << 1.5, 0.5;
  current.X[1].row(1) << 2.0, 1.5;
  current.U[0](0, 0) = 0.3;
  current.U[1](0, 0) = -0.2;
  DynamicsPriorGmm prior(dX, dU, gps::testing::DefaultGmmPrior(), RandomStream(4, "prior"));
  prior.Update(old_samples);
  prior.Update(current);
  traj::LinearGaussianDynamics dyn(T, dX, dU);

  DynamicsFitOptions options = gps::testing::DefaultDynamicsFit();
  DynamicsFitter niw(T, dX, dU, options);
  niw.Fit(current, &prior, &dyn);
  Eigen::Matrix2d expected;
  // [N diag(var) + m0 diag(var0) + d dᵀ] / (N + n0) + 1e-6 I
  expected << 4.75 / 4 + 1e-6, 0.25 / 4, 0.25 / 4, 0.75 / 4 + 1e-6;
  EXPECT_TRUE(MatricesNear(dyn.x0_mean, Eigen::Vector2d(2, 1), 1e-15));
  EXPECT_TRUE(MatricesNear(dyn.x0_cov, expected, 1e-14));

  options.initial_state_form = InitialStatePriorForm::kReference;
  DynamicsFitter reference(T, dX, dU, options);
  reference.Fit(current, &prior, &dyn);
  // diag(max(var, 1e-6)) + m0 diag(var0) + d dᵀ / (N + n0)
  expected << 1 + 2.5 + 0.0625, 0.0625, 0.0625, 1e-6 + 0.5 + 0.0625;
  EXPECT_TRUE(MatricesNear(dyn.x0_cov, expected, 1e-14));

  // Deterministic resets without a prior: the floor alone.
  current.X[1].row(0) = current.X[0].row(0);
  niw.Fit(current, nullptr, &dyn);
  EXPECT_TRUE(MatricesNear(dyn.x0_cov, 1e-6 * Eigen::Matrix2d::Identity(), 1e-18));
}

// N = 2 (the minimum) with and without a prior, dX = 13: runs, every covariance SPD, last step 0.
TEST(DynamicsFitTest, TwoSamplesGiveSpdCovariances) {
  const int dX = 13, dU = 4, T = 6;
  RandomStream system_rng(5, "system");
  const LinearSystem sys = MakeSystem(dX, dU, 0.01, &system_rng);
  RandomStream rng(5, "samples");
  const traj::TrajectorySamples samples = Simulate(sys, 2, T, &rng);
  DynamicsPriorGmm prior(dX, dU, gps::testing::DefaultGmmPrior(), RandomStream(5, "prior"));
  prior.Update(Simulate(sys, 8, T, &rng));
  prior.Update(samples);
  DynamicsFitter fitter(T, dX, dU, gps::testing::DefaultDynamicsFit());
  traj::LinearGaussianDynamics dyn(T, dX, dU);
  const DynamicsPriorGmm* priors[] = {nullptr, &prior};
  for (const DynamicsPriorGmm* p : priors) {
    fitter.Fit(samples, p, &dyn);
    ExpectAllSpd(dyn);
    EXPECT_TRUE(dyn.F[T - 1].isZero(0.0) && dyn.f[T - 1].isZero(0.0) && dyn.cov[T - 1].isZero(0.0));
  }
}

// Conditioning against a dense reference: G = Σ_ba Σ_aa⁻¹, Σ_b|a = Σ_bb − Σ_ba Σ_aa⁻¹ Σ_ab.
TEST(GaussianFitTest, ConditioningMatchesDenseFormula) {
  RandomStream rng(6, "cond");
  const int D = 7, dA = 4;
  const Eigen::MatrixXd L = testing::NormalMatrix(&rng, D, D);
  const Eigen::MatrixXd cov = L * L.transpose() + 0.1 * Eigen::MatrixXd::Identity(D, D);
  const Eigen::VectorXd mean = testing::NormalMatrix(&rng, D, 1);
  GaussianFitWorkspace ws(D, dA);
  Eigen::MatrixXd G(D - dA, dA), cond(D - dA, D - dA);
  Eigen::VectorXd g(D - dA);
  EXPECT_EQ(ConditionGaussian(mean, cov, dA, &ws, G, g, &cond), 0);
  const Eigen::MatrixXd G_dense =
      cov.bottomLeftCorner(D - dA, dA) * cov.topLeftCorner(dA, dA).inverse();
  EXPECT_TRUE(MatricesNear(G, G_dense, 1e-10));
  EXPECT_TRUE(MatricesNear(g, mean.tail(D - dA) - G_dense * mean.head(dA), 1e-10));
  EXPECT_TRUE(MatricesNear(
      cond, cov.bottomRightCorner(D - dA, D - dA) - G_dense * cov.topRightCorner(dA, D - dA),
      1e-10));
  EXPECT_TRUE(IsSpd(cond));
}

// The NIW covariance against thesis eq. 5.2 written out densely.
TEST(GaussianFitTest, NiwCovarianceMatchesThesisEquation) {
  RandomStream rng(7, "niw");
  const int D = 3, N = 4;
  const Eigen::MatrixXd points = testing::NormalMatrix(&rng, D, N);
  NiwPrior prior;
  prior.mu0 = testing::NormalMatrix(&rng, D, 1);
  const Eigen::MatrixXd P = testing::NormalMatrix(&rng, D, D);
  prior.Phi = P * P.transpose();
  prior.m = 0.7;
  prior.n0 = 0.9;
  GaussianFitWorkspace ws(D, 1);
  Eigen::VectorXd mean(D);
  Eigen::MatrixXd cov(D, D);
  FitJointGaussian(points, &prior, &ws, mean, cov);
  const Eigen::VectorXd ybar = points.rowwise().mean();
  const Eigen::MatrixXd C = points.colwise() - ybar;
  const Eigen::VectorXd d = ybar - prior.mu0;
  const Eigen::MatrixXd expected =
      (C * C.transpose() + prior.Phi + (N * prior.m / (N + prior.m)) * d * d.transpose()) /
      (N + prior.n0);
  EXPECT_TRUE(MatricesNear(mean, ybar, 1e-15));
  EXPECT_TRUE(MatricesNear(cov, expected, 1e-12));
  EXPECT_TRUE((cov.array() == cov.transpose().array()).all());
}

}  // namespace
}  // namespace gps::dynamics
