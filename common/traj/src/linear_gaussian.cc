#include "gps/traj/linear_gaussian.h"

#include "gps/base/check.h"

namespace gps::traj {

LinearGaussianPolicy::LinearGaussianPolicy(int T, int dX, int dU, double initial_variance)
    : K(T, Eigen::MatrixXd::Zero(dU, dX)),
      k(T, Eigen::VectorXd::Zero(dU)),
      cov(T, initial_variance * Eigen::MatrixXd::Identity(dU, dU)) {
  GPS_DEMAND(T > 0 && dX > 0 && dU > 0);
}

LinearGaussianDynamics::LinearGaussianDynamics(int T, int dX, int dU)
    : F(T, Eigen::MatrixXd::Zero(dX, dX + dU)),
      f(T, Eigen::VectorXd::Zero(dX)),
      cov(T, Eigen::MatrixXd::Zero(dX, dX)),
      x0_mean(Eigen::VectorXd::Zero(dX)),
      x0_cov(Eigen::MatrixXd::Identity(dX, dX)) {
  GPS_DEMAND(T > 0 && dX > 0 && dU > 0);
}

QuadraticCost::QuadraticCost(int T, int dX, int dU)
    : cc(T, 0.0),
      cv(T, Eigen::VectorXd::Zero(dX + dU)),
      Cm(T, Eigen::MatrixXd::Zero(dX + dU, dX + dU)) {
  GPS_DEMAND(T > 0 && dX > 0 && dU > 0);
}

}  // namespace gps::traj
