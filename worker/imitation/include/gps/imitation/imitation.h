#pragma once

// The imitation baselines beside MD-GPS (docs/algorithm.md "Imitation baselines"): behavioural
// cloning (BC) and DAgger (Ross, Gordon and Bagnell 2011) train the same global policy π_θ (the
// S-step's network, optimiser and loss, gps/policy/global_policy.h) on the demonstrator's actions,
// from the same conditions, and report the same per-iteration record as MD-GPS
// (mdgps::IterationReport with trajectory_optimisation = false: no anchor, cost expansion, C-step
// or step rule).
//
// One iteration i (1-based), per training condition m, R rollouts of T steps with white
// N(0, noise_variance I₄) input noise in the loop:
//   BC      flies the demonstrator;
//   DAgger  flies the mixture π_i = β_i π* + (1 − β_i) μ_θ, β_i = p^(i−1) (β_1 = 1): at each step
//           the demonstrator's action with probability β_i, else the current π_θ's mean;
// every visited state x_t is labelled with the demonstrator's action π*(x_t, t) and added to the
// aggregated data set, and π_θ is refitted (warm) on all of it: one S-step of the configured Adam
// steps, rows weighted by the eq. 20 precision σ_t⁻² I of the demonstration sub-policy (as MD-GPS's
// global-policy pre-training weights its rows). Then the noise-free evaluation of π_θ from the
// training and held-out conditions, exactly as MD-GPS's.
// The rollouts are the iteration's samples: an iteration spends M·R environment rollouts (R =
// samples_per_condition by default, MD-GPS's budget), and nothing is flown before iteration 1.
//
// Randomness: streams named after their purpose from the job seed ("bc/<i>/<m>/<r>",
// "dagger/<i>/<m>/<r>" input noise, "dagger_mix/<i>/<m>/<r>" the per-step coins, "policy_init",
// "<algorithm>/s_step/<i>"): same (options, seed) → same bits.

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "gps/control/demonstration.h"
#include "gps/mdgps/mdgps.h"
#include "gps/policy/global_policy.h"

namespace gps::config {
class ExperimentConfig;  // proto/experiment.proto; only from_config.cc includes the generated code
}  // namespace gps::config

namespace gps::imitation {

enum class Algorithm { kBc, kDagger };
const char* AlgorithmName(Algorithm algorithm);  ///< "bc" | "dagger"

/// Everything one baseline run needs besides the seed: bc.* and dagger.* of
/// proto/experiment.proto under the schema's names. No defaults here: the schema holds them
/// (DefaultOptions); a default-constructed struct fails IsValid.
struct ImitationOptions {
  /// Plant, horizon, conditions, target, unstable distance, iterations, the network and its
  /// optimiser (`policy`), the demonstrator (`sub_policy_source`) and the eq. 20 variance schedule
  /// (`sub_policy`) — the MD-GPS options of the same experiment; the rest is unused.
  mdgps::MdgpsOptions base;
  Algorithm algorithm{};
  int rollouts_per_condition{};  ///< R ≥ 1 (bc/dagger.rollouts_per_condition, 0 there = N)
  double noise_variance{};       ///< input noise of the rollouts (0 = noiseless)
  double beta_decay{};           ///< p of β_i = p^(i−1) (DAgger), in [0, 1]
  /// For tests: if set, the demonstrator of every condition instead of base.sub_policy_source.
  control::PolicyFunction demonstrator_override;

  bool IsValid(std::string* why) const;
};

/// Maps a resolved ExperimentConfig with `algorithm: bc | dagger` onto ImitationOptions
/// (rollouts_per_condition 0 → samples_per_condition). @throws std::invalid_argument for
/// `algorithm: mdgps`, the rotor plant or an invalid result.
ImitationOptions FromConfig(const config::ExperimentConfig& config);
/// The schema's defaults for `algorithm`: FromConfig of an otherwise empty ExperimentConfig.
ImitationOptions DefaultOptions(Algorithm algorithm);

/// β_i = p^(i−1) for iteration i ≥ 1 (Ross et al. 2011, sec. 3), so β_1 = 1 for every p (also 0).
double DaggerBeta(double p, int iteration);

/// One BC or DAgger run (one seed). Not thread-safe.
class ImitationRun {
 public:
  using Callback = mdgps::MdgpsRun::Callback;

  /// Validates the options (@throws std::invalid_argument) and draws the conditions (the same
  /// streams as MdgpsRun, so the same seed gives the same training and held-out conditions).
  ImitationRun(const ImitationOptions& options, std::uint64_t seed);
  ~ImitationRun();
  ImitationRun(const ImitationRun&) = delete;
  ImitationRun& operator=(const ImitationRun&) = delete;

  /// Runs options().base.iterations iterations (or `max_iterations` if > 0 and smaller), calling
  /// `on_iteration` after each. Returns the first failure (a diverged rollout, a non-finite loss),
  /// or ok (with `stopped` if the callback returned kStop).
  mdgps::RunStatus Run(const Callback& on_iteration, int max_iterations = 0);

  const ImitationOptions& options() const { return options_; }
  const std::vector<Eigen::Vector3d>& training_positions() const { return training_positions_; }
  const std::vector<Eigen::Vector3d>& held_out_positions() const { return held_out_positions_; }
  /// π_θ. REQUIRES: Run() has completed at least one iteration.
  const policy::GlobalPolicy& global_policy() const;
  /// The aggregated data set: every visited state with the demonstrator's label, in the order
  /// visited (iteration, condition, rollout, step).
  const policy::PolicyTrainingSet& data() const;

 private:
  struct Impl;
  ImitationOptions options_;
  std::uint64_t seed_;
  std::vector<Eigen::Vector3d> training_positions_;
  std::vector<Eigen::Vector3d> held_out_positions_;
  std::unique_ptr<Impl> impl_;
};

/// Runs the experiment's algorithm for `seed` — MdgpsRun for `algorithm: mdgps`, ImitationRun
/// otherwise — calling `on_iteration` after every iteration: the one entry point of the farm's
/// worker and of `gpsfarm train`. @throws std::invalid_argument for a configuration that cannot
/// run.
mdgps::RunStatus RunExperiment(const config::ExperimentConfig& config, std::uint64_t seed,
                               const mdgps::MdgpsRun::Callback& on_iteration);

}  // namespace gps::imitation
