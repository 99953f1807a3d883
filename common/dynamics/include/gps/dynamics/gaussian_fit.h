#pragma once

// The per-time-step Gaussian fit shared by the dynamics fit and the policy linearisation
// (thesis eq. 5.2 covariance; reference `gauss_fit_joint_prior`, `PolicyPriorGMM.fit`): a MAP joint
// Gaussian of a few points under a normal-inverse-Wishart prior, then conditioning on the leading
// block.

#include <Eigen/Cholesky>
#include <Eigen/Core>

#include "gps/dynamics/gmm.h"

namespace gps::dynamics {

/// Makes `A` (square, symmetric) positive definite: factorises it into `llt`; if that fails, adds
/// jitter·I, jitter = 1e-12·max(1, mean |A_ii|), ×10 per retry, until it factorises.
/// Returns the number of retries (0 when A was already SPD). REQUIRES: A finite.
int MakePositiveDefinite(Eigen::MatrixXd* A, Eigen::LLT<Eigen::MatrixXd>* llt);

/// Scratch space for FitJointGaussian and ConditionGaussian; sized once for (D, dA).
struct GaussianFitWorkspace {
  GaussianFitWorkspace() = default;
  GaussianFitWorkspace(int D, int dA);

  Eigen::MatrixXd centered;           // D × N (resized when N changes)
  Eigen::VectorXd diff;               // D
  Eigen::MatrixXd cov_aa;             // dA × dA, Σ_aa (repaired copy)
  Eigen::MatrixXd gain_t;             // dA × dB, Σ_aa⁻¹ Σ_ab
  Eigen::LLT<Eigen::MatrixXd> llt_a;  // dA
  Eigen::LLT<Eigen::MatrixXd> llt_b;  // dB
};

/// MAP joint Gaussian of the columns of `points` (D × N, N ≥ 1), sample weights 1/N:
///   mean = ȳ (the empirical mean; the prior mean enters only the covariance, reference
///   `gauss_fit_joint_prior`),
///   cov  = [N·S + Φ + (N m/(N + m)) (ȳ − μ0)(ȳ − μ0)ᵀ] / (N + n0)   (thesis eq. 5.2),
/// S the biased empirical covariance. With prior == nullptr: cov = S (plain maximum likelihood).
/// [out] mean (D), cov (D × D, exactly symmetric). REQUIRES: N + n0 > 0.
void FitJointGaussian(const Eigen::Ref<const Eigen::MatrixXd>& points, const NiwPrior* prior,
                      GaussianFitWorkspace* ws, Eigen::Ref<Eigen::VectorXd> mean,
                      Eigen::Ref<Eigen::MatrixXd> cov);

/// Conditions N(mean, cov) on its first dA coordinates a, giving b | a ~ N(G a + g, Σ_b|a):
///   G = (Σ_aa⁻¹ Σ_ab)ᵀ (Cholesky solves, no inverse), g = mean_b − G mean_a,
///   Σ_b|a = sym(Σ_bb − G Σ_ab).
/// Σ_aa is repaired by MakePositiveDefinite if it does not factorise; Σ_b|a (a Schur complement,
/// PSD in exact arithmetic) is made SPD the same way unless `make_cond_cov_spd` is false (for a
/// caller that adds an SPD term first). [out] G (dB × dA), g (dB), cond_cov (dB × dB, symmetric).
/// Returns the number of jitter retries.
int ConditionGaussian(const Eigen::Ref<const Eigen::VectorXd>& mean,
                      const Eigen::Ref<const Eigen::MatrixXd>& cov, int dA,
                      GaussianFitWorkspace* ws, Eigen::Ref<Eigen::MatrixXd> G,
                      Eigen::Ref<Eigen::VectorXd> g, Eigen::MatrixXd* cond_cov,
                      bool make_cond_cov_spd = true);

}  // namespace gps::dynamics
