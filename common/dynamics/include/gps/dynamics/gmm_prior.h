#pragma once

// Settings shared by the two GMM priors (dynamics, reference `DynamicsPriorGMM`; policy
// linearisation, `PolicyPriorGMM`): a buffer of recent trajectories, a cluster-count rule and a
// prior strength.

#include <string>

#include "gps/dynamics/gmm.h"

namespace gps::dynamics {

/// Buffer and cluster settings of a GMM prior (dynamics.prior.* and policy_linearization.prior.* of
/// proto/experiment.proto, thesis table 4 / appendix C.4–C.5). No defaults here: the schema holds
/// them (mdgps::DefaultOptions()); a default-constructed struct fails IsValid.
struct GmmPriorOptions {
  /// Trajectories kept in the buffer (newest last). Exactly this many: the reference's dynamics
  /// prior keeps one fewer (its trim `max(0, N_buf − max_samples + 1)` is off by one).
  int max_trajectories{};
  /// Lower bound on K (the reference's 2).
  int min_clusters{};
  /// Upper bound on K (thesis 1000, "never limiting"; reference default 50).
  int max_clusters{};
  /// K = max(min_clusters, min(max_clusters, ⌊points / min_samples_per_cluster⌋)).
  int min_samples_per_cluster{};
  /// Prior strength s: m ← s·m, n0 ← s·n0, Φ ← s·Φ̂ (reference `DynamicsPriorGMM.eval`).
  double strength{};
  GmmOptions gmm;

  bool IsValid(std::string* why) const;
};

/// The reference's cluster-count rule (`DynamicsPriorGMM.update`): max(min_clusters, min(max_clusters,
/// ⌊points/min_samples⌋)), but never more clusters than points. REQUIRES: num_points ≥ 1.
int ClusterCount(int num_points, const GmmPriorOptions& options);

/// Scales a GMM inference result by the prior strength (reference `DynamicsPriorGMM.eval`).
void ApplyStrength(double strength, NiwPrior* prior);

}  // namespace gps::dynamics
