#include "gps/dynamics/gmm_prior.h"

#include <algorithm>

#include "gps/base/check.h"

namespace gps::dynamics {

bool GmmPriorOptions::IsValid(std::string* why) const {
  auto fail = [why](const char* reason) {
    if (why != nullptr) *why = reason;
    return false;
  };
  if (max_trajectories < 1) return fail("max_trajectories must be >= 1");
  if (min_clusters < 1) return fail("min_clusters must be >= 1");
  if (max_clusters < min_clusters) return fail("max_clusters must be >= min_clusters");
  if (min_samples_per_cluster < 1) return fail("min_samples_per_cluster must be >= 1");
  if (!(strength > 0.0)) return fail("strength must be > 0");
  return gmm.IsValid(why);
}

int ClusterCount(int num_points, const GmmPriorOptions& options) {
  GPS_DEMAND(num_points >= 1);
  const int by_size = num_points / options.min_samples_per_cluster;
  // More clusters than points only creates empty ones; the reference does not guard this.
  return std::min(num_points,
                  std::max(options.min_clusters, std::min(options.max_clusters, by_size)));
}

void ApplyStrength(double strength, NiwPrior* prior) {
  // Reference: n0 ← s·n0, m ← s·m, Φ ← m·Φ̂ with m = 1 before scaling, i.e. Φ = s·Φ̂.
  prior->n0 *= strength;
  prior->Phi *= strength * prior->m;
  prior->m *= strength;
}

}  // namespace gps::dynamics
