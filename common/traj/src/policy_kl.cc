#include "gps/traj/policy_kl.h"

#include <algorithm>

#include "dense_helpers.h"
#include "gps/base/check.h"

namespace gps::traj {

using internal::QuadraticForm;
using internal::SymmetrizeInPlace;
using internal::TraceOfSymmetricProduct;

namespace {

void DemandSameShape(const LinearGaussianPolicy& a, const LinearGaussianPolicy& b) {
  GPS_DEMAND(a.T() == b.T() && a.dX() == b.dX() && a.dU() == b.dU());
}

// E_{y~N(μ,Σ)}[−log p(u|x)] up to the constant ½ dU log 2π, for p = N(Kx + k, C) with precision P:
// ½[tr(P S) + mᵀ P m + log|C|], where u − Kx − k has mean m = μ_u − K μ_x − k and covariance
// S = Σ_uu − K Σ_xu − Σ_ux Kᵀ + K Σ_xx Kᵀ. Residual form: no large quadratic forms cancel.
double ExpectedNegLogDensity(const Eigen::MatrixXd& K, const Eigen::VectorXd& k,
                             const Eigen::MatrixXd& P, double log_det_cov,
                             const Eigen::VectorXd& mu, const Eigen::MatrixXd& sigma,
                             GaussianScratch* scratch) {
  const Eigen::Index dX = K.cols(), dU = K.rows();
  Eigen::VectorXd& m = scratch->u_vec;
  m = mu.tail(dU) - k;
  m.noalias() -= K * mu.head(dX);
  Eigen::MatrixXd& K_sigma_xx = scratch->u_by_x_a;
  K_sigma_xx.noalias() = K * sigma.topLeftCorner(dX, dX);
  Eigen::MatrixXd& K_sigma_xu = scratch->u_by_u_a;
  K_sigma_xu.noalias() = K * sigma.topRightCorner(dX, dU);
  Eigen::MatrixXd& S = scratch->u_by_u_b;
  S = sigma.bottomRightCorner(dU, dU) - K_sigma_xu - K_sigma_xu.transpose();
  S.noalias() += K_sigma_xx * K.transpose();
  return 0.5 * (TraceOfSymmetricProduct(P, S) + QuadraticForm(P, m) + log_det_cov);
}

void StorePerStep(Eigen::VectorXd* per_step, int t, double value) {
  if (per_step != nullptr) (*per_step)(t) = value;
}

}  // namespace

PolicyPrecision::PolicyPrecision(int T, int dU)
    : precision(T, Eigen::MatrixXd::Identity(dU, dU)), log_det_cov(T, 0.0) {
  GPS_DEMAND(T > 0 && dU > 0);
}

int ComputePolicyPrecision(const LinearGaussianPolicy& policy, PolicyPrecision* out,
                           GaussianScratch* scratch) {
  GPS_DEMAND(out != nullptr && out->T() == policy.T());
  GPS_DEMAND(scratch != nullptr && scratch->u_vec.size() == policy.dU());
  for (int t = 0; t < policy.T(); ++t) {
    scratch->u_llt.compute(policy.cov[t]);
    if (scratch->u_llt.info() != Eigen::Success) return t;
    out->precision[t].setIdentity();
    scratch->u_llt.solveInPlace(out->precision[t]);
    SymmetrizeInPlace(out->precision[t]);
    out->log_det_cov[t] = 2.0 * scratch->u_llt.matrixLLT().diagonal().array().log().sum();
  }
  return -1;
}

double PolicyKlDivergence(const LinearGaussianPolicy& new_policy,
                          const PolicyPrecision& new_precision,
                          const LinearGaussianPolicy& prev_policy,
                          const PolicyPrecision& prev_precision,
                          const StateActionMarginals& marginals, GaussianScratch* scratch,
                          Eigen::VectorXd* per_step) {
  DemandSameShape(new_policy, prev_policy);
  const int T = new_policy.T();
  GPS_DEMAND(marginals.T() == T && new_precision.T() == T && prev_precision.T() == T);
  GPS_DEMAND(per_step == nullptr || per_step->size() == T);
  double total = 0.0;
  for (int t = 0; t < T; ++t) {
    // KL_t = E[−log p_prev] − E[−log p_new] under the given marginals (reference `traj_distr_kl`).
    const double neg_log_prev = ExpectedNegLogDensity(
        prev_policy.K[t], prev_policy.k[t], prev_precision.precision[t],
        prev_precision.log_det_cov[t], marginals.mean[t], marginals.cov[t], scratch);
    const double neg_log_new = ExpectedNegLogDensity(
        new_policy.K[t], new_policy.k[t], new_precision.precision[t], new_precision.log_det_cov[t],
        marginals.mean[t], marginals.cov[t], scratch);
    const double kl_t = std::max(0.0, neg_log_prev - neg_log_new);
    StorePerStep(per_step, t, kl_t);
    total += kl_t;
  }
  return total;
}

double PolicyKlDivergenceConditional(const LinearGaussianPolicy& new_policy,
                                     const PolicyPrecision& new_precision,
                                     const LinearGaussianPolicy& prev_policy,
                                     const PolicyPrecision& prev_precision,
                                     const StateActionMarginals& prev_marginals,
                                     GaussianScratch* scratch, Eigen::VectorXd* per_step) {
  DemandSameShape(new_policy, prev_policy);
  const int T = new_policy.T(), dX = new_policy.dX(), dU = new_policy.dU();
  GPS_DEMAND(prev_marginals.T() == T && new_precision.T() == T && prev_precision.T() == T);
  GPS_DEMAND(per_step == nullptr || per_step->size() == T);
  double total = 0.0;
  for (int t = 0; t < T; ++t) {
    const Eigen::MatrixXd& P_prev = prev_precision.precision[t];
    const Eigen::VectorXd& mu = prev_marginals.mean[t];
    const Eigen::MatrixXd& sigma = prev_marginals.cov[t];
    Eigen::MatrixXd& delta_K = scratch->u_by_x_a;
    delta_K = new_policy.K[t] - prev_policy.K[t];
    Eigen::VectorXd& delta_mean = scratch->u_vec;  // mean difference ΔK μ_x + Δk
    delta_mean = new_policy.k[t] - prev_policy.k[t];
    delta_mean.noalias() += delta_K * mu.head(dX);
    Eigen::MatrixXd& delta_K_sigma = scratch->u_by_x_b;
    delta_K_sigma.noalias() = delta_K * sigma.topLeftCorner(dX, dX);
    Eigen::MatrixXd& S = scratch->u_by_u_a;  // C_new + ΔK Σ_xx ΔKᵀ
    S = new_policy.cov[t];
    S.noalias() += delta_K_sigma * delta_K.transpose();
    const double kl_t = std::max(
        0.0, 0.5 * (prev_precision.log_det_cov[t] - new_precision.log_det_cov[t] - dU +
                    TraceOfSymmetricProduct(P_prev, S) + QuadraticForm(P_prev, delta_mean)));
    StorePerStep(per_step, t, kl_t);
    total += kl_t;
  }
  return total;
}

namespace {

PolicyPrecision PrecisionOrDie(const LinearGaussianPolicy& policy, GaussianScratch* scratch) {
  PolicyPrecision precision(policy.T(), policy.dU());
  GPS_DEMAND(ComputePolicyPrecision(policy, &precision, scratch) < 0);
  return precision;
}

}  // namespace

double PolicyKlDivergence(const LinearGaussianPolicy& new_policy,
                          const LinearGaussianPolicy& prev_policy,
                          const StateActionMarginals& marginals) {
  GaussianScratch scratch(new_policy.dX(), new_policy.dU());
  return PolicyKlDivergence(new_policy, PrecisionOrDie(new_policy, &scratch), prev_policy,
                            PrecisionOrDie(prev_policy, &scratch), marginals, &scratch);
}

double PolicyKlDivergenceConditional(const LinearGaussianPolicy& new_policy,
                                     const LinearGaussianPolicy& prev_policy,
                                     const StateActionMarginals& prev_marginals) {
  GaussianScratch scratch(new_policy.dX(), new_policy.dU());
  return PolicyKlDivergenceConditional(new_policy, PrecisionOrDie(new_policy, &scratch),
                                       prev_policy, PrecisionOrDie(prev_policy, &scratch),
                                       prev_marginals, &scratch);
}

}  // namespace gps::traj
