#pragma once

// Step-size multiplier update of MD-GPS (docs/algorithm.md "Step size"; thesis eqs. 17, 5.20,
// 5.21; reference `Algorithm._set_new_mult`). Which expected costs make up `predicted` and `actual`
// improvement (the global / classic / laplace rules) is decided by the caller; this file only holds
// the arithmetic, so every rule shares it.
//
// Model the cost improvement as I(KL) = a·KL + b·KL² through (0, 0) with slope a = predicted/KL and
// curvature b = (actual − predicted)/KL²; its maximiser is at KL·predicted / (2 (predicted −
// actual)), hence the multiplier r = predicted / (2 · max(floor, predicted − actual)). Edge cases:
//   actual ≥ predicted (better than predicted): r = predicted/(2·floor) → clipped to f if predicted
//   > 0; predicted ≤ 0 (the C-step predicted no gain): r ≤ 0 → clipped to 1/f; non-finite inputs:
//   treated as no information of gain → 1/f (shrink the step).

#include <string>

namespace gps::traj {

/// Knobs of the multiplier update: step.* and c_step.kl_step of proto/experiment.proto, under the
/// schema's names (docs/algorithm.md "Step size"). No defaults here: the schema holds them
/// (mdgps::DefaultOptions().step); a default-constructed struct is all zeros and fails IsValid.
struct StepSizeOptions {
  /// f: the per-iteration multiplier r is clipped to [1/f, f] (thesis "KL-divergence adaptation
  /// factor"; RQ7 sweeps 1.15, 1.5, 2.0, 4.0). Must be ≥ 1.
  double adaptation_factor{};
  /// Bounds of the accumulated step_mult. 0 < min ≤ max.
  double min_step_mult{};
  double max_step_mult{};
  /// Floor of the denominator predicted − actual (reference 1e-4). Must be > 0.
  double min_improvement_gap{};
  /// Base KL step per time step: ε = kl_step · step_mult · T (thesis "initial KL step 1e-1"). > 0.
  double kl_step{};

  /// True if every field is in range; otherwise false with the reason in `why` (if non-null).
  bool IsValid(std::string* why) const;
};

/// r = predicted / (2 · max(floor, predicted − actual)) clipped to [1/f, f] (see file comment).
/// `predicted` and `actual` are cost improvements (previous − new expected cost, cost units).
double StepMultiplierFactor(double predicted_improvement, double actual_improvement,
                            const StepSizeOptions& options);

/// step_mult ← clip(step_mult · r, min_step_mult, max_step_mult). REQUIRES: step_mult > 0.
double UpdateStepMultiplier(double step_mult, double predicted_improvement,
                            double actual_improvement, const StepSizeOptions& options);

/// ε = kl_step · step_mult · T, the C-step's total KL bound (docs/algorithm.md "C-step"; reference
/// `TrajOptLQRPython.update`), in nats.
double KlConstraint(double step_mult, int T, const StepSizeOptions& options);

}  // namespace gps::traj
