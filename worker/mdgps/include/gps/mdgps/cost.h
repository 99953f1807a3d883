#pragma once

// The MD-GPS position cost (docs/quadcopter.md "Conditions and cost") and its sample-averaged
// quadratic expansion (reference `Algorithm._eval_cost`). The per-step cost is
// ℓ_t(x, u) = (1/3) ‖p − r_t‖², p = x[0:3], where the reference r_t is the target p* for the normal
// cost and the demonstration's nominal position at step t for the demonstration-based cost (thesis
// sec. 7.2, RQ6). The optimiser works with Σ_t ℓ_t; reports use the mean over the T steps.

#include <Eigen/Core>

#include "gps/traj/linear_gaussian.h"

namespace gps::mdgps {

/// Exact derivatives of ℓ_t at one point (x, u). Shapes: lx dX, lu dU, lxx dX×dX, luu dU×dU,
/// lux dU×dX. Sized by PositionCost::MakeDerivatives().
struct CostDerivatives {
  double l = 0.0;
  Eigen::VectorXd lx;
  Eigen::VectorXd lu;
  Eigen::MatrixXd lxx;
  Eigen::MatrixXd luu;
  Eigen::MatrixXd lux;
};

/// ℓ_t(x, u) = (1/3) ‖x[0:3] − r_t‖². Immutable after construction.
class PositionCost {
 public:
  /// `reference_positions` is T × 3, row t = r_t (m). REQUIRES dX ≥ 3, dU ≥ 1, T ≥ 1.
  PositionCost(const Eigen::MatrixXd& reference_positions, int dX, int dU);

  /// The normal cost: r_t = target for every t.
  static PositionCost ToTarget(int T, int dX, int dU, const Eigen::Vector3d& target);
  /// The demonstration-based cost: r_t = the position of row t of `nominal_states` (T × dX).
  static PositionCost ToDemonstration(const Eigen::MatrixXd& nominal_states, int dU);

  int T() const { return static_cast<int>(reference_.rows()); }
  int dX() const { return dX_; }
  int dU() const { return dU_; }
  const Eigen::MatrixXd& reference_positions() const { return reference_; }

  /// ℓ_t(x, u). REQUIRES 0 ≤ t < T, x.size() = dX.
  double Evaluate(int t, const Eigen::Ref<const Eigen::VectorXd>& x) const;

  /// Derivatives sized for this cost (all zero).
  CostDerivatives MakeDerivatives() const;
  /// ℓ_t and its exact derivatives at (x, u): lx = (2/3)(p − r_t) on the position block, lxx =
  /// (2/3) I on the position block, everything in u zero. `out` must come from MakeDerivatives().
  void Derivatives(int t, const Eigen::Ref<const Eigen::VectorXd>& x,
                   const Eigen::Ref<const Eigen::VectorXd>& u, CostDerivatives* out) const;

 private:
  Eigen::MatrixXd reference_;  // T × 3
  int dX_;
  int dU_;
};

/// The quadratic expansion of ℓ around each sample, re-expressed around the origin and averaged over
/// the N samples (reference `Algorithm._eval_cost`): with y = [x; u], ŷ the sample point,
/// g = [lx; lu] and H = [[lxx, luxᵀ], [lux, luu]], cc_t = mean(ℓ − ŷᵀg + ½ŷᵀHŷ),
/// cv_t = mean(g − Hŷ), Cm_t = mean(H). `per_step_cost` (optional, N × T) receives ℓ_t of every
/// sample. REQUIRES samples sized (N ≥ 1, T, dX, dU) as the cost; `out` is resized if needed.
void ExpandCost(const PositionCost& cost, const traj::TrajectorySamples& samples,
                traj::QuadraticCost* out, Eigen::MatrixXd* per_step_cost = nullptr);

}  // namespace gps::mdgps
