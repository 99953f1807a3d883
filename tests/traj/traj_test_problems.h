#pragma once

// Seeded random TVLG problems and a Monte-Carlo sampler for the traj tests.

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <cmath>
#include <numbers>
#include <vector>

#include "gps/base/random.h"
#include "gps/traj/linear_gaussian.h"

namespace gps::traj::testing {

inline Eigen::MatrixXd RandomMatrix(RandomStream& rng, int rows, int cols, double scale) {
  Eigen::MatrixXd m(rows, cols);
  rng.FillNormal(m);
  return scale * m;
}

inline Eigen::VectorXd RandomVector(RandomStream& rng, int n, double scale) {
  Eigen::VectorXd v(n);
  rng.FillNormal(v);
  return scale * v;
}

/// A random SPD matrix with eigenvalues ≥ min_eigenvalue, off-diagonal scale ~ scale.
inline Eigen::MatrixXd RandomSpd(RandomStream& rng, int n, double min_eigenvalue, double scale) {
  const Eigen::MatrixXd A = RandomMatrix(rng, n, n, 1.0);
  return scale * (A * A.transpose()) / n + min_eigenvalue * Eigen::MatrixXd::Identity(n, n);
}

/// Stable-ish time-varying dynamics: A_t = 0.95 I + 0.1/√dX · N(0,1), B_t ~ 0.3/√dU · N(0,1).
inline LinearGaussianDynamics RandomDynamics(RandomStream& rng, int T, int dX, int dU) {
  LinearGaussianDynamics d(T, dX, dU);
  const Eigen::MatrixXd A0 =
      0.95 * Eigen::MatrixXd::Identity(dX, dX) + RandomMatrix(rng, dX, dX, 0.1 / std::sqrt(dX));
  const Eigen::MatrixXd B0 = RandomMatrix(rng, dX, dU, 0.3 / std::sqrt(dU));
  for (int t = 0; t + 1 < T; ++t) {
    d.F[t].leftCols(dX) = A0 + RandomMatrix(rng, dX, dX, 0.01);
    d.F[t].rightCols(dU) = B0 + RandomMatrix(rng, dX, dU, 0.01);
    d.f[t] = RandomVector(rng, dX, 0.05);
    d.cov[t] = RandomSpd(rng, dX, 1e-3, 1e-2);
  }
  d.x0_mean = RandomVector(rng, dX, 1.0);
  d.x0_cov = RandomSpd(rng, dX, 1e-2, 5e-2);
  return d;
}

/// A random TVLG policy with gains of size `gain_scale` and covariance eigenvalues ≥ 0.1.
inline LinearGaussianPolicy RandomPolicy(RandomStream& rng, int T, int dX, int dU,
                                         double gain_scale) {
  LinearGaussianPolicy p(T, dX, dU);
  for (int t = 0; t < T; ++t) {
    p.K[t] = RandomMatrix(rng, dU, dX, gain_scale);
    p.k[t] = RandomVector(rng, dU, 0.5);
    p.cov[t] = RandomSpd(rng, dU, 0.1, 0.5);
  }
  return p;
}

/// A random convex quadratic cost: Cm_t SPD (eigenvalues ≥ 0.1), random cv_t and cc_t.
inline QuadraticCost RandomCost(RandomStream& rng, int T, int dX, int dU) {
  QuadraticCost c(T, dX, dU);
  for (int t = 0; t < T; ++t) {
    c.Cm[t] = RandomSpd(rng, dX + dU, 0.1, 1.0);
    c.cv[t] = RandomVector(rng, dX + dU, 1.0);
    c.cc[t] = rng.Normal();
  }
  return c;
}

/// N Monte-Carlo trajectories of `policy` in `dynamics`: Y[t] is N × (dX + dU), row n = [x_t; u_t].
inline std::vector<Eigen::MatrixXd> SampleStateActions(const LinearGaussianPolicy& policy,
                                                       const LinearGaussianDynamics& dynamics,
                                                       int N, RandomStream& rng) {
  const int T = policy.T(), dX = policy.dX(), dU = policy.dU();
  std::vector<Eigen::MatrixXd> Y(T, Eigen::MatrixXd(N, dX + dU));
  const Eigen::MatrixXd L0 = dynamics.x0_cov.llt().matrixL();
  std::vector<Eigen::MatrixXd> L_policy(T), L_dynamics(T);
  for (int t = 0; t < T; ++t) {
    L_policy[t] = policy.cov[t].llt().matrixL();
    if (t + 1 < T) L_dynamics[t] = dynamics.cov[t].llt().matrixL();
  }
  Eigen::VectorXd xi_x(dX), xi_u(dU), y(dX + dU);
  for (int n = 0; n < N; ++n) {
    rng.FillNormal(xi_x);
    Eigen::VectorXd x = dynamics.x0_mean + L0 * xi_x;
    for (int t = 0; t < T; ++t) {
      rng.FillNormal(xi_u);
      y << x, policy.K[t] * x + policy.k[t] + L_policy[t] * xi_u;
      Y[t].row(n) = y.transpose();
      if (t + 1 < T) {
        rng.FillNormal(xi_x);
        x = dynamics.F[t] * y + dynamics.f[t] + L_dynamics[t] * xi_x;
      }
    }
  }
  return Y;
}

/// log N(u; K x + k, C) for one (x, u).
inline double LogDensity(const LinearGaussianPolicy& p, int t, const Eigen::VectorXd& x,
                         const Eigen::VectorXd& u) {
  const Eigen::LLT<Eigen::MatrixXd> llt(p.cov[t]);
  const Eigen::VectorXd r = u - p.K[t] * x - p.k[t];
  const Eigen::VectorXd w = llt.matrixL().solve(r);
  const double log_det = 2.0 * llt.matrixL().toDenseMatrix().diagonal().array().log().sum();
  return -0.5 * (w.squaredNorm() + log_det + p.dU() * std::log(2.0 * std::numbers::pi));
}

}  // namespace gps::traj::testing
