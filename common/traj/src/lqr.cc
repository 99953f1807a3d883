#include "gps/traj/lqr.h"

#include "dense_helpers.h"
#include "gps/base/check.h"

namespace gps::traj {

using internal::SymmetrizeInPlace;

LqrWorkspace::LqrWorkspace(int T, int dX, int dU)
    : V_xx(T, Eigen::MatrixXd::Zero(dX, dX)),
      V_x(T, Eigen::VectorXd::Zero(dX)),
      Q_uu(T, Eigen::MatrixXd::Zero(dU, dU)),
      Q_uu_llt(T, Eigen::LLT<Eigen::MatrixXd>(dU)),
      Q(dX + dU, dX + dU),
      q(dX + dU),
      Ft_V(dX + dU, dX),
      V_f_v(dX) {
  GPS_DEMAND(T > 0 && dX > 0 && dU > 0);
}

namespace {

// Q_t, q_t of step t into the workspace scratch (thesis eq. 7), symmetrised.
void ComputeQTerms(const LinearGaussianDynamics& dynamics, const Eigen::MatrixXd& H,
                   const Eigen::VectorXd& h, int t, LqrWorkspace* ws) {
  ws->Q = H;
  ws->q = h;
  if (t + 1 < dynamics.T()) {
    const Eigen::MatrixXd& F = dynamics.F[t];
    ws->Ft_V.noalias() = F.transpose() * ws->V_xx[t + 1];
    ws->Q.noalias() += ws->Ft_V * F;
    ws->V_f_v = ws->V_x[t + 1];
    ws->V_f_v.noalias() += ws->V_xx[t + 1] * dynamics.f[t];
    ws->q.noalias() += F.transpose() * ws->V_f_v;
  }
  SymmetrizeInPlace(ws->Q);
}

// K_t, k_t, C_t from the factored Q_uu (thesis eqs. 8 and 11; eq. 11 prints C = −Q_uu⁻¹, a sign
// typo: the maximum-entropy controller has covariance +Q_uu⁻¹, reference
// `TrajOptLQRPython.backward`).
void ComputeGains(int t, int dX, int dU, double relative_cov_jitter, LqrWorkspace* ws,
                  LinearGaussianPolicy* policy) {
  const Eigen::LLT<Eigen::MatrixXd>& llt = ws->Q_uu_llt[t];
  Eigen::MatrixXd& K = policy->K[t];
  K = ws->Q.bottomLeftCorner(dU, dX);
  llt.solveInPlace(K);
  K *= -1.0;
  Eigen::VectorXd& k = policy->k[t];
  k = ws->q.tail(dU);
  llt.solveInPlace(k);
  k *= -1.0;
  Eigen::MatrixXd& C = policy->cov[t];
  C.setIdentity();
  llt.solveInPlace(C);
  SymmetrizeInPlace(C);
  C.diagonal().array() += relative_cov_jitter * C.trace() / dU;
}

// V_t = Q_xx + Q_xu K_t, v_t = q_x + Q_xu k_t (thesis eq. 7), symmetrised through the workspace.
void UpdateValue(int t, int dX, int dU, const LinearGaussianPolicy& policy, LqrWorkspace* ws) {
  Eigen::MatrixXd& V = ws->V_xx[t];
  V = ws->Q.topLeftCorner(dX, dX);
  V.noalias() += ws->Q.topRightCorner(dX, dU) * policy.K[t];
  SymmetrizeInPlace(V);
  Eigen::VectorXd& v = ws->V_x[t];
  v = ws->q.head(dX);
  v.noalias() += ws->Q.topRightCorner(dX, dU) * policy.k[t];
}

}  // namespace

LqrBackwardResult LqrBackwardPass(const LinearGaussianDynamics& dynamics,
                                  const std::vector<Eigen::MatrixXd>& cost_hessian,
                                  const std::vector<Eigen::VectorXd>& cost_gradient,
                                  double relative_cov_jitter, LqrWorkspace* workspace,
                                  LinearGaussianPolicy* policy) {
  const int T = dynamics.T(), dX = dynamics.dX(), dU = dynamics.dU();
  GPS_DEMAND(workspace != nullptr && workspace->T() == T && workspace->q.size() == dX + dU);
  GPS_DEMAND(policy != nullptr && policy->T() == T && policy->dX() == dX && policy->dU() == dU);
  GPS_DEMAND(static_cast<int>(cost_hessian.size()) == T &&
             static_cast<int>(cost_gradient.size()) == T);
  GPS_DEMAND(relative_cov_jitter >= 0.0);
  for (int t = T - 1; t >= 0; --t) {
    GPS_DEMAND(cost_hessian[t].rows() == dX + dU && cost_gradient[t].size() == dX + dU);
    ComputeQTerms(dynamics, cost_hessian[t], cost_gradient[t], t, workspace);
    workspace->Q_uu[t] = workspace->Q.bottomRightCorner(dU, dU);
    workspace->Q_uu_llt[t].compute(workspace->Q_uu[t]);
    if (workspace->Q_uu_llt[t].info() != Eigen::Success) return {false, t};
    ComputeGains(t, dX, dU, relative_cov_jitter, workspace, policy);
    UpdateValue(t, dX, dU, *policy, workspace);
  }
  return {true, -1};
}

LqrBackwardResult LqrBackwardPass(const LinearGaussianDynamics& dynamics, const QuadraticCost& cost,
                                  double relative_cov_jitter, LqrWorkspace* workspace,
                                  LinearGaussianPolicy* policy) {
  return LqrBackwardPass(dynamics, cost.Cm, cost.cv, relative_cov_jitter, workspace, policy);
}

}  // namespace gps::traj
