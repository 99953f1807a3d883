#include "gps/dynamics/policy_fit.h"

#include <stdexcept>

#include "gps/base/check.h"

namespace gps::dynamics {

PolicyPriorGmm::PolicyPriorGmm(int dX, int dU, const GmmPriorOptions& options,
                               PolicySampleMode mode, RandomStream rng)
    : dX_(dX), dU_(dU), options_(options), mode_(mode), gmm_(options.gmm, rng) {
  GPS_DEMAND(dX > 0 && dU > 0);
  std::string why;
  if (!options_.IsValid(&why)) throw std::invalid_argument("GmmPriorOptions: " + why);
}

EmSummary PolicyPriorGmm::Update(const std::vector<Eigen::MatrixXd>& states,
                                 const PolicyMeanFunction& policy_mean) {
  GPS_DEMAND(!states.empty());
  const Eigen::Index T = states.front().rows();
  GPS_DEMAND(T >= 1);
  for (const Eigen::MatrixXd& X : states) GPS_DEMAND(X.rows() == T && X.cols() == dX_);
  if (mode_ == PolicySampleMode::kReplace) X_.clear();
  if (!X_.empty()) GPS_DEMAND(X_.front().rows() == T);
  X_.insert(X_.end(), states.begin(), states.end());
  // Exactly the newest max_trajectories (the reference's policy prior has no off-by-one here).
  const int excess = num_trajectories() - options_.max_trajectories;
  if (excess > 0) X_.erase(X_.begin(), X_.begin() + excess);

  // All T steps of every buffered trajectory, old states relabelled with the current network.
  const int D = dX_ + dU_;
  points_.resize(D, num_trajectories() * T);
  actions_.resize(T, dU_);
  for (int i = 0; i < num_trajectories(); ++i) {
    policy_mean(X_[i], actions_);
    GPS_DEMAND(actions_.allFinite());
    points_.block(0, i * T, dX_, T) = X_[i].transpose();
    points_.block(dX_, i * T, dU_, T) = actions_.transpose();
  }
  const int K = ClusterCount(static_cast<int>(points_.cols()), options_);
  return gmm_.Update(points_, K);
}

void PolicyPriorGmm::Evaluate(const Eigen::Ref<const Eigen::MatrixXd>& points,
                              GmmInferenceWorkspace* ws, NiwPrior* prior) const {
  GPS_DEMAND(has_model() && points.rows() == dX_ + dU_);
  gmm_.Inference(points, ws, prior);
  ApplyStrength(options_.strength, prior);
}

bool PolicyFitOptions::IsValid(std::string* why) const {
  if (!(state_regularization >= 0.0)) {
    if (why != nullptr) *why = "state_regularization must be set and >= 0";
    return false;
  }
  return true;
}

PolicyFitter::PolicyFitter(int T, int dX, int dU, const PolicyFitOptions& options)
    : T_(T),
      dX_(dX),
      dU_(dU),
      options_(options),
      fit_ws_(dX + dU, dX),
      mean_(dX + dU),
      cov_(dX + dU, dX + dU),
      residual_(dU, dU) {
  GPS_DEMAND(T >= 1 && dX > 0 && dU > 0);
  std::string why;
  if (!options_.IsValid(&why)) throw std::invalid_argument("PolicyFitOptions: " + why);
}

FitSummary PolicyFitter::Fit(const traj::TrajectorySamples& states_and_means,
                             const Eigen::Ref<const Eigen::MatrixXd>& network_cov,
                             const PolicyPriorGmm* prior, traj::LinearGaussianPolicy* out) {
  const traj::TrajectorySamples& s = states_and_means;
  const int N = s.N();
  GPS_DEMAND(N >= 2);
  GPS_DEMAND(s.T() == T_ && s.dX() == dX_ && s.dU() == dU_);
  GPS_DEMAND(network_cov.rows() == dU_ && network_cov.cols() == dU_ && network_cov.allFinite());
  GPS_DEMAND(out->T() == T_ && out->dX() == dX_ && out->dU() == dU_);
  if (prior != nullptr) GPS_DEMAND(prior->dX() == dX_ && prior->dU() == dU_);
  const bool use_prior = prior != nullptr && prior->has_model();
  FitSummary summary;
  points_.resize(dX_ + dU_, N);
  for (int t = 0; t < T_; ++t) {
    for (int n = 0; n < N; ++n) {
      points_.col(n).head(dX_) = s.X[n].row(t).transpose();
      points_.col(n).tail(dU_) = s.U[n].row(t).transpose();
    }
    if (use_prior) prior->Evaluate(points_, &gmm_ws_, &niw_);
    FitJointGaussian(points_, use_prior ? &niw_ : nullptr, &fit_ws_, mean_, cov_);
    cov_.diagonal().head(dX_).array() += options_.state_regularization;
    summary.covariance_repairs +=
        ConditionGaussian(mean_, cov_, dX_, &fit_ws_, out->K[t], out->k[t], &residual_,
                          /*make_cond_cov_spd=*/false);
    // S̄_t = fit residual + network covariance (reference `PolicyPriorGMM.fit`). The residual is
    // PSD up to round-off and network_cov SPD, so the sum is SPD; jitter only if round-off says
    // otherwise.
    out->cov[t] = residual_;
    out->cov[t] += 0.5 * (network_cov + network_cov.transpose());
    summary.covariance_repairs += MakePositiveDefinite(&out->cov[t], &fit_ws_.llt_b);
  }
  return summary;
}

}  // namespace gps::dynamics
