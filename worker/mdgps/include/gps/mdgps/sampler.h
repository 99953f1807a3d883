#pragma once

// Rollouts of the quadcopter under a sampling policy (docs/algorithm.md "Sample"; reference
// `GPSMain._take_sample`, `generate_noise`). Exploration noise is standard normal per step and
// action dimension, drawn from a gps::RandomStream named after (purpose, iteration, condition,
// sample), optionally smoothed in time with a Gaussian filter and renormalised; a sampling policy
// maps (t, x, ξ_t) to the commanded action. Every rollout records the states, the commanded
// (unclamped) actions, the per-step cost to the target, the target distance and whether it became
// unstable.

#include <cstdint>
#include <functional>
#include <string>
#include <string_view>
#include <vector>

#include <Eigen/Cholesky>
#include <Eigen/Core>

#include "gps/base/random.h"
#include "gps/base/smoothed_noise.h"
#include "gps/sim/quadcopter.h"
#include "gps/traj/linear_gaussian.h"

namespace gps::mdgps {

// The noise shapes (NoiseOptions, NoiseGenerator, the Gaussian filter) live in gps/base so that
// squiggly demonstrations can use the same generator.
using gps::GaussianFilterColumns;
using gps::GaussianKernel;
using gps::NoiseGenerator;
using gps::NoiseOptions;

/// The name of a noise stream: "<purpose>/<iteration>/<condition>/<sample>".
std::string NoiseStreamName(std::string_view purpose, int iteration, int condition, int sample);

/// A stochastic policy u_t = μ_t(x) + L_t ξ_t used to roll out trajectories.
class SamplingPolicy {
 public:
  virtual ~SamplingPolicy() = default;
  /// Writes the commanded action for step t, state x (dX) and standard-normal noise ξ (dU) into u.
  virtual void Act(int t, const Eigen::Ref<const Eigen::VectorXd>& x,
                   const Eigen::Ref<const Eigen::VectorXd>& noise,
                   Eigen::Ref<Eigen::VectorXd> u) const = 0;
};

/// A TVLG sub-policy: u = K_t x + k_t + chol(C_t) ξ_t, chol the lower Cholesky factor.
class LinearGaussianSampler final : public SamplingPolicy {
 public:
  /// Factors every C_t. Throws std::invalid_argument if some C_t is not positive definite.
  explicit LinearGaussianSampler(const traj::LinearGaussianPolicy& policy);
  void Act(int t, const Eigen::Ref<const Eigen::VectorXd>& x,
           const Eigen::Ref<const Eigen::VectorXd>& noise,
           Eigen::Ref<Eigen::VectorXd> u) const override;

 private:
  const traj::LinearGaussianPolicy& policy_;
  std::vector<Eigen::MatrixXd> chol_;  // lower factors L_t, L_t L_tᵀ = C_t
};

/// The global policy: u = mean(x) + L ξ with a state-independent covariance L Lᵀ.
class GlobalPolicySampler final : public SamplingPolicy {
 public:
  /// mean(x, out): writes μ_θ(x) (dU) into out. `chol_cov` is the lower Cholesky factor of the
  /// policy covariance (dU × dU); pass zeros for a noise-free policy.
  using MeanFunction = std::function<void(const Eigen::Ref<const Eigen::VectorXd>& x,
                                          Eigen::Ref<Eigen::VectorXd> mean)>;
  GlobalPolicySampler(MeanFunction mean, Eigen::MatrixXd chol_cov);
  void Act(int t, const Eigen::Ref<const Eigen::VectorXd>& x,
           const Eigen::Ref<const Eigen::VectorXd>& noise,
           Eigen::Ref<Eigen::VectorXd> u) const override;

 private:
  MeanFunction mean_;
  Eigen::MatrixXd chol_;
};

/// N rollouts from one initial state.
struct SampleBatch {
  traj::TrajectorySamples trajectories;  // X[n] T × dX, U[n] T × dU (commanded actions)
  Eigen::MatrixXd cost;                  // N × T, ℓ_t = (1/3)‖p_t − p*‖² (to the target)
  Eigen::MatrixXd distance;              // N × T, ‖p_t − p*‖ (m)
  std::vector<bool> unstable;            // N, any distance > the unstable distance (or not finite)

  int N() const { return trajectories.N(); }
  /// Reported trajectory cost of sample n: the mean of ℓ over the T steps (docs/quadcopter.md
  /// "Conditions and cost").
  double MeanCost(int n) const { return cost.row(n).mean(); }
  /// Number of unstable samples.
  int UnstableCount() const;
};

/// What a batch of rollouts needs besides the policy.
struct RolloutSpec {
  int T = 80;
  Eigen::Vector3d target = Eigen::Vector3d::Zero();  // p* (m)
  NoiseOptions noise;
  bool noisy = true;                                      // false: ξ = 0 (noise-free evaluation)
  double unstable_distance_m = sim::kUnstableDistance_m;  // thesis fig. 3
};

/// Rolls out one trajectory from x0 with the given noise (T × dU) and writes row t of X, U.
void Rollout(const sim::SimplifiedQuadcopter& plant, const SamplingPolicy& policy,
             const sim::State& x0, const Eigen::Ref<const Eigen::MatrixXd>& noise,
             Eigen::Ref<Eigen::MatrixXd> X, Eigen::Ref<Eigen::MatrixXd> U);

/// N rollouts from x0. Sample n draws its noise from RandomStream(seed, NoiseStreamName(purpose,
/// iteration, condition, n)), so the result depends only on those values and the policy.
SampleBatch SampleCondition(const sim::SimplifiedQuadcopter& plant, const SamplingPolicy& policy,
                            const sim::State& x0, int N, const RolloutSpec& spec,
                            std::uint64_t seed, std::string_view purpose, int iteration,
                            int condition);

/// Fills cost, distance and unstable of `batch` from its trajectories. A trajectory is unstable if
/// some distance exceeds `unstable_distance_m` or is not finite (a diverged simulation).
void ScoreBatch(const Eigen::Vector3d& target, double unstable_distance_m, SampleBatch* batch);

}  // namespace gps::mdgps
