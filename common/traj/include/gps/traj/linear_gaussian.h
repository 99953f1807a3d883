#pragma once

// The time-varying linear-Gaussian (TVLG) objects MD-GPS passes between its steps (thesis paper
// II.B, chapter 5; notation of the reference's `lin_gauss_policy.py`). Sizes: T steps, dX state, dU
// action. Containers are sized once at construction; the numerical steps write into them without
// allocating.

#include <vector>

#include <Eigen/Core>

namespace gps::traj {

/// p(u | x, t) = N(K_t x + k_t, C_t). `cov` is symmetric positive definite at every t.
struct LinearGaussianPolicy {
  LinearGaussianPolicy() = default;
  /// Zero gains and offsets, covariance `initial_variance · I`.
  LinearGaussianPolicy(int T, int dX, int dU, double initial_variance = 1.0);

  int T() const { return static_cast<int>(K.size()); }
  int dX() const { return K.empty() ? 0 : static_cast<int>(K[0].cols()); }
  int dU() const { return K.empty() ? 0 : static_cast<int>(K[0].rows()); }

  std::vector<Eigen::MatrixXd> K;    // T × (dU × dX)
  std::vector<Eigen::VectorXd> k;    // T × dU
  std::vector<Eigen::MatrixXd> cov;  // T × (dU × dU), C_t
};

/// x_{t+1} ~ N(F_t [x_t; u_t] + f_t, Σ_t) for t = 0..T−2, and x_0 ~ N(x0_mean, x0_cov).
/// Entry T−1 of F, f and cov is unused (kept zero so that all arrays have length T).
struct LinearGaussianDynamics {
  LinearGaussianDynamics() = default;
  LinearGaussianDynamics(int T, int dX, int dU);

  int T() const { return static_cast<int>(F.size()); }
  int dX() const { return F.empty() ? 0 : static_cast<int>(F[0].rows()); }
  int dU() const { return F.empty() ? 0 : static_cast<int>(F[0].cols()) - dX(); }

  std::vector<Eigen::MatrixXd> F;    // T × (dX × (dX + dU))
  std::vector<Eigen::VectorXd> f;    // T × dX
  std::vector<Eigen::MatrixXd> cov;  // T × (dX × dX)
  Eigen::VectorXd x0_mean;           // dX
  Eigen::MatrixXd x0_cov;            // dX × dX
};

/// A quadratic cost in y = [x; u] per step: ℓ_t(y) ≈ cc_t + cv_tᵀ y + ½ yᵀ Cm_t y
/// (reference `Algorithm._eval_cost`: the sample-averaged expansion re-expressed around the
/// origin).
struct QuadraticCost {
  QuadraticCost() = default;
  QuadraticCost(int T, int dX, int dU);

  int T() const { return static_cast<int>(cc.size()); }

  std::vector<double> cc;           // T
  std::vector<Eigen::VectorXd> cv;  // T × (dX + dU)
  std::vector<Eigen::MatrixXd> Cm;  // T × ((dX + dU) × (dX + dU)), symmetric
};

/// N sampled trajectories of T steps. X[n] is T × dX (row t = x_t), U[n] is T × dU (row t = u_t,
/// the action the policy commanded, before the plant's clamp).
struct TrajectorySamples {
  TrajectorySamples() = default;
  TrajectorySamples(int N, int T, int dX, int dU)
      : X(N, Eigen::MatrixXd::Zero(T, dX)), U(N, Eigen::MatrixXd::Zero(T, dU)) {}

  int N() const { return static_cast<int>(X.size()); }
  int T() const { return X.empty() ? 0 : static_cast<int>(X[0].rows()); }
  int dX() const { return X.empty() ? 0 : static_cast<int>(X[0].cols()); }
  int dU() const { return U.empty() ? 0 : static_cast<int>(U[0].cols()); }

  std::vector<Eigen::MatrixXd> X;
  std::vector<Eigen::MatrixXd> U;
};

}  // namespace gps::traj
