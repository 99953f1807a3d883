#pragma once

// KL divergence between two TVLG policies p_new(u|x) and p_prev(u|x) under given state–action
// marginals, in the two forms of the reference (`traj_distr_kl`, `traj_distr_kl_alt`). Both are
// sums over t of per-step values clipped at 0 (the reference does the same), in nats.
//
// Default form (reference traj_distr_kl), evaluated under the NEW policy's marginals N(μ_t, Σ_t):
//   KL_t = E_{(x,u)~N(μ_t,Σ_t)}[log p_new(u|x) − log p_prev(u|x)].
// With marginals that come from p_new this equals the trajectory KL(p_new(τ) ‖ p_prev(τ)) under
// shared dynamics and initial state — the constraint of the C-step (thesis eq. 9).
// Alternative form (reference traj_distr_kl_alt), evaluated under the PREVIOUS policy's state
// marginals N(μ_x,t, Σ_xx,t): the closed-form expected conditional KL
//   KL_t = E_{x~N(μ_x,Σ_xx)}[KL(p_new(·|x) ‖ p_prev(·|x))]
//        = ½[log|C_prev| − log|C_new| − dU + tr(C_prev⁻¹ C_new)
//            + (ΔK μ_x + Δk)ᵀ C_prev⁻¹ (ΔK μ_x + Δk) + tr(ΔKᵀ C_prev⁻¹ ΔK Σ_xx)],  ΔK = K_new −
//            K_prev.
// The two agree when both are given the same marginals of p_new.

#include <Eigen/Core>
#include <vector>

#include "gps/traj/linear_gaussian.h"
#include "gps/traj/marginals.h"

namespace gps::traj {

/// Per-step precision C_t⁻¹ and log-determinant log|C_t| of a TVLG policy's covariances.
struct PolicyPrecision {
  PolicyPrecision() = default;
  PolicyPrecision(int T, int dU);

  int T() const { return static_cast<int>(precision.size()); }

  std::vector<Eigen::MatrixXd> precision;  // T × (dU × dU), symmetric PD
  std::vector<double> log_det_cov;         // T
};

/// Fills `out` from the Cholesky factor of every policy.cov[t]. Returns −1 on success, or the first
/// step whose covariance is not numerically positive definite (then `out` is partly written).
/// Does not allocate. REQUIRES: `out` sized (policy.T(), policy.dU()); `scratch` sized for the
/// policy.
int ComputePolicyPrecision(const LinearGaussianPolicy& policy, PolicyPrecision* out,
                           GaussianScratch* scratch);

/// Default-form KL (see file comment) of `new_policy` against `prev_policy` under `marginals`
/// (normally those of `new_policy`). Returns Σ_t KL_t; if `per_step` is non-null (size T) it
/// receives the clipped per-step values. Does not allocate.
double PolicyKlDivergence(const LinearGaussianPolicy& new_policy,
                          const PolicyPrecision& new_precision,
                          const LinearGaussianPolicy& prev_policy,
                          const PolicyPrecision& prev_precision,
                          const StateActionMarginals& marginals, GaussianScratch* scratch,
                          Eigen::VectorXd* per_step = nullptr);

/// Alternative closed-form conditional KL (see file comment) under the state blocks of
/// `prev_marginals` (normally those of `prev_policy`). Only log|C_new| of the new policy is needed.
/// Returns Σ_t KL_t; optional clipped per-step values as above. Does not allocate.
double PolicyKlDivergenceConditional(const LinearGaussianPolicy& new_policy,
                                     const PolicyPrecision& new_precision,
                                     const LinearGaussianPolicy& prev_policy,
                                     const PolicyPrecision& prev_precision,
                                     const StateActionMarginals& prev_marginals,
                                     GaussianScratch* scratch, Eigen::VectorXd* per_step = nullptr);

/// Convenience forms that factor both covariances themselves (allocate). REQUIRES: SPD covariances.
double PolicyKlDivergence(const LinearGaussianPolicy& new_policy,
                          const LinearGaussianPolicy& prev_policy,
                          const StateActionMarginals& marginals);
double PolicyKlDivergenceConditional(const LinearGaussianPolicy& new_policy,
                                     const LinearGaussianPolicy& prev_policy,
                                     const StateActionMarginals& prev_marginals);

}  // namespace gps::traj
