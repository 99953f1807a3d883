#include "gps/traj/step_size.h"

#include <algorithm>
#include <cmath>

#include "gps/base/check.h"

namespace gps::traj {

bool StepSizeOptions::IsValid(std::string* why) const {
  auto fail = [why](const char* reason) {
    if (why != nullptr) *why = reason;
    return false;
  };
  if (!(adaptation_factor >= 1.0 && std::isfinite(adaptation_factor))) {
    return fail("adaptation_factor must be finite and >= 1");
  }
  if (!(min_step_mult > 0.0 && min_step_mult <= max_step_mult && std::isfinite(max_step_mult))) {
    return fail("need 0 < min_step_mult <= max_step_mult < inf");
  }
  if (!(min_improvement_gap > 0.0 && std::isfinite(min_improvement_gap))) {
    return fail("min_improvement_gap must be finite and > 0");
  }
  if (!(kl_step > 0.0 && std::isfinite(kl_step))) return fail("kl_step must be finite and > 0");
  return true;
}

double StepMultiplierFactor(double predicted_improvement, double actual_improvement,
                            const StepSizeOptions& options) {
  const double f = options.adaptation_factor;
  // No evidence of gain: shrink. Checked up front because std::max drops a NaN argument.
  if (!std::isfinite(predicted_improvement) || !std::isfinite(actual_improvement)) return 1.0 / f;
  const double r =
      predicted_improvement /
      (2.0 * std::max(options.min_improvement_gap, predicted_improvement - actual_improvement));
  return std::clamp(r, 1.0 / f, f);
}

double UpdateStepMultiplier(double step_mult, double predicted_improvement,
                            double actual_improvement, const StepSizeOptions& options) {
  GPS_DEMAND(step_mult > 0.0);
  const double r = StepMultiplierFactor(predicted_improvement, actual_improvement, options);
  return std::clamp(step_mult * r, options.min_step_mult, options.max_step_mult);
}

double KlConstraint(double step_mult, int T, const StepSizeOptions& options) {
  GPS_DEMAND(step_mult > 0.0 && T > 0);
  return options.kl_step * step_mult * T;
}

}  // namespace gps::traj
