#include "gps/traj/marginals.h"

#include "dense_helpers.h"
#include "gps/base/check.h"

namespace gps::traj {

using internal::QuadraticForm;
using internal::SymmetrizeInPlace;
using internal::TraceOfSymmetricProduct;

GaussianScratch::GaussianScratch(int dX, int dU)
    : x_by_xu(dX, dX + dU),
      u_by_x_a(dU, dX),
      u_by_x_b(dU, dX),
      u_by_u_a(dU, dU),
      u_by_u_b(dU, dU),
      u_vec(dU),
      u_llt(dU) {
  GPS_DEMAND(dX > 0 && dU > 0);
}

StateActionMarginals::StateActionMarginals(int T, int dX, int dU)
    : mean(T, Eigen::VectorXd::Zero(dX + dU)), cov(T, Eigen::MatrixXd::Zero(dX + dU, dX + dU)) {
  GPS_DEMAND(T > 0 && dX > 0 && dU > 0);
}

void PropagateMarginals(const LinearGaussianPolicy& policy, const LinearGaussianDynamics& dynamics,
                        StateActionMarginals* marginals, GaussianScratch* scratch) {
  const int T = policy.T(), dX = policy.dX(), dU = policy.dU();
  GPS_DEMAND(dynamics.T() == T && dynamics.dX() == dX && dynamics.dU() == dU);
  GPS_DEMAND(marginals != nullptr && marginals->T() == T && marginals->mean[0].size() == dX + dU);
  GPS_DEMAND(scratch != nullptr && scratch->x_by_xu.rows() == dX &&
             scratch->x_by_xu.cols() == dX + dU);

  marginals->mean[0].head(dX) = dynamics.x0_mean;
  marginals->cov[0].topLeftCorner(dX, dX) = dynamics.x0_cov;
  SymmetrizeInPlace(marginals->cov[0].topLeftCorner(dX, dX));
  for (int t = 0; t < T; ++t) {
    Eigen::VectorXd& mu = marginals->mean[t];
    Eigen::MatrixXd& sigma = marginals->cov[t];
    const Eigen::MatrixXd& K = policy.K[t];
    // Action block given the state block already in place.
    mu.tail(dU).noalias() = K * mu.head(dX);
    mu.tail(dU) += policy.k[t];
    sigma.topRightCorner(dX, dU).noalias() = sigma.topLeftCorner(dX, dX) * K.transpose();
    sigma.bottomLeftCorner(dU, dX) = sigma.topRightCorner(dX, dU).transpose();
    sigma.bottomRightCorner(dU, dU).noalias() = K * sigma.topRightCorner(dX, dU);
    sigma.bottomRightCorner(dU, dU) += policy.cov[t];
    SymmetrizeInPlace(sigma.bottomRightCorner(dU, dU));
    if (t + 1 == T) break;
    // Next state block through the dynamics.
    const Eigen::MatrixXd& F = dynamics.F[t];
    Eigen::MatrixXd& next_sigma = marginals->cov[t + 1];
    scratch->x_by_xu.noalias() = F * sigma;
    next_sigma.topLeftCorner(dX, dX).noalias() = scratch->x_by_xu * F.transpose();
    next_sigma.topLeftCorner(dX, dX) += dynamics.cov[t];
    SymmetrizeInPlace(next_sigma.topLeftCorner(dX, dX));
    marginals->mean[t + 1].head(dX).noalias() = F * mu;
    marginals->mean[t + 1].head(dX) += dynamics.f[t];
  }
}

StateActionMarginals PropagateMarginals(const LinearGaussianPolicy& policy,
                                        const LinearGaussianDynamics& dynamics) {
  StateActionMarginals marginals(policy.T(), policy.dX(), policy.dU());
  GaussianScratch scratch(policy.dX(), policy.dU());
  PropagateMarginals(policy, dynamics, &marginals, &scratch);
  return marginals;
}

double ExpectedStepCost(const StateActionMarginals& marginals, const QuadraticCost& cost, int t) {
  GPS_DEMAND(t >= 0 && t < marginals.T() && cost.T() == marginals.T());
  const Eigen::VectorXd& mu = marginals.mean[t];
  const Eigen::MatrixXd& Cm = cost.Cm[t];
  GPS_DEMAND(Cm.rows() == mu.size() && cost.cv[t].size() == mu.size());
  return cost.cc[t] + 0.5 * TraceOfSymmetricProduct(marginals.cov[t], Cm) +
         0.5 * QuadraticForm(Cm, mu) + mu.dot(cost.cv[t]);
}

double ExpectedCost(const StateActionMarginals& marginals, const QuadraticCost& cost) {
  double total = 0.0;
  for (int t = 0; t < marginals.T(); ++t) total += ExpectedStepCost(marginals, cost, t);
  return total;
}

double EstimateCost(const LinearGaussianPolicy& policy, const LinearGaussianDynamics& dynamics,
                    const QuadraticCost& cost) {
  return ExpectedCost(PropagateMarginals(policy, dynamics), cost);
}

}  // namespace gps::traj
