#pragma once

// Test fixtures for the dynamics tests: random linear-Gaussian systems and policies, drawn from
// seeded gps::RandomStream only, and SPD assertions.

#include <cmath>

#include <gtest/gtest.h>
#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <Eigen/Eigenvalues>

#include "gps/base/random.h"
#include "gps/traj/linear_gaussian.h"

namespace gps::dynamics::testing {

/// x_{t+1} = A x_t + B u_t + c + w, w ~ N(0, Sigma).
struct LinearSystem {
  Eigen::MatrixXd A, B, Sigma, Sigma_chol;
  Eigen::VectorXd c;
  int dX() const { return static_cast<int>(A.rows()); }
  int dU() const { return static_cast<int>(B.cols()); }
  Eigen::MatrixXd F() const {
    Eigen::MatrixXd F(dX(), dX() + dU());
    F << A, B;
    return F;
  }
};

inline Eigen::MatrixXd NormalMatrix(RandomStream* rng, int rows, int cols) {
  Eigen::MatrixXd M(rows, cols);
  rng->FillNormal(M);
  return M;
}

/// A stable random system: A = 0.9 I + 0.05 G, B = 0.3 G', c = 0.1 g, Σ = noise²·L Lᵀ with
/// L = I + 0.2·(strictly lower normal).
inline LinearSystem MakeSystem(int dX, int dU, double noise_std, RandomStream* rng) {
  LinearSystem s;
  s.A = 0.9 * Eigen::MatrixXd::Identity(dX, dX) + 0.05 * NormalMatrix(rng, dX, dX);
  s.B = 0.3 * NormalMatrix(rng, dX, dU);
  s.c = 0.1 * NormalMatrix(rng, dX, 1);
  Eigen::MatrixXd L = Eigen::MatrixXd::Identity(dX, dX);
  L.triangularView<Eigen::StrictlyLower>() = 0.2 * NormalMatrix(rng, dX, dX);
  s.Sigma = noise_std * noise_std * L * L.transpose();
  s.Sigma_chol = Eigen::LLT<Eigen::MatrixXd>(s.Sigma).matrixL();
  return s;
}

/// N trajectories of T steps: x_0 ~ N(0, I), u_t ~ N(0, I) (exploration), system noise.
inline traj::TrajectorySamples Simulate(const LinearSystem& s, int N, int T, RandomStream* rng) {
  traj::TrajectorySamples out(N, T, s.dX(), s.dU());
  Eigen::VectorXd x(s.dX()), u(s.dU()), w(s.dX());
  for (int n = 0; n < N; ++n) {
    rng->FillNormal(x);
    for (int t = 0; t < T; ++t) {
      rng->FillNormal(u);
      out.X[n].row(t) = x.transpose();
      out.U[n].row(t) = u.transpose();
      rng->FillNormal(w);
      const Eigen::VectorXd next = s.A * x + s.B * u + s.c + s.Sigma_chol * w;
      x = next;
    }
  }
  return out;
}

/// Symmetric (to 1e-12 relative) and positive definite (Cholesky succeeds, λ_min > 0).
inline ::testing::AssertionResult IsSpd(const Eigen::MatrixXd& M) {
  if (M.rows() != M.cols() || M.rows() == 0) return ::testing::AssertionFailure() << "not square";
  if (!M.allFinite()) return ::testing::AssertionFailure() << "non-finite entries";
  const double scale = std::max(1e-300, M.cwiseAbs().maxCoeff());
  const double asym = (M - M.transpose()).cwiseAbs().maxCoeff();
  if (asym > 1e-12 * scale) return ::testing::AssertionFailure() << "asymmetry " << asym;
  Eigen::LLT<Eigen::MatrixXd> llt(M);
  if (llt.info() != Eigen::Success) return ::testing::AssertionFailure() << "Cholesky failed";
  const double lambda_min = Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd>(M).eigenvalues()(0);
  if (!(lambda_min > 0.0)) return ::testing::AssertionFailure() << "λ_min = " << lambda_min;
  return ::testing::AssertionSuccess();
}

}  // namespace gps::dynamics::testing
