#include "gps/traj/c_step.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <stdexcept>

#include "gps/base/check.h"

namespace gps::traj {

namespace {

bool AllFinite(const std::vector<Eigen::MatrixXd>& matrices) {
  return std::all_of(matrices.begin(), matrices.end(),
                     [](const Eigen::MatrixXd& m) { return m.allFinite(); });
}
bool AllFinite(const std::vector<Eigen::VectorXd>& vectors) {
  return std::all_of(vectors.begin(), vectors.end(),
                     [](const Eigen::VectorXd& v) { return v.allFinite(); });
}
bool DynamicsFinite(const LinearGaussianDynamics& d) {
  return AllFinite(d.F) && AllFinite(d.f) && AllFinite(d.cov) && d.x0_mean.allFinite() &&
         d.x0_cov.allFinite();
}
bool CostFinite(const QuadraticCost& c) {
  return AllFinite(c.Cm) && AllFinite(c.cv) &&
         std::all_of(c.cc.begin(), c.cc.end(), [](double v) { return std::isfinite(v); });
}
bool PolicyFinite(const LinearGaussianPolicy& p) {
  return AllFinite(p.K) && AllFinite(p.k) && AllFinite(p.cov);
}

// Stopping predicates of the dual search, each on its own (Ceres *ToleranceReached style).
bool KlToleranceReached(double kl, double epsilon, double tolerance) {
  return std::abs(kl - epsilon) < tolerance * epsilon;
}
bool KlTooLarge(double kl, double epsilon) { return !(kl <= epsilon); }  // NaN counts as too large
// η at the lower bracket end, up to the rounding of the geometric steps that led there.
bool AtLowerEtaBound(double eta, double eta_min) { return eta <= eta_min * (1.0 + 1e-9); }

// Reference HEAD (`TrajOptLQRPython.update`): geometric bisection of [η_lo, η_hi], each step
// capped at ×factor.
class LogBisection {
 public:
  explicit LogBisection(const CStepOptions& o)
      : lo_(o.eta_min), hi_(o.eta_max), factor_(o.bisection_step_cap) {}

  double Next(double eta, double kl, double epsilon) {
    if (KlTooLarge(kl, epsilon)) {  // η too small
      lo_ = eta;
      return std::min(std::sqrt(lo_ * hi_), factor_ * lo_);
    }
    hi_ = eta;
    return std::max(std::sqrt(lo_ * hi_), hi_ / factor_);
  }

 private:
  double lo_, hi_, factor_;
};

// Thesis algorithm 2 line 10, a bracketed quadratic-fit search (the reference's old `LineSearch`),
// rebuilt robustly. The dual g(η) is convex with g'(η) = ε − KL(η); a quadratic model of g in s =
// log η fitted to two derivative values has its stationary point at the secant root of the
// residual, and with three points we use inverse quadratic interpolation. The residual is r(s) =
// log(KL/ε): smooth, decreasing and far closer to linear in s than KL itself (KL ∝ η⁻²
// asymptotically). Safeguards: stay strictly inside the bracket, bisect when the bracket did not
// halve in two steps, and cap extrapolation at ×factor until a bracket exists.
class LogQuadraticFit {
 public:
  explicit LogQuadraticFit(const CStepOptions& o)
      : s_min_(std::log(o.eta_min)),
        s_max_(std::log(o.eta_max)),
        max_log_step_(std::log(o.bisection_step_cap)) {}

  double Next(double eta, double kl, double epsilon) {
    const double s = std::log(eta);
    const bool too_large = KlTooLarge(kl, epsilon);
    const bool usable = std::isfinite(kl) && kl > 0.0;
    const double r = usable ? std::log(kl / epsilon) : 0.0;
    if (too_large && (!has_lo_ || s > lo_.s)) {
      has_lo_ = true;
      lo_ = {s, r, usable};
    } else if (!too_large && (!has_hi_ || s < hi_.s)) {
      has_hi_ = true;
      hi_ = {s, r, usable};
    }
    if (usable) Remember({s, r, true});
    const double next =
        (has_lo_ && has_hi_) ? BracketedStep() : ExtrapolatedStep(s, r, too_large, usable);
    return std::exp(std::clamp(next, s_min_, s_max_));
  }

 private:
  struct Point {
    double s = 0.0, r = 0.0;
    bool usable = false;
  };

  void Remember(const Point& p) {
    history_[2] = history_[1];
    history_[1] = history_[0];
    history_[0] = p;
    history_size_ = std::min(history_size_ + 1, 3);
  }

  double ExtrapolatedStep(double s, double r, bool too_large, bool usable) const {
    const double direction = too_large ? 1.0 : -1.0;
    double step = max_log_step_;
    if (usable && history_size_ >= 2 && history_[1].s != s) {
      const double slope = (r - history_[1].r) / (s - history_[1].s);
      if (slope < 0.0 && std::isfinite(slope)) step = std::min(max_log_step_, std::abs(r / slope));
    }
    return s + direction * step;
  }

  double BracketedStep() {
    const double width = hi_.s - lo_.s;
    const double midpoint = 0.5 * (lo_.s + hi_.s);
    widths_[2] = widths_[1];
    widths_[1] = widths_[0];
    widths_[0] = width;
    ++bracketed_steps_;
    if (!lo_.usable || !hi_.usable) return midpoint;
    if (bracketed_steps_ >= 3 && width > 0.5 * widths_[2]) return midpoint;  // slow shrink
    double candidate = lo_.s - lo_.r * width / (hi_.r - lo_.r);  // secant on the bracket
    if (history_size_ == 3) {
      const Point& a = history_[0];
      const Point& b = history_[1];
      const Point& c = history_[2];
      if (a.r != b.r && b.r != c.r && a.r != c.r) {  // inverse quadratic interpolation at r = 0
        candidate = a.s * b.r * c.r / ((a.r - b.r) * (a.r - c.r)) +
                    b.s * a.r * c.r / ((b.r - a.r) * (b.r - c.r)) +
                    c.s * a.r * b.r / ((c.r - a.r) * (c.r - b.r));
      }
    }
    const double margin = 0.01 * width;
    if (!(candidate > lo_.s + margin && candidate < hi_.s - margin)) return midpoint;
    return candidate;
  }

  double s_min_, s_max_, max_log_step_;
  bool has_lo_ = false, has_hi_ = false;
  Point lo_, hi_;  // largest s with KL > ε, smallest s with KL ≤ ε
  std::array<Point, 3> history_{};
  int history_size_ = 0;
  std::array<double, 3> widths_{};  // bracket widths, newest first
  int bracketed_steps_ = 0;
};

std::string Format(const char* format, double a, double b, double c) {
  char buffer[256];
  std::snprintf(buffer, sizeof(buffer), format, a, b, c);
  return buffer;
}

}  // namespace

bool CStepOptions::IsValid(std::string* why) const {
  auto fail = [why](const char* reason) {
    if (why != nullptr) *why = reason;
    return false;
  };
  if (!(eta_min > 0.0 && eta_min < eta_max && std::isfinite(eta_max))) {
    return fail("need 0 < eta_min < eta_max < inf");
  }
  if (max_iterations < 1) return fail("max_iterations must be >= 1");
  if (!(kl_tolerance > 0.0 && kl_tolerance < 1.0)) return fail("kl_tolerance must be in (0, 1)");
  if (!(bisection_step_cap > 1.0 && std::isfinite(bisection_step_cap))) {
    return fail("bisection_step_cap must be finite and > 1");
  }
  if (!(pd_fix_initial > 0.0 && std::isfinite(pd_fix_initial))) {
    return fail("pd_fix_initial must be finite and > 0");
  }
  if (!(max_entropy_weight >= 0.0 && std::isfinite(max_entropy_weight))) {
    return fail("max_entropy_weight must be finite and >= 0");
  }
  if (!(relative_cov_jitter >= 0.0 && relative_cov_jitter < 1.0)) {
    return fail("relative_cov_jitter must be in [0, 1)");
  }
  return true;
}

const char* CStepStatusName(CStepStatus status) {
  switch (status) {
    case CStepStatus::kConverged: return "converged";
    case CStepStatus::kConstraintInactive: return "constraint_inactive";
    case CStepStatus::kMaxIterations: return "max_iterations";
    case CStepStatus::kNonPositiveDefinite: return "non_positive_definite";
    case CStepStatus::kAnchorFallback: return "anchor_fallback";
    case CStepStatus::kNanDynamics: return "nan_dynamics";
    case CStepStatus::kInvalidInput: return "invalid_input";
  }
  return "unknown";
}

bool CStepSummary::IsSolutionUsable() const {
  return status == CStepStatus::kConverged || status == CStepStatus::kConstraintInactive ||
         status == CStepStatus::kMaxIterations || status == CStepStatus::kAnchorFallback;
}

std::string CStepSummary::BriefReport() const {
  char buffer[256];
  std::snprintf(buffer, sizeof(buffer),
                "C-step %s: eta %.3e, KL %.4g / eps %.4g, %d iterations, %d PD fixes, "
                "predicted cost %.6g",
                CStepStatusName(status), eta, kl, epsilon, iterations, pd_fixes, predicted_cost);
  return buffer;
}

namespace {

const CStepOptions& ValidatedOptions(const CStepOptions& options, int T, int dX, int dU) {
  std::string why;
  if (!options.IsValid(&why)) throw std::invalid_argument("CStepOptions: " + why);
  if (T <= 0 || dX <= 0 || dU <= 0) throw std::invalid_argument("CStepSolver: sizes must be > 0");
  return options;
}

}  // namespace

CStepSolver::CStepSolver(int T, int dX, int dU, const CStepOptions& options)
    : T_(T),
      dX_(dX),
      dU_(dU),
      options_(ValidatedOptions(options, T, dX, dU)),
      lqr_(T, dX, dU),
      scratch_(dX, dU),
      marginals_(T, dX, dU),
      anchor_marginals_(T, dX, dU),
      anchor_precision_(T, dU),
      new_precision_(T, dU),
      anchor_hessian_(T, Eigen::MatrixXd::Zero(dX + dU, dX + dU)),
      anchor_gradient_(T, Eigen::VectorXd::Zero(dX + dU)),
      surrogate_hessian_(T, Eigen::MatrixXd::Zero(dX + dU, dX + dU)),
      surrogate_gradient_(T, Eigen::VectorXd::Zero(dX + dU)) {}

void CStepSolver::PrepareAnchor(const LinearGaussianPolicy& anchor) {
  // −log π̄(u|x) = ½ (u − K̄x − k̄)ᵀ P (u − K̄x − k̄) + const, P = C̄⁻¹ (reference
  // `compute_costs`): M = [[K̄ᵀPK̄, −K̄ᵀP], [−PK̄, P]], m = [K̄ᵀPk̄; −Pk̄].
  for (int t = 0; t < T_; ++t) {
    const Eigen::MatrixXd& P = anchor_precision_.precision[t];
    Eigen::MatrixXd& PK = scratch_.u_by_x_a;
    PK.noalias() = P * anchor.K[t];
    Eigen::VectorXd& Pk = scratch_.u_vec;
    Pk.noalias() = P * anchor.k[t];
    Eigen::MatrixXd& M = anchor_hessian_[t];
    M.topLeftCorner(dX_, dX_).noalias() = anchor.K[t].transpose() * PK;
    M.topRightCorner(dX_, dU_) = -PK.transpose();
    M.bottomLeftCorner(dU_, dX_) = -PK;
    M.bottomRightCorner(dU_, dU_) = P;
    Eigen::VectorXd& m = anchor_gradient_[t];
    m.head(dX_).noalias() = anchor.K[t].transpose() * Pk;
    m.tail(dU_) = -Pk;
  }
}

void CStepSolver::BuildSurrogateCost(const QuadraticCost& cost, double eta) {
  // Thesis eq. 10: ℓ/η − log π̄(u|x); with ν > 0 the reference form (ℓ + η(−log π̄))/(η + ν).
  const double cost_weight = 1.0 / (eta + options_.max_entropy_weight);
  const double anchor_weight = eta * cost_weight;
  for (int t = 0; t < T_; ++t) {
    surrogate_hessian_[t] = cost_weight * cost.Cm[t] + anchor_weight * anchor_hessian_[t];
    surrogate_gradient_[t] = cost_weight * cost.cv[t] + anchor_weight * anchor_gradient_[t];
  }
}

CStepSolver::Evaluation CStepSolver::Evaluate(const LinearGaussianDynamics& dynamics,
                                              const QuadraticCost& cost,
                                              const LinearGaussianPolicy& anchor, double eta,
                                              LinearGaussianPolicy* new_policy, int* pd_fixes) {
  // Non-PD repair (reference `TrajOptLQRPython.backward`): η ← η₀ + δ, δ doubling from
  // pd_fix_initial.
  const double eta0 = eta;
  double increment = options_.pd_fix_initial;
  for (;;) {
    BuildSurrogateCost(cost, eta);
    const LqrBackwardResult backward =
        LqrBackwardPass(dynamics, surrogate_hessian_, surrogate_gradient_,
                        options_.relative_cov_jitter, &lqr_, new_policy);
    // A C_t whose Cholesky fails despite the jitter means Q_uu is numerically singular: same
    // remedy.
    if (backward.success && ComputePolicyPrecision(*new_policy, &new_precision_, &scratch_) < 0) {
      break;
    }
    ++*pd_fixes;
    eta = eta0 + increment;
    increment *= 2.0;
    if (eta >= options_.eta_max) return {false, eta, 0.0};
  }
  PropagateMarginals(*new_policy, dynamics, &marginals_, &scratch_);
  const double kl =
      options_.kl_form == CStepKlForm::kNewMarginals
          ? PolicyKlDivergence(*new_policy, new_precision_, anchor, anchor_precision_, marginals_,
                               &scratch_)
          : PolicyKlDivergenceConditional(*new_policy, new_precision_, anchor, anchor_precision_,
                                          anchor_marginals_, &scratch_);
  return {true, eta, kl};
}

CStepSummary CStepSolver::Solve(const LinearGaussianDynamics& dynamics, const QuadraticCost& cost,
                                const LinearGaussianPolicy& anchor, double epsilon,
                                double initial_eta, LinearGaussianPolicy* new_policy) {
  GPS_DEMAND(dynamics.T() == T_ && dynamics.dX() == dX_ && dynamics.dU() == dU_);
  GPS_DEMAND(cost.T() == T_ && cost.cv[0].size() == dX_ + dU_);
  GPS_DEMAND(anchor.T() == T_ && anchor.dX() == dX_ && anchor.dU() == dU_);
  GPS_DEMAND(new_policy != nullptr && new_policy->T() == T_ && new_policy->dX() == dX_ &&
             new_policy->dU() == dU_);
  GPS_DEMAND(epsilon > 0.0 && std::isfinite(epsilon));
  GPS_DEMAND(initial_eta > 0.0 && std::isfinite(initial_eta));

  CStepSummary summary;
  summary.epsilon = epsilon;
  summary.eta = initial_eta;
  if (!DynamicsFinite(dynamics)) {
    summary.status = CStepStatus::kNanDynamics;
    summary.message = "NaN or inf encountered in dynamics";
    return summary;
  }
  if (!CostFinite(cost) || !PolicyFinite(anchor)) {
    summary.status = CStepStatus::kInvalidInput;
    summary.message = "NaN or inf in the cost or the anchor policy";
    return summary;
  }
  const int bad_step = ComputePolicyPrecision(anchor, &anchor_precision_, &scratch_);
  if (bad_step >= 0) {
    summary.status = CStepStatus::kInvalidInput;
    summary.message = "anchor covariance not positive definite at t = " + std::to_string(bad_step);
    return summary;
  }
  PrepareAnchor(anchor);
  if (options_.kl_form == CStepKlForm::kAnchorMarginals) {
    PropagateMarginals(anchor, dynamics, &anchor_marginals_, &scratch_);
  }

  LogBisection bisection(options_);
  LogQuadraticFit quadratic_fit(options_);
  double eta = std::clamp(initial_eta, options_.eta_min, options_.eta_max);
  summary.status = CStepStatus::kMaxIterations;
  for (int iteration = 1; iteration <= options_.max_iterations; ++iteration) {
    const Evaluation evaluation =
        Evaluate(dynamics, cost, anchor, eta, new_policy, &summary.pd_fixes);
    summary.iterations = iteration;
    summary.eta = evaluation.eta;
    if (!evaluation.ok) {
      if (!options_.anchor_fallback) {
        summary.status = CStepStatus::kNonPositiveDefinite;
        summary.message = "failed to find a PD solution even for very large eta";
        return summary;
      }
      // As η → ∞ the surrogate ℓ/η − log π̄ is minimised by π̄ itself: the anchor is the limit of
      // the C-step, feasible with KL 0. Indefiniteness that survives η = eta_max comes from rounding
      // in the anchor's own quadratic form (large gains times large precisions cancel in V_t).
      *new_policy = anchor;
      PropagateMarginals(*new_policy, dynamics, &marginals_, &scratch_);
      summary.status = CStepStatus::kAnchorFallback;
      summary.eta = options_.eta_max;
      summary.kl = 0.0;
      summary.converged = false;
      summary.predicted_cost = ExpectedCost(marginals_, cost);
      summary.message =
          Format("Q_uu indefinite up to eta %.3g: returned the anchor (KL %.1g <= eps %.4g)",
                 options_.eta_max, 0.0, epsilon);
      return summary;
    }
    summary.kl = evaluation.kl;
    if (KlToleranceReached(evaluation.kl, epsilon, options_.kl_tolerance)) {
      summary.status = CStepStatus::kConverged;
      break;
    }
    if (!KlTooLarge(evaluation.kl, epsilon) && AtLowerEtaBound(evaluation.eta, options_.eta_min)) {
      summary.status = CStepStatus::kConstraintInactive;
      break;
    }
    if (iteration == options_.max_iterations) break;
    eta = options_.dual_search == DualSearchMethod::kLogBisection
              ? bisection.Next(evaluation.eta, evaluation.kl, epsilon)
              : quadratic_fit.Next(evaluation.eta, evaluation.kl, epsilon);
  }
  summary.converged = summary.status != CStepStatus::kMaxIterations;
  summary.predicted_cost = ExpectedCost(marginals_, cost);
  switch (summary.status) {
    case CStepStatus::kConverged:
      summary.message =
          Format("KL %.4g within %.2g of eps %.4g", summary.kl, options_.kl_tolerance, epsilon);
      break;
    case CStepStatus::kConstraintInactive:
      summary.message =
          Format("KL %.4g below eps %.4g at eta_min %.3g", summary.kl, epsilon, options_.eta_min);
      break;
    default:
      summary.message =
          Format(KlTooLarge(summary.kl, epsilon)
                     ? "final KL %.4g after dual search is too high (eps %.4g, eta %.3g)"
                     : "final KL %.4g below eps %.4g but not within tolerance (eta %.3g)",
                 summary.kl, epsilon, summary.eta);
      break;
  }
  return summary;
}

}  // namespace gps::traj
