#pragma once

// Linearisation of the global policy around the current samples (docs/algorithm.md "Policy
// linearisation"; thesis sec. 5.3 step 3, "in exactly the same way as for the dynamics"; reference
// `PolicyPriorGMM.fit`): per time step a MAP Gaussian of [x_t; μ_θ(x_t)] under a GMM prior,
// conditioned on x_t, giving the KL anchor π̄(u | x, t) = N(K̄_t x + k̄_t, S̄_t) with
// S̄_t = fit residual + network covariance.
// The network itself is not a dependency: its mean actions come in as data or through a callback.

#include <functional>
#include <limits>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "gps/base/random.h"
#include "gps/dynamics/dynamics_fit.h"
#include "gps/dynamics/gaussian_fit.h"
#include "gps/dynamics/gmm.h"
#include "gps/dynamics/gmm_prior.h"
#include "gps/traj/linear_gaussian.h"

namespace gps::dynamics {

/// Evaluates the network mean μ_θ on a T × dX block of states (row t = x_t) into a T × dU block.
using PolicyMeanFunction = std::function<void(const Eigen::Ref<const Eigen::MatrixXd>& states,
                                              Eigen::Ref<Eigen::MatrixXd> mean_actions)>;

/// How new states enter the policy-prior buffer (reference `PolicyPriorGMM.update`,
/// `policy_sample_mode`).
enum class PolicySampleMode {
  kAdd,      ///< append, keep the newest max_trajectories (reference default)
  kReplace,  ///< the buffer becomes exactly the new states (all reference MD-GPS examples)
};

/// The policy prior of one condition (reference `PolicyPriorGMM`): buffered states, relabelled
/// with the *current* network at every update, and a GMM over [x_t; μ_θ(x_t)] for all T steps
/// (dimension dX + dU).
class PolicyPriorGmm {
 public:
  /// @throws std::invalid_argument if !options.IsValid().
  PolicyPriorGmm(int dX, int dU, const GmmPriorOptions& options, PolicySampleMode mode,
                 RandomStream rng);

  /// Adds `states` (each T × dX, T equal for all) according to the mode, evaluates `policy_mean`
  /// on every buffered trajectory, refits the GMM with K = ClusterCount(N_buf·T).
  EmSummary Update(const std::vector<Eigen::MatrixXd>& states,
                   const PolicyMeanFunction& policy_mean);

  /// NIW prior (strength applied) for the points [x_t; u_t] (D × M, one per column).
  /// REQUIRES: has_model().
  void Evaluate(const Eigen::Ref<const Eigen::MatrixXd>& points, GmmInferenceWorkspace* ws,
                NiwPrior* prior) const;

  bool has_model() const { return gmm_.fitted(); }
  int num_trajectories() const { return static_cast<int>(X_.size()); }
  int dX() const { return dX_; }
  int dU() const { return dU_; }
  const Gmm& gmm() const { return gmm_; }
  /// For tests and tools (Gmm::SetParameters); the buffer is left as it is.
  Gmm& mutable_gmm() { return gmm_; }

 private:
  int dX_, dU_;
  GmmPriorOptions options_;
  PolicySampleMode mode_;
  Gmm gmm_;
  std::vector<Eigen::MatrixXd> X_;  // buffered states, oldest first
  Eigen::MatrixXd actions_;         // T × dU, scratch for the callback
  Eigen::MatrixXd points_;          // D × N_buf·T
};

/// Settings of the policy linearisation (policy_linearization.regularization_t0 of
/// proto/experiment.proto). No default here: the schema holds it (mdgps::DefaultOptions()).
struct PolicyFitOptions {
  /// Added as state_regularization·I to the x block at every t. The reference adds 1e-8 to every
  /// entry of that block (𝟙𝟙ᵀ, not I) and only at t = 0, where identical initial states make Σ_xx
  /// singular; the identity at every step costs nothing and covers any degenerate step. The
  /// schema's key says t0 for the reference's placement. 0 is a legal value, so the unfilled state
  /// is NaN, which IsValid rejects.
  double state_regularization = std::numeric_limits<double>::quiet_NaN();

  bool IsValid(std::string* why) const;
};

/// Fits the TVLG anchor π̄ of one condition. Workspace sized at construction for (T, dX, dU).
class PolicyFitter {
 public:
  /// @throws std::invalid_argument if !options.IsValid().
  PolicyFitter(int T, int dX, int dU, const PolicyFitOptions& options);

  /// `states_and_means`: X[n] (T × dX) the current samples' states, U[n] (T × dU) the network mean
  /// μ_θ(x_t) at those states. `network_cov` (dU × dU, SPD): the network's action covariance
  /// (state independent). For t = 0..T−1: joint Gaussian of [x_t; μ_θ(x_t)] (with the prior's
  /// NIW hyper-parameters if `prior` is non-null and fitted), conditioned on x_t:
  /// K̄_t, k̄_t, S̄_t = sym(Σ_uu − K̄_t Σ_xu) + network_cov (reference `PolicyPriorGMM.fit`), SPD.
  /// REQUIRES: N ≥ 2, sizes match, `out` has the fitter's (T, dX, dU).
  FitSummary Fit(const traj::TrajectorySamples& states_and_means,
                 const Eigen::Ref<const Eigen::MatrixXd>& network_cov, const PolicyPriorGmm* prior,
                 traj::LinearGaussianPolicy* out);

 private:
  int T_, dX_, dU_;
  PolicyFitOptions options_;
  GaussianFitWorkspace fit_ws_;
  GmmInferenceWorkspace gmm_ws_;
  NiwPrior niw_;
  Eigen::MatrixXd points_;    // D × N
  Eigen::VectorXd mean_;      // D
  Eigen::MatrixXd cov_;       // D × D
  Eigen::MatrixXd residual_;  // dU × dU
};

}  // namespace gps::dynamics
