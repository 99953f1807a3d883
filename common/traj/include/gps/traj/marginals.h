#pragma once

// Gaussian state–action marginals of a TVLG policy under TVLG dynamics, and expected quadratic cost
// (thesis paper eq. 16 / eq. 5.19; reference `TrajOptLQRPython.forward`, `.estimate_cost`).
//
// Everything here is exact for linear-Gaussian models: p(x_0) = N(x0_mean, x0_cov),
// p(u_t|x_t) = N(K_t x_t + k_t, C_t), p(x_{t+1}|x_t,u_t) = N(F_t [x_t; u_t] + f_t, Σ_t), so the
// joint of y_t = [x_t; u_t] is Gaussian at every t. The functions write into caller-owned
// containers and a GaussianScratch sized once, and do not allocate.

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <vector>

#include "gps/traj/linear_gaussian.h"

namespace gps::traj {

/// Scratch storage for the allocation-free TVLG computations of this library, sized once for (dX,
/// dU). Contents between calls are unspecified; one scratch per thread.
struct GaussianScratch {
  GaussianScratch() = default;
  GaussianScratch(int dX, int dU);

  Eigen::MatrixXd x_by_xu;            // dX × (dX + dU)
  Eigen::MatrixXd u_by_x_a;           // dU × dX
  Eigen::MatrixXd u_by_x_b;           // dU × dX
  Eigen::MatrixXd u_by_u_a;           // dU × dU
  Eigen::MatrixXd u_by_u_b;           // dU × dU
  Eigen::VectorXd u_vec;              // dU
  Eigen::LLT<Eigen::MatrixXd> u_llt;  // factor of a dU × dU matrix
};

/// The Gaussian marginal N(mean_t, cov_t) of y_t = [x_t; u_t] for t = 0..T−1.
struct StateActionMarginals {
  StateActionMarginals() = default;
  StateActionMarginals(int T, int dX, int dU);

  int T() const { return static_cast<int>(mean.size()); }

  std::vector<Eigen::VectorXd> mean;  // T × (dX + dU)
  std::vector<Eigen::MatrixXd> cov;   // T × ((dX + dU) × (dX + dU)), symmetric PSD
};

/// Forward propagation of the state–action marginals of `policy` through `dynamics` (reference
/// `TrajOptLQRPython.forward`; Levine & Abbeel 2014 app. B.3, cited by thesis sec. 5.3 for
/// eq. 5.19):
///   Σ_t = [[Σ_xx, Σ_xx K_tᵀ], [K_t Σ_xx, K_t Σ_xx K_tᵀ + C_t]],  μ_t = [μ_x; K_t μ_x + k_t],
///   Σ_{t+1,xx} = F_t Σ_t F_tᵀ + Σ^dyn_t,  μ_{t+1,x} = F_t μ_t + f_t.
/// Every covariance block is re-symmetrised. REQUIRES: matching T, dX, dU of all arguments;
/// `marginals` and `scratch` sized for them.
void PropagateMarginals(const LinearGaussianPolicy& policy, const LinearGaussianDynamics& dynamics,
                        StateActionMarginals* marginals, GaussianScratch* scratch);

/// Convenience form that sizes its own marginals and scratch (allocates; for callers off hot
/// paths).
StateActionMarginals PropagateMarginals(const LinearGaussianPolicy& policy,
                                        const LinearGaussianDynamics& dynamics);

/// E[ℓ_t(y_t)] for y_t ~ N(mean_t, cov_t) with the quadratic cost of step t:
///   cc_t + ½ tr(Σ_t Cm_t) + ½ μ_tᵀ Cm_t μ_t + μ_tᵀ cv_t   (reference `estimate_cost`).
double ExpectedStepCost(const StateActionMarginals& marginals, const QuadraticCost& cost, int t);

/// Σ_t E[ℓ_t] under the given marginals (thesis eq. 16, one of ℓ_m^k / ℓ_m^{k,π}).
double ExpectedCost(const StateActionMarginals& marginals, const QuadraticCost& cost);

/// Expected total cost of `policy` under `dynamics` and `cost` (reference estimate_cost): the
/// marginals of PropagateMarginals fed to ExpectedCost. Allocates its own marginals.
double EstimateCost(const LinearGaussianPolicy& policy, const LinearGaussianDynamics& dynamics,
                    const QuadraticCost& cost);

}  // namespace gps::traj
