#pragma once

// One MD-GPS training run of one seed (docs/algorithm.md, docs/quadcopter.md, docs/experiments.md;
// thesis algorithm 1; reference `AlgorithmMDGPS.iteration`). Iterations are counted from 1. Each
// iteration runs, in the reference's order (docs/algorithm.md "One iteration"):
//   1. sample N trajectories per condition (sub-policies p_i or π_θ, "Training structure"),
//   2. evaluate their cost and the averaged quadratic expansion (normal or demonstration-based cost),
//   3. fit the dynamics (prior buffer + GMM refit, then the per-step NIW fit and x0),
//   4. linearise π_θ around the current samples (policy prior buffer + GMM, per-step fit) → π̄_i,
//   5. from iteration 2 on, adapt the step multiplier (rule global | classic | laplace),
//   6. C-step per condition: KL(p ‖ anchor) ≤ ε = kl_step·step_mult·T, η carried over,
//   7. S-step (if the iteration is in the supervised window),
//   8. shift current → previous (the new sub-policy becomes the next sampling/anchor sub-policy),
// then a noise-free evaluation of π_θ from the training and held-out conditions.
// Before iteration 1: the initial sub-policies (demonstration or random), and optionally the
// pre-training of the dynamics prior and of π_θ on rollouts of a generating policy.
//
// Results are values: each completed iteration is passed to a callback as an IterationReport; the
// numerics never log. A numerical failure ends the run with a RunStatus naming iteration, condition
// and phase. Every random draw comes from a gps::RandomStream named after its purpose, so a run
// depends only on (options, seed): two runs give bit-identical reports (apart from wall times).

#include <array>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "gps/base/iteration_window.h"
#include "gps/base/status.h"
#include "gps/control/demonstration.h"
#include "gps/dynamics/dynamics_fit.h"
#include "gps/dynamics/gmm_prior.h"
#include "gps/dynamics/policy_fit.h"
#include "gps/mdgps/sampler.h"
#include "gps/policy/global_policy.h"
#include "gps/sim/quadcopter.h"
#include "gps/sim/rotor_quadcopter.h"
#include "gps/traj/c_step.h"
#include "gps/traj/step_size.h"

namespace gps::config {
class ExperimentConfig;  // proto/experiment.proto; only from_config.cc includes the generated code
}  // namespace gps::config

namespace gps::mdgps {

/// Iterations first..last (1-based, inclusive). first = 0: never; last = 0: through the end
/// (same convention as config.IterationWindow).
/// No default: {0, 0} (never) until filled from the schema.
struct IterationWindow {
  int first{};
  int last{};
  bool Contains(int iteration) const { return InIterationWindow(first, last, iteration); }
};

/// A demonstration or the random initialisation (docs/quadcopter.md "Demonstrations").
struct DemonstrationSource {
  control::DemoSpec spec;    ///< kind, target offset d, squiggly variance s, controller gains
  double random_variance{};  ///< σ²_init of the random sub-policy (kind == kRandom)
};

/// The step-size rule (docs/algorithm.md "Step size").
enum class StepRule {
  kGlobal,   ///< paper eq. 17, per condition; actual from the new global-policy linearisation
  kClassic,  ///< eq. 5.20, per condition; actual from the previous sub-policy
  kLaplace,  ///< the code the thesis ran: one multiplier from condition-averaged estimates (default)
};

/// How a run whose windows sample or anchor on π_θ in iteration 1 (vanilla MD-GPS) starts.
enum class FirstIteration {
  /// The reference implementation's start (its gps_main samples π_θ only after the first
  /// iteration; AlgorithmMDGPS trains π_θ on the initial sub-policies before its first
  /// linearisation): iteration 1 samples the sub-policies and runs a catch-up S-step on them —
  /// targets and precisions of the initial sub-policies at the sampled states — before π_θ is
  /// linearised; the anchor of iteration 1 stays as configured.
  kSubPoliciesThenCatchUp,
  /// The windows as written, in iteration 1 too (an untrained π_θ may fly first).
  kAsConfigured,
};

/// Everything one run needs besides the seed. FromConfig() maps an ExperimentConfig onto it; the
/// defaults are the schema's (proto/experiment.proto; thesis table 4, appendix C), through
/// DefaultOptions(). No defaults here: a default-constructed struct is all zeros (every member
/// value-initialised) and fails IsValid. Fields a nested schema message holds are flattened
/// (`T` = plant.horizon_steps, `conditions` = conditions.training, `pretrain_*` =
/// pretraining.*).
struct MdgpsOptions {
  // Plant, horizon, conditions (docs/quadcopter.md).
  sim::QuadcopterParams plant;
  double dt_s{};
  int substeps{};
  int T{};
  int conditions{};                                  ///< M, training conditions
  int held_out_conditions{};                         ///< for the noise-free evaluation of π_θ
  double position_half_range_m{};                    ///< initial positions uniform in [−r, r]³
  int samples_per_condition{};                       ///< N ≥ 2
  int iterations{};                                  ///< K
  Eigen::Vector3d target = Eigen::Vector3d::Zero();  ///< p* (m); zeroed: Eigen leaves it unset
  double unstable_distance_m{};

  // Initial sub-policies (docs/quadcopter.md "Sub-policies from demonstrations").
  DemonstrationSource sub_policy_source;
  control::SubPolicyOptions sub_policy;

  // Cost: the demonstration-based cost in iterations 1..n (0 = off; thesis RQ6). With random
  // initialisation there is no demonstration and the normal cost is used throughout. Reported
  // sample costs always measure the normal cost (to the target).
  int demonstration_cost_iterations{};

  NoiseOptions noise;

  // Dynamics (step 3) and policy linearisation (step 4).
  dynamics::GmmPriorOptions dynamics_prior;
  dynamics::DynamicsFitOptions dynamics_fit;
  dynamics::GmmPriorOptions policy_prior;
  dynamics::PolicySampleMode policy_sample_mode{};
  dynamics::PolicyFitOptions policy_fit;

  // C-step and step size (step 5–6).
  traj::CStepOptions c_step;
  double eta_initial{};
  StepRule step_rule{};
  traj::StepSizeOptions step;  ///< adaptation factor, step_mult bounds, floor, kl_step
  double initial_step_mult{};

  // S-step (step 7).
  policy::GlobalPolicyOptions policy;

  // Training structure (docs/algorithm.md "Training structure"; appendix C.1).
  IterationWindow supervised;
  IterationWindow anchor_sub_policy;
  IterationWindow sample_sub_policy;
  FirstIteration first_iteration{};

  // Pre-training (paper III.D; appendix C.4, C.5).
  bool pretrain_policy{};
  int pretrain_policy_rollouts{};
  bool pretrain_dynamics{};
  int pretrain_dynamics_rollouts{};
  /// Rolled out with N(0, rollout_noise_variance I) input noise for the pre-training data. A
  /// squiggly source acts as its nominal demonstration: controller output plus the nominal's noise.
  DemonstrationSource generating;
  /// Queried at the visited states for π_θ's targets (rows weighted by the initial sub-policy's
  /// precision C_t⁻¹ at that step).
  DemonstrationSource imitation;
  double rollout_noise_variance{};  ///< pretraining.rollout_noise_variance

  /// True if the options describe a runnable experiment; otherwise false and the reason in `why`.
  bool IsValid(std::string* why) const;
};

/// Maps an ExperimentConfig (unset fields read as their defaults) onto MdgpsOptions.
/// @throws std::invalid_argument for a setting this library cannot run (the rotor plant) or an
/// invalid result.
MdgpsOptions FromConfig(const config::ExperimentConfig& config);
/// The schema's defaults: FromConfig of an empty ExperimentConfig. The option structs hold no
/// defaults of their own (sweeps/README.md "One definition per setting"); tests, benchmarks and standalone
/// callers start from these.
MdgpsOptions DefaultOptions();
/// Ok if this binary and CPU run every kernel of the configuration's compute.level
/// (gps::CheckComputeLevel); otherwise an error naming the level and what is missing.
Status CheckComputeLevelOf(const config::ExperimentConfig& config);

/// The plant and demonstrator builders that FromConfig and `gpsfarm fly` share. The rotor plant of plant.rotor.* (`gpsfarm fly --plant rotor`; MD-GPS runs on the simplified
/// plant only): its constants, the body model's of plant.* (FromConfig's `plant`), its RK4 step.
struct RotorPlantSettings {
  sim::RotorParams params;
  double integration_step_s = 0.0;  ///< plant.rotor.integration_step_s
};
RotorPlantSettings RotorPlantFromConfig(const config::ExperimentConfig& config);
/// The demonstrator of demonstrator.gains and demonstrator.reference_x_axis.
control::ControllerGains DemonstratorFromConfig(const config::ExperimentConfig& config);

/// Which policy generated an iteration's samples (the last two: the imitation baselines,
/// worker/imitation).
enum class SamplerKind { kSubPolicy, kGlobalPolicy, kDemonstrator, kMixture };
/// What the C-step's KL was measured against (kNone: no C-step, the imitation baselines).
enum class AnchorKind { kPreviousSubPolicy, kGlobalPolicy, kNone };
/// "sub" | "global" | "demonstrator" | "mixture" (as reported and stored)
const char* SamplerKindName(SamplerKind kind);
/// "sub" | "global" | "none"
const char* AnchorKindName(AnchorKind kind);

/// The phases of an iteration, in order, for timings and failure reports.
enum class Phase {
  kSetup,  ///< initial sub-policies and pre-training (before iteration 1)
  kSample,
  kCost,
  kDynamics,
  kPolicyFit,  ///< linearisation of π_θ
  kStepSize,
  kCStep,
  kSStep,
  kEvaluate,  ///< noise-free rollouts of π_θ
};
inline constexpr int kNumPhases = 9;
const char* PhaseName(Phase phase);  ///< "setup", "sample", "cost", ...

/// A noise-free rollout of π_θ.
struct PolicyEvaluation {
  double cost = 0.0;  ///< mean of ℓ over the T steps (to the target)
  bool unstable = false;
  Eigen::VectorXd distance;  ///< T, ‖p_t − p*‖ (m)
};

/// Per condition of one iteration.
struct ConditionReport {
  std::vector<double> sample_costs;   ///< N, reported trajectory cost (mean ℓ to the target)
  std::vector<bool> sample_unstable;  ///< N
  Eigen::MatrixXd sample_distances;   ///< N × T, ‖p_t − p*‖ of every sample (m)
  double step_mult = 1.0;             ///< the multiplier this iteration's C-step used
  double epsilon = 0.0;               ///< ε = kl_step·step_mult·T (nats)
  double eta = 0.0;                   ///< final η of the dual search
  double kl = 0.0;                    ///< achieved KL(p ‖ anchor) (nats)
  /// Step-rule quantities used to set step_mult (cost units, summed over T); NaN in iteration 1.
  double predicted_improvement = 0.0;
  double actual_improvement = 0.0;
  double predicted_cost = 0.0;  ///< C-step's E[Σ ℓ] of the new sub-policy (active cost)
  bool dual_converged = false;  ///< |KL − ε| within tolerance, or constraint inactive
  std::string c_step_status;    ///< traj::CStepStatusName of the result
  int dual_iterations = 0;
  int pd_fixes = 0;          ///< η increases caused by a non-PD Q_uu
  int dynamics_repairs = 0;  ///< jitter retries of the dynamics fit (expected 0)
  PolicyEvaluation policy;   ///< noise-free π_θ (after this iteration's S-step)
};

/// Everything one iteration produced. Units: costs as reported (mean ℓ per step, m²) unless
/// stated; seconds of wall time per phase (the only field that differs between identical runs).
struct IterationReport {
  int iteration = 0;  ///< 1-based
  SamplerKind sampler = SamplerKind::kSubPolicy;
  AnchorKind anchor = AnchorKind::kPreviousSubPolicy;
  bool demonstration_cost = false;  ///< the optimiser used the demonstration-based cost
  /// False for the imitation baselines (worker/imitation): no cost is optimised and no C-step or
  /// step rule runs, so `anchor`, `demonstration_cost` and every ConditionReport field from
  /// step_mult to dynamics_repairs do not apply and are left out of the farm's message.
  bool trajectory_optimisation = true;
  std::vector<ConditionReport> conditions;  ///< M
  int unstable_count = 0;                   ///< unstable samples over all M·N
  bool s_step = false;                      ///< an S-step ran this iteration
  /// A catch-up S-step on the initial sub-policies ran before the linearisation
  /// (FirstIteration::kSubPoliciesThenCatchUp); the S-step losses are those of the main S-step.
  bool catch_up_s_step = false;
  double s_step_loss_before = 0.0;  ///< total S-step loss (data + weight decay), NaN if no S-step
  double s_step_loss_after = 0.0;
  std::vector<PolicyEvaluation> test;  ///< held-out conditions, noise-free π_θ
  /// diag Σ_π after this iteration's S-step: π_θ's exploration variance per action (dU).
  Eigen::VectorXd policy_variance;
  std::array<double, kNumPhases> seconds{};  ///< wall time per Phase (index = enum value)

  /// The M·N sample costs, condition-major (condition m, sample n at m·N + n).
  std::vector<double> SampleCosts() const;
  /// Median of SampleCosts().
  double MedianSampleCost() const;
};

/// What the iteration callback wants next.
enum class IterationAction { kContinue, kStop };

/// How a run ended.
struct RunStatus {
  bool ok = true;
  /// The callback asked to stop (ok stays true; `iteration` is the last completed one).
  bool stopped = false;
  int iteration = 0;   ///< iteration of the failure (0 = setup), or the last completed one
  int condition = -1;  ///< condition of the failure, −1 if none / not condition-specific
  Phase phase = Phase::kSetup;
  std::string message;  ///< "" when ok

  /// "ok after N iterations" or "iteration i, condition m, phase p: message".
  std::string ToString() const;
};

/// One MD-GPS run (one seed). Not thread-safe; owns all per-condition state.
/// Noise-free rollouts of `policy` (π_θ without its noise) from each training and held-out position,
/// into report->conditions[m].policy and report->test: what every algorithm reports beside its
/// samples, with the same purposes and random streams ("eval", "test"), so MD-GPS and the imitation
/// baselines are evaluated alike. REQUIRES report->conditions.size() >= training.size().
void EvaluateNoiseFree(const sim::SimplifiedQuadcopter& plant, const SamplingPolicy& policy,
                       const std::vector<Eigen::Vector3d>& training,
                       const std::vector<Eigen::Vector3d>& held_out,
                       const RolloutSpec& noise_free_spec, std::uint64_t seed, int iteration,
                       IterationReport* report);

class MdgpsRun {
 public:
  /// Called after each completed iteration; kStop ends the run there (Ceres's
  /// IterationCallback pattern), so a caller can stop a run without an exception.
  using Callback = std::function<IterationAction(const IterationReport&)>;

  /// Validates the options (@throws std::invalid_argument) and draws the conditions; the initial
  /// sub-policies and pre-training happen in Run() (their failures are statuses).
  MdgpsRun(const MdgpsOptions& options, std::uint64_t seed);
  ~MdgpsRun();
  MdgpsRun(const MdgpsRun&) = delete;
  MdgpsRun& operator=(const MdgpsRun&) = delete;

  /// Runs setup and options().iterations iterations (or `max_iterations` if > 0 and smaller),
  /// calling `on_iteration` (may be empty) after each completed one. Returns the first failure,
  /// or ok (with `stopped` if the callback returned kStop).
  RunStatus Run(const Callback& on_iteration, int max_iterations = 0);

  const MdgpsOptions& options() const { return options_; }
  std::uint64_t seed() const { return seed_; }
  /// Initial positions of the training and held-out conditions (m).
  const std::vector<Eigen::Vector3d>& training_positions() const { return training_positions_; }
  const std::vector<Eigen::Vector3d>& held_out_positions() const { return held_out_positions_; }
  /// The current sub-policy of condition m (after Run: the last C-step's result).
  const traj::LinearGaussianPolicy& sub_policy(int m) const;
  /// π_θ. REQUIRES: Run() has at least completed setup.
  const policy::GlobalPolicy& global_policy() const;

 private:
  struct Condition;
  struct Impl;
  MdgpsOptions options_;
  std::uint64_t seed_;
  std::vector<Eigen::Vector3d> training_positions_;
  std::vector<Eigen::Vector3d> held_out_positions_;
  std::unique_ptr<Impl> impl_;
};

}  // namespace gps::mdgps
