#pragma once

// Time-varying linear-Gaussian dynamics from a few sampled trajectories (docs/algorithm.md
// "Dynamics"; thesis sec. 5.3 step 2, eqs. 5.1–5.2; reference `DynamicsLRPrior`,
// `DynamicsPriorGMM`): a per-condition GMM prior over the transitions of recent trajectories, and
// per time step a MAP Gaussian fit of [x_t; u_t; x_{t+1}] conditioned to
// x_{t+1} ~ N(F_t [x_t; u_t] + f_t, Σ_t).

#include <string>
#include <vector>

#include <Eigen/Core>

#include "gps/base/random.h"
#include "gps/dynamics/gaussian_fit.h"
#include "gps/dynamics/gmm.h"
#include "gps/dynamics/gmm_prior.h"
#include "gps/traj/linear_gaussian.h"

namespace gps::dynamics {

/// The dynamics prior of one condition (reference `DynamicsPriorGMM.update`, `.eval`): a buffer of
/// the last max_trajectories trajectories and a GMM over all their transitions [x_t; u_t; x_{t+1}]
/// (dimension D = 2 dX + dU).
class DynamicsPriorGmm {
 public:
  /// @throws std::invalid_argument if !options.IsValid().
  DynamicsPriorGmm(int dX, int dU, const GmmPriorOptions& options, RandomStream rng);

  /// Appends the samples (N ≥ 1 trajectories, T ≥ 2, matching dX/dU) to the buffer, drops the
  /// oldest beyond max_trajectories, refits the GMM with K = ClusterCount(N_buf·(T−1)).
  /// All buffered trajectories must have the same T.
  EmSummary Update(const traj::TrajectorySamples& samples);

  /// NIW prior (strength applied) for the transitions `points` (D × M, one per column) of one
  /// time step (reference `DynamicsPriorGMM.eval`). REQUIRES: has_model().
  void Evaluate(const Eigen::Ref<const Eigen::MatrixXd>& points, GmmInferenceWorkspace* ws,
                NiwPrior* prior) const;

  /// Mean and per-dimension (biased) variance of x_0 over the buffered trajectories (reference
  /// `DynamicsPriorGMM.initial_state`).
  /// REQUIRES: num_trajectories() ≥ 1.
  void InitialStateMoments(Eigen::Ref<Eigen::VectorXd> mean, Eigen::Ref<Eigen::VectorXd> var) const;

  bool has_model() const { return gmm_.fitted(); }
  int num_trajectories() const { return static_cast<int>(X_.size()); }
  int dX() const { return dX_; }
  int dU() const { return dU_; }
  const GmmPriorOptions& options() const { return options_; }
  const Gmm& gmm() const { return gmm_; }
  /// For tests and tools (Gmm::SetParameters); the buffer is left as it is.
  Gmm& mutable_gmm() { return gmm_; }

 private:
  int dX_, dU_;
  GmmPriorOptions options_;
  Gmm gmm_;
  std::vector<Eigen::MatrixXd> X_, U_;  // buffered trajectories, oldest first
  Eigen::MatrixXd points_;              // D × N_buf·(T−1), rebuilt by Update()
};

/// How the initial-state prior enters x0_cov (reference `Algorithm._update_dynamics` and its
/// operator-precedence issue).
enum class InitialStatePriorForm {
  /// x0_cov = [N·S0 + Φ0 + N m0/(N + m0) (x̄0 − μ0)(x̄0 − μ0)ᵀ] / (N + n0) + floor·I — the same
  /// NIW form as every time step (thesis eq. 5.2). Default.
  kNiw,
  /// The reference as written: diag(max(var, floor)) + Φ0 + [N m0/(N + m0) (x̄0 − μ0)(…)ᵀ]/(N + n0),
  /// where operator precedence leaves Φ0 undivided by (N + n0).
  kReference,
};

/// Settings of the per-time-step fit.
/// The dynamics fit (dynamics.* of proto/experiment.proto). No defaults here: the schema holds
/// them (mdgps::DefaultOptions()); a default-constructed struct fails IsValid.
struct DynamicsFitOptions {
  /// Added as regularization·I to the [x; u] block of each joint covariance (docs/algorithm.md
  /// "Dynamics").
  double regularization{};
  /// Floor on the initial-state variances (reference `initial_state_variance`).
  double initial_state_variance{};
  /// Not a setting: FromConfig fills kNiw; the reference's form is for tests against it.
  InitialStatePriorForm initial_state_form{};

  bool IsValid(std::string* why) const;
};

/// What one fit did.
struct FitSummary {
  /// Jitter retries needed to make a covariance SPD, summed over t (0 in well-posed fits).
  int covariance_repairs = 0;
};

/// Fits LinearGaussianDynamics to the current samples of one condition. Holds its workspace,
/// sized at construction for (T, dX, dU) and on the first call for N.
class DynamicsFitter {
 public:
  /// @throws std::invalid_argument if !options.IsValid().
  DynamicsFitter(int T, int dX, int dU, const DynamicsFitOptions& options);

  /// Per t = 0..T−2: joint Gaussian of [x_t; u_t; x_{t+1}] over the N samples (with the prior's
  /// NIW hyper-parameters for that step if `prior` is non-null and fitted, else plain maximum
  /// likelihood), regularised, conditioned on [x_t; u_t]. Entry T−1 is set to zero. Also fits
  /// x0_mean, x0_cov. Every written covariance is SPD.
  /// REQUIRES: samples.N() ≥ 2, sizes match, `out` has the fitter's (T, dX, dU).
  FitSummary Fit(const traj::TrajectorySamples& samples, const DynamicsPriorGmm* prior,
                 traj::LinearGaussianDynamics* out);

  const DynamicsFitOptions& options() const { return options_; }

 private:
  void FitInitialState(const traj::TrajectorySamples& samples, const DynamicsPriorGmm* prior,
                       traj::LinearGaussianDynamics* out);

  int T_, dX_, dU_;
  DynamicsFitOptions options_;
  GaussianFitWorkspace fit_ws_;
  GmmInferenceWorkspace gmm_ws_;
  NiwPrior niw_;
  Eigen::MatrixXd points_;                                           // D × N
  Eigen::VectorXd mean_;                                             // D
  Eigen::MatrixXd cov_;                                              // D × D
  Eigen::VectorXd x0_var_, prior_x0_mean_, prior_x0_var_, x0_diff_;  // dX
};

}  // namespace gps::dynamics
