#pragma once

// The MD-GPS C-step (docs/algorithm.md "C-step"; thesis paper II.B eqs. 9–12, algorithm 2;
// reference `TrajOptLQRPython`): for one condition, find the TVLG policy p minimising E_p[Σ_t ℓ_t]
// subject to KL(p ‖ anchor) ≤ ε, by dual search on the Lagrange multiplier η. For a fixed η the
// Lagrangian is minimised exactly by a maximum-entropy LQR on the surrogate cost ℓ/η − log
// anchor(u|x) (thesis eq. 10); the dual search adjusts η until the KL of that policy is within
// `kl_tolerance`·ε of ε.
//
// Usage:
//   CStepSolver solver(T, dX, dU, options);          // throws std::invalid_argument on bad options
//   CStepSummary s = solver.Solve(dynamics, cost, anchor, epsilon, eta, &new_policy);
//   if (s.IsSolutionUsable()) eta = s.eta;          // η carries over to the next iteration

#include <Eigen/Core>
#include <string>
#include <vector>

#include "gps/traj/linear_gaussian.h"
#include "gps/traj/lqr.h"
#include "gps/traj/marginals.h"
#include "gps/traj/policy_kl.h"

namespace gps::traj {

/// How η is searched (both in log η, inside [eta_min, eta_max]).
enum class DualSearchMethod {
  /// Reference HEAD (`TrajOptLQRPython.update`): geometric bisection, each step capped at
  /// ×bisection_step_cap.
  kLogBisection,
  /// Thesis algorithm 2 "bracketed quadratic-fit line search" (the reference's old `LineSearch`),
  /// done robustly: root of r(log η) = log(KL/ε) by secant / inverse-quadratic interpolation (the
  /// stationary point of a quadratic model of the dual), safeguarded by a bracket and bisection;
  /// before a bracket exists, secant extrapolation capped at ×bisection_step_cap.
  kQuadraticFit,
};

/// Which KL the constraint measures (reference `traj_distr_kl`, `traj_distr_kl_alt`; see
/// policy_kl.h).
enum class CStepKlForm {
  /// Default: E_{new marginals}[log p_new − log p_anchor] (reference traj_distr_kl).
  kNewMarginals,
  /// Closed-form conditional KL under the anchor's own marginals (reference use_prev_distr).
  kAnchorMarginals,
};

/// The jitter added to every C_t, as a fraction of tr(C_t)/dU (lqr.h): not a setting of the
/// schema, a numerical guard that keeps the Cholesky factor of C_t well defined; FromConfig fills
/// CStepOptions::relative_cov_jitter with it (tests of the reference's arithmetic set 0).
inline constexpr double kRelativeCovJitter = 1e-10;

/// Every knob of the C-step (docs/algorithm.md "C-step"; reference `traj_opt/config.py`): c_step.*
/// of proto/experiment.proto under the schema's names. No defaults here: the schema holds them
/// (mdgps::DefaultOptions().c_step); a default-constructed struct is all zeros and fails IsValid.
struct CStepOptions {
  DualSearchMethod dual_search{};
  CStepKlForm kl_form{};
  double eta_min{};       ///< lower end of the η bracket (reference traj_opt eta_min)
  double eta_max{};       ///< upper end; the PD repair fails once η reaches it
  int max_iterations{};   ///< dual iterations, each one backward + forward pass (DGD_MAX_ITER)
  double kl_tolerance{};  ///< converged when |KL − ε| < kl_tolerance·ε
  double bisection_step_cap{};  ///< cap on one η step before the root is bracketed
  double pd_fix_initial{};      ///< first η increase on a non-PD Q_uu, doubled each retry
  double max_entropy_weight{};  ///< ν of `compute_costs`: surrogate (ℓ + η·(−log π̄))/(η + ν)
  double relative_cov_jitter{};  ///< kRelativeCovJitter unless a test sets it
  /// When Q_uu stays indefinite up to eta_max, return the η → ∞ limit of the C-step — the anchor
  /// itself, KL 0, always feasible — with status kAnchorFallback, instead of kNonPositiveDefinite
  /// and no policy (the reference's behaviour, kept with false).
  bool anchor_fallback{};

  /// True if every field is in range; otherwise false with the reason in `why` (if non-null).
  bool IsValid(std::string* why) const;
};

/// How a C-step ended.
enum class CStepStatus {
  kConverged,            ///< |KL − ε| < kl_tolerance·ε
  kConstraintInactive,   ///< KL < ε already at η = eta_min: the constraint does not bind
  kMaxIterations,        ///< dual search ran out of iterations; the last policy is returned
  kNonPositiveDefinite,  ///< Q_uu stayed indefinite up to η = eta_max; no policy
  kAnchorFallback,       ///< the same, with anchor_fallback: the anchor is returned (KL 0)
  kNanDynamics,          ///< the dynamics contain NaN/inf; no policy
  kInvalidInput,         ///< non-finite cost/anchor or a non-SPD anchor covariance; no policy
};

/// Name of a status value ("converged", ...).
const char* CStepStatusName(CStepStatus status);

/// Result of one C-step (Ceres Summary style).
struct CStepSummary {
  CStepStatus status = CStepStatus::kInvalidInput;
  std::string message;          ///< human-readable detail of the termination
  bool converged = false;       ///< dual problem solved: kConverged or kConstraintInactive
  double eta = 0.0;             ///< final η (input for the next iteration)
  double kl = 0.0;              ///< KL of the returned policy against the anchor (nats)
  double epsilon = 0.0;         ///< the bound ε (nats)
  int iterations = 0;           ///< dual iterations (backward + forward + KL evaluations)
  int pd_fixes = 0;             ///< η increases caused by a non-PD Q_uu
  double predicted_cost = 0.0;  ///< E[Σ_t ℓ_t] of the returned policy under the given dynamics

  /// True when `new_policy` holds a valid policy (converged, inactive or out of iterations).
  bool IsSolutionUsable() const;
  /// One line: status, η, KL/ε, iterations, PD fixes, predicted cost.
  std::string BriefReport() const;
};

/// Owns the workspace of the C-step for fixed (T, dX, dU): all per-step matrices and factors are
/// sized in the constructor, so Solve allocates nothing in its backward/forward/KL loops.
/// Not thread-safe: use one solver per thread.
class CStepSolver {
 public:
  /// @throws std::invalid_argument if `options` is not valid or a size is not positive.
  CStepSolver(int T, int dX, int dU, const CStepOptions& options);

  /// Runs the C-step. `dynamics`, `cost` and `anchor` must have this solver's sizes; `epsilon` > 0
  /// is the KL bound in nats (ε = kl_step·step_mult·T); `initial_eta` > 0 is the carried-over η
  /// (clamped into [eta_min, eta_max]). On a usable result `new_policy` (sized (T, dX, dU)) holds
  /// the new policy; otherwise its contents are unspecified.
  CStepSummary Solve(const LinearGaussianDynamics& dynamics, const QuadraticCost& cost,
                     const LinearGaussianPolicy& anchor, double epsilon, double initial_eta,
                     LinearGaussianPolicy* new_policy);

  const CStepOptions& options() const { return options_; }
  /// State–action marginals of the last policy Solve evaluated.
  const StateActionMarginals& marginals() const { return marginals_; }
  /// Backward-pass storage (V_xx, Q_uu, ...) of the last successful sweep.
  const LqrWorkspace& lqr_workspace() const { return lqr_; }

 private:
  // Result of evaluating one η: backward pass (with PD repair), forward pass, KL.
  struct Evaluation {
    bool ok = false;
    double eta = 0.0;  // η actually used (raised by the PD repair)
    double kl = 0.0;
  };

  void PrepareAnchor(const LinearGaussianPolicy& anchor);
  void BuildSurrogateCost(const QuadraticCost& cost, double eta);
  Evaluation Evaluate(const LinearGaussianDynamics& dynamics, const QuadraticCost& cost,
                      const LinearGaussianPolicy& anchor, double eta,
                      LinearGaussianPolicy* new_policy, int* pd_fixes);

  int T_, dX_, dU_;
  CStepOptions options_;
  LqrWorkspace lqr_;
  GaussianScratch scratch_;
  StateActionMarginals marginals_;         // of the policy being evaluated
  StateActionMarginals anchor_marginals_;  // for CStepKlForm::kAnchorMarginals
  PolicyPrecision anchor_precision_;
  PolicyPrecision new_precision_;
  // −log anchor(u|x) = ½ yᵀ M_t y + yᵀ m_t + const (reference `compute_costs`), per t.
  std::vector<Eigen::MatrixXd> anchor_hessian_;
  std::vector<Eigen::VectorXd> anchor_gradient_;
  // Surrogate cost of thesis eq. 10 for the current η, per t.
  std::vector<Eigen::MatrixXd> surrogate_hessian_;
  std::vector<Eigen::VectorXd> surrogate_gradient_;
};

}  // namespace gps::traj
