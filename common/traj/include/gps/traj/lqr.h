#pragma once

// Maximum-entropy LQR backward pass for a quadratic cost in y = [x; u] under TVLG dynamics
// (thesis paper eqs. 7–8 and 11, eqs. 5.12–5.15; reference `TrajOptLQRPython.backward`). With
//   Q_t = H_t + F_tᵀ V_{t+1} F_t,   q_t = h_t + F_tᵀ (V_{t+1} f_t + v_{t+1})   (V_T = 0, v_T = 0),
// the controller is K_t = −Q_uu⁻¹ Q_ux, k_t = −Q_uu⁻¹ q_u, C_t = Q_uu⁻¹, and the value function is
// V_t = Q_xx + Q_xu K_t, v_t = q_x + Q_xu k_t. With H_t = ∇²ℓ_t, h_t the cost gradient at y = 0
// (QuadraticCost's Cm, cv) this is the textbook finite-horizon LQR; the C-step calls it with the
// surrogate cost of thesis eq. 10.

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <vector>

#include "gps/traj/linear_gaussian.h"

namespace gps::traj {

/// Per-step storage of the backward pass, sized once for (T, dX, dU). After a successful pass,
/// V_xx[t], V_x[t], Q_uu[t] and Q_uu_llt[t] describe step t. One workspace per thread.
struct LqrWorkspace {
  LqrWorkspace() = default;
  LqrWorkspace(int T, int dX, int dU);

  int T() const { return static_cast<int>(V_xx.size()); }

  std::vector<Eigen::MatrixXd> V_xx;                  // T × (dX × dX), symmetric
  std::vector<Eigen::VectorXd> V_x;                   // T × dX
  std::vector<Eigen::MatrixXd> Q_uu;                  // T × (dU × dU), symmetric
  std::vector<Eigen::LLT<Eigen::MatrixXd>> Q_uu_llt;  // T Cholesky factors of Q_uu

  // Scratch for one step.
  Eigen::MatrixXd Q;      // (dX + dU)²
  Eigen::VectorXd q;      // dX + dU
  Eigen::MatrixXd Ft_V;   // (dX + dU) × dX
  Eigen::VectorXd V_f_v;  // dX
};

/// Outcome of one backward sweep: success, or the step whose Q_uu was not positive definite (the
/// sweep stops there; later steps t' > failed_step are valid, earlier ones are not written).
struct LqrBackwardResult {
  bool success = false;
  int failed_step = -1;
};

/// One backward sweep for cost Hessians `cost_hessian[t]` ((dX+dU)², symmetric) and gradients
/// `cost_gradient[t]` (dX+dU) of ℓ_t(y) = ½ yᵀ H_t y + h_tᵀ y + const. Writes K, k and cov of
/// `policy` (pre-sized). The covariance is C_t = sym(Q_uu⁻¹) + jitter·(tr C_t / dU)·I with
/// jitter = `relative_cov_jitter` (≥ 0), so that the Cholesky factor of C_t that samplers and the
/// KL take exists even when rounding leaves Q_uu⁻¹ barely indefinite (reference issue #116). Does
/// not allocate. REQUIRES: all shapes consistent; finite inputs (NaN is not detected here).
LqrBackwardResult LqrBackwardPass(const LinearGaussianDynamics& dynamics,
                                  const std::vector<Eigen::MatrixXd>& cost_hessian,
                                  const std::vector<Eigen::VectorXd>& cost_gradient,
                                  double relative_cov_jitter, LqrWorkspace* workspace,
                                  LinearGaussianPolicy* policy);

/// Plain LQR for a QuadraticCost (H_t = Cm_t, h_t = cv_t), e.g. to initialise a controller.
LqrBackwardResult LqrBackwardPass(const LinearGaussianDynamics& dynamics, const QuadraticCost& cost,
                                  double relative_cov_jitter, LqrWorkspace* workspace,
                                  LinearGaussianPolicy* policy);

}  // namespace gps::traj
