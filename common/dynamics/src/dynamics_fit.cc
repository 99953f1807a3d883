#include "gps/dynamics/dynamics_fit.h"

#include <stdexcept>

#include "gps/base/check.h"

namespace gps::dynamics {

DynamicsPriorGmm::DynamicsPriorGmm(int dX, int dU, const GmmPriorOptions& options, RandomStream rng)
    : dX_(dX), dU_(dU), options_(options), gmm_(options.gmm, rng) {
  GPS_DEMAND(dX > 0 && dU > 0);
  std::string why;
  if (!options_.IsValid(&why)) throw std::invalid_argument("GmmPriorOptions: " + why);
}

EmSummary DynamicsPriorGmm::Update(const traj::TrajectorySamples& samples) {
  GPS_DEMAND(samples.N() >= 1 && samples.T() >= 2);
  GPS_DEMAND(samples.dX() == dX_ && samples.dU() == dU_);
  if (!X_.empty()) GPS_DEMAND(samples.T() == static_cast<int>(X_.front().rows()));
  for (int n = 0; n < samples.N(); ++n) {
    GPS_DEMAND(samples.U[n].rows() == samples.T());
    X_.push_back(samples.X[n]);
    U_.push_back(samples.U[n]);
  }
  // Keep exactly the newest max_trajectories (the reference keeps max_samples − 1,
  // `DynamicsPriorGMM.update`).
  const int excess = num_trajectories() - options_.max_trajectories;
  if (excess > 0) {
    X_.erase(X_.begin(), X_.begin() + excess);
    U_.erase(U_.begin(), U_.begin() + excess);
  }
  // Every transition of every buffered trajectory: [x_t; u_t; x_{t+1}], t = 0..T−2.
  const int T = static_cast<int>(X_.front().rows());
  const int steps = T - 1;
  points_.resize(2 * dX_ + dU_, num_trajectories() * steps);
  for (int i = 0; i < num_trajectories(); ++i) {
    for (int t = 0; t < steps; ++t) {
      auto column = points_.col(i * steps + t);
      column.head(dX_) = X_[i].row(t).transpose();
      column.segment(dX_, dU_) = U_[i].row(t).transpose();
      column.tail(dX_) = X_[i].row(t + 1).transpose();
    }
  }
  const int K = ClusterCount(static_cast<int>(points_.cols()), options_);
  return gmm_.Update(points_, K);
}

void DynamicsPriorGmm::Evaluate(const Eigen::Ref<const Eigen::MatrixXd>& points,
                                GmmInferenceWorkspace* ws, NiwPrior* prior) const {
  GPS_DEMAND(has_model() && points.rows() == 2 * dX_ + dU_);
  gmm_.Inference(points, ws, prior);
  ApplyStrength(options_.strength, prior);
}

void DynamicsPriorGmm::InitialStateMoments(Eigen::Ref<Eigen::VectorXd> mean,
                                           Eigen::Ref<Eigen::VectorXd> var) const {
  GPS_DEMAND(num_trajectories() >= 1 && mean.size() == dX_ && var.size() == dX_);
  mean.setZero();
  for (const Eigen::MatrixXd& X : X_) mean += X.row(0).transpose();
  mean /= num_trajectories();
  var.setZero();
  for (const Eigen::MatrixXd& X : X_) var.array() += (X.row(0).transpose() - mean).array().square();
  var /= num_trajectories();
}

bool DynamicsFitOptions::IsValid(std::string* why) const {
  auto fail = [why](const char* reason) {
    if (why != nullptr) *why = reason;
    return false;
  };
  if (!(regularization >= 0.0)) return fail("regularization must be >= 0");
  if (!(initial_state_variance > 0.0))
    return fail("initial_state_variance must be > 0 (x0_cov SPD)");
  return true;
}

DynamicsFitter::DynamicsFitter(int T, int dX, int dU, const DynamicsFitOptions& options)
    : T_(T),
      dX_(dX),
      dU_(dU),
      options_(options),
      fit_ws_(2 * dX + dU, dX + dU),
      mean_(2 * dX + dU),
      cov_(2 * dX + dU, 2 * dX + dU),
      x0_var_(dX),
      prior_x0_mean_(dX),
      prior_x0_var_(dX),
      x0_diff_(dX) {
  GPS_DEMAND(T >= 2 && dX > 0 && dU > 0);
  std::string why;
  if (!options_.IsValid(&why)) throw std::invalid_argument("DynamicsFitOptions: " + why);
}

FitSummary DynamicsFitter::Fit(const traj::TrajectorySamples& samples,
                               const DynamicsPriorGmm* prior, traj::LinearGaussianDynamics* out) {
  const int N = samples.N();
  GPS_DEMAND(N >= 2);  // one sample has no scatter (the reference raises too)
  GPS_DEMAND(samples.T() == T_ && samples.dX() == dX_ && samples.dU() == dU_);
  GPS_DEMAND(out->T() == T_ && out->dX() == dX_ && out->dU() == dU_);
  if (prior != nullptr) GPS_DEMAND(prior->dX() == dX_ && prior->dU() == dU_);
  const bool use_prior = prior != nullptr && prior->has_model();
  const int dXU = dX_ + dU_;
  FitSummary summary;
  points_.resize(2 * dX_ + dU_, N);
  for (int t = 0; t + 1 < T_; ++t) {
    for (int n = 0; n < N; ++n) {
      points_.col(n).head(dX_) = samples.X[n].row(t).transpose();
      points_.col(n).segment(dX_, dU_) = samples.U[n].row(t).transpose();
      points_.col(n).tail(dX_) = samples.X[n].row(t + 1).transpose();
    }
    // The prior is time-varying: re-evaluated from this step's points (reference
    // `DynamicsPriorGMM.eval`).
    if (use_prior) prior->Evaluate(points_, &gmm_ws_, &niw_);
    FitJointGaussian(points_, use_prior ? &niw_ : nullptr, &fit_ws_, mean_, cov_);
    // regularization·I on the xu block. The reference (since 5277c6a) assigns the scalar to every
    // entry of the block (reg·𝟙𝟙ᵀ), a rank-one term that does not regularise; the identity does.
    cov_.diagonal().head(dXU).array() += options_.regularization;
    summary.covariance_repairs +=
        ConditionGaussian(mean_, cov_, dXU, &fit_ws_, out->F[t], out->f[t], &out->cov[t]);
  }
  out->F[T_ - 1].setZero();
  out->f[T_ - 1].setZero();
  out->cov[T_ - 1].setZero();
  FitInitialState(samples, use_prior ? prior : nullptr, out);
  summary.covariance_repairs += MakePositiveDefinite(&out->x0_cov, &fit_ws_.llt_b);
  return summary;
}

void DynamicsFitter::FitInitialState(const traj::TrajectorySamples& samples,
                                     const DynamicsPriorGmm* prior,
                                     traj::LinearGaussianDynamics* out) {
  // Reference `Algorithm._update_dynamics`: mean and diagonal (biased) variance of the current
  // samples' x_0.
  const int N = samples.N();
  const double Nd = static_cast<double>(N);
  out->x0_mean.setZero();
  for (int n = 0; n < N; ++n) out->x0_mean += samples.X[n].row(0).transpose();
  out->x0_mean /= Nd;
  x0_var_.setZero();
  for (int n = 0; n < N; ++n) {
    x0_var_.array() += (samples.X[n].row(0).transpose() - out->x0_mean).array().square();
  }
  x0_var_ /= Nd;

  const double floor = options_.initial_state_variance;
  Eigen::MatrixXd& cov = out->x0_cov;
  // Prior from the buffer: μ0 = mean x_0, Φ0 = diag(var)·m0, m0 = n0 = dX·strength.
  const bool use_prior = prior != nullptr && prior->num_trajectories() >= 1;
  double m0 = 0.0, outer_weight = 0.0;
  if (use_prior) {
    prior->InitialStateMoments(prior_x0_mean_, prior_x0_var_);
    m0 = dX_ * prior->options().strength;
    outer_weight = Nd * m0 / (Nd + m0);
    x0_diff_ = out->x0_mean - prior_x0_mean_;
  }
  if (options_.initial_state_form == InitialStatePriorForm::kReference) {
    cov.setZero();
    cov.diagonal() = x0_var_.cwiseMax(floor);
    if (use_prior) {
      cov.diagonal() += m0 * prior_x0_var_;  // Φ0, undivided as in the reference
      cov.noalias() += (outer_weight / (Nd + m0)) * x0_diff_ * x0_diff_.transpose();
    }
  } else {
    // The NIW form of thesis eq. 5.2, as for every other step; n0 = m0. The floor is added (not
    // max'ed) so that x0_cov ⪰ floor·I even when the outer-product term is the only non-zero one.
    cov.setZero();
    cov.diagonal() = Nd * x0_var_;
    double denominator = Nd;
    if (use_prior) {
      cov.diagonal() += m0 * prior_x0_var_;
      cov.noalias() += outer_weight * x0_diff_ * x0_diff_.transpose();
      denominator += m0;
    }
    cov /= denominator;
    cov.diagonal().array() += floor;
  }
}

}  // namespace gps::dynamics
