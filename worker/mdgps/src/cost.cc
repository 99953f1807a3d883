#include "gps/mdgps/cost.h"

#include "gps/base/check.h"

namespace gps::mdgps {

namespace {
constexpr double kAxisWeight = 1.0 / 3.0;  // paper III.A: mean over the three axes
}  // namespace

PositionCost::PositionCost(const Eigen::MatrixXd& reference_positions, int dX, int dU)
    : reference_(reference_positions), dX_(dX), dU_(dU) {
  GPS_DEMAND(reference_.rows() >= 1 && reference_.cols() == 3);
  GPS_DEMAND(dX >= 3 && dU >= 1);
}

PositionCost PositionCost::ToTarget(int T, int dX, int dU, const Eigen::Vector3d& target) {
  GPS_DEMAND(T >= 1);
  Eigen::MatrixXd reference(T, 3);
  reference.rowwise() = target.transpose();
  return PositionCost(reference, dX, dU);
}

PositionCost PositionCost::ToDemonstration(const Eigen::MatrixXd& nominal_states, int dU) {
  GPS_DEMAND(nominal_states.cols() >= 3);
  return PositionCost(nominal_states.leftCols(3), static_cast<int>(nominal_states.cols()), dU);
}

double PositionCost::Evaluate(int t, const Eigen::Ref<const Eigen::VectorXd>& x) const {
  GPS_DEMAND(t >= 0 && t < T() && x.size() == dX_);
  return kAxisWeight * (x.head<3>() - reference_.row(t).transpose()).squaredNorm();
}

CostDerivatives PositionCost::MakeDerivatives() const {
  CostDerivatives d;
  d.lx = Eigen::VectorXd::Zero(dX_);
  d.lu = Eigen::VectorXd::Zero(dU_);
  d.lxx = Eigen::MatrixXd::Zero(dX_, dX_);
  d.luu = Eigen::MatrixXd::Zero(dU_, dU_);
  d.lux = Eigen::MatrixXd::Zero(dU_, dX_);
  return d;
}

void PositionCost::Derivatives(int t, const Eigen::Ref<const Eigen::VectorXd>& x,
                               const Eigen::Ref<const Eigen::VectorXd>& u,
                               CostDerivatives* out) const {
  GPS_DEMAND(t >= 0 && t < T() && x.size() == dX_ && u.size() == dU_);
  GPS_DEMAND(out != nullptr && out->lx.size() == dX_ && out->lxx.rows() == dX_);
  const Eigen::Vector3d error = x.head<3>() - reference_.row(t).transpose();
  out->l = kAxisWeight * error.squaredNorm();
  out->lx.setZero();
  out->lx.head<3>() = 2.0 * kAxisWeight * error;
  out->lxx.setZero();
  out->lxx.topLeftCorner<3, 3>().diagonal().setConstant(2.0 * kAxisWeight);
  // The cost does not depend on the action.
  out->lu.setZero();
  out->luu.setZero();
  out->lux.setZero();
}

void ExpandCost(const PositionCost& cost, const traj::TrajectorySamples& samples,
                traj::QuadraticCost* out, Eigen::MatrixXd* per_step_cost) {
  const int N = samples.N();
  const int T = cost.T();
  const int dX = cost.dX();
  const int dU = cost.dU();
  const int dXU = dX + dU;
  GPS_DEMAND(N >= 1 && samples.T() == T && samples.dX() == dX && samples.dU() == dU);
  GPS_DEMAND(out != nullptr);
  if (out->T() != T || out->cv[0].size() != dXU) *out = traj::QuadraticCost(T, dX, dU);
  if (per_step_cost != nullptr) per_step_cost->resize(N, T);

  CostDerivatives d = cost.MakeDerivatives();
  Eigen::VectorXd y(dXU), g(dXU), Hy(dXU);
  Eigen::MatrixXd H(dXU, dXU);
  const double inv_N = 1.0 / N;
  for (int t = 0; t < T; ++t) {
    double cc = 0.0;
    Eigen::VectorXd& cv = out->cv[t];
    Eigen::MatrixXd& Cm = out->Cm[t];
    cv.setZero();
    Cm.setZero();
    for (int n = 0; n < N; ++n) {
      y.head(dX) = samples.X[n].row(t).transpose();
      y.tail(dU) = samples.U[n].row(t).transpose();
      cost.Derivatives(t, y.head(dX), y.tail(dU), &d);
      if (per_step_cost != nullptr) (*per_step_cost)(n, t) = d.l;
      g.head(dX) = d.lx;
      g.tail(dU) = d.lu;
      H.topLeftCorner(dX, dX) = d.lxx;
      H.topRightCorner(dX, dU) = d.lux.transpose();
      H.bottomLeftCorner(dU, dX) = d.lux;
      H.bottomRightCorner(dU, dU) = d.luu;
      Hy.noalias() = H * y;
      // reference `Algorithm._eval_cost`: the Taylor polynomial around ŷ, written as a polynomial
      // in y.
      cc += d.l - y.dot(g) + 0.5 * y.dot(Hy);
      cv += g - Hy;
      Cm += H;
    }
    out->cc[t] = cc * inv_N;
    cv *= inv_N;
    Cm *= inv_N;
  }
}

}  // namespace gps::mdgps
