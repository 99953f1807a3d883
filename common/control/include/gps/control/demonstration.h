#pragma once

// Demonstrations and demonstration-based sub-policies (docs/quadcopter.md "Demonstrations" and
// after; thesis paper III.C/III.D, eqs. 18–20): closed-loop rollouts of any policy on the
// simplified plant, the four kinds of initial sub-policy (high quality, target offset, squiggly,
// random), the ridge-regression linearisation of a demonstration into a TVLG policy, the seeded
// initial conditions, and the trajectory cost as reported.
//
// Randomness: every draw comes from a gps::RandomStream(seed, DemoStreamName(purpose, condition,
// rollout)), so a result depends only on (settings, seed, condition): same seed → same bits.

#include <cstdint>
#include <functional>
#include <string>
#include <string_view>
#include <vector>

#include <Eigen/Core>

#include "gps/base/random.h"
#include "gps/control/tilt_controller.h"
#include "gps/sim/quadcopter.h"
#include "gps/traj/linear_gaussian.h"

namespace gps::control {

/// Horizon of the experiments: T = 80 steps of dt = 0.03 s (thesis C.1).
inline constexpr int kDefaultHorizon = 80;

/// A policy: the action u = [F, Mx, My, Mz] it commands at state x and step t (0-based). The plant
/// clamps it; the policy need not.
using PolicyFunction = std::function<sim::Action(const sim::State& x, int t)>;

/// One closed-loop rollout of T steps.
struct Rollout {
  /// (T+1) × 13: row t is x_t, t = 0..T.
  Eigen::MatrixXd X;
  /// T × 4: row t is the commanded action = policy output + injected input noise, i.e. what the
  /// plant received before its clamp (docs/quadcopter.md "Input limits": the unclamped action).
  Eigen::MatrixXd U;
  /// T × 4: row t is the policy's unmodified output π(x_t, t) (equal to U without input noise).
  Eigen::MatrixXd U_policy;
  /// T+1: ‖p_t − p*‖ for t = 0..T (for the distance–time figures).
  Eigen::VectorXd target_distance;
  /// The target p* the distances and costs refer to.
  Eigen::Vector3d target = Eigen::Vector3d::Zero();

  int T() const { return static_cast<int>(U.rows()); }
  /// Reported cost: mean over the T steps t = 0..T−1 of ℓ(x_t) (docs/quadcopter.md
  /// "Conditions and cost").
  double Cost() const;
  /// Thesis fig. 3: ‖p_t − p*‖ > 6 m at any step t = 0..T−1.
  bool Unstable() const;
};

/// T × 4 matrix of independent N(0, variance) input noise, drawn row by row from `stream`.
/// REQUIRES: T ≥ 0, variance ≥ 0.
Eigen::MatrixXd DrawInputNoise(int T, double variance, RandomStream& stream);

/// Flies `policy` for T steps from x0 on `plant`. `input_noise` is either empty (no noise) or
/// T × 4; row t is added to the policy's output inside the loop before the plant acts, so the noise
/// is fed back through the dynamics. The loop itself does not allocate (outputs are sized first).
/// REQUIRES: T ≥ 1.
Rollout RunRollout(const sim::SimplifiedQuadcopter& plant, const PolicyFunction& policy,
                   const sim::State& x0, int T, const Eigen::Vector3d& target,
                   const Eigen::Ref<const Eigen::MatrixXd>& input_noise = Eigen::MatrixXd());

/// Per-step cost ℓ(x) = (1/3)‖p − p*‖² (paper III.A; docs/quadcopter.md "Conditions and cost").
double StepCost(const sim::State& x, const Eigen::Vector3d& target);
/// Mean of ℓ over the rows of `states` (N × 13, one state per row), e.g. TrajectorySamples::X[n].
double TrajectoryCost(const Eigen::Ref<const Eigen::MatrixXd>& states,
                      const Eigen::Vector3d& target);
/// True if any row of `states` is farther than sim::kUnstableDistance_m from the target.
bool IsUnstable(const Eigen::Ref<const Eigen::MatrixXd>& states, const Eigen::Vector3d& target);

/// Rollouts as MD-GPS samples: X[n] = rows 0..T−1 of the states, U[n] = the commanded actions.
/// REQUIRES: all rollouts have the same T ≥ 1; at least one rollout.
traj::TrajectorySamples ToSamples(const std::vector<Rollout>& rollouts);

// ---- policies -------------------------------------------------------------------------------

/// The demonstrator flying to p_ref, ignoring t.
PolicyFunction ControllerPolicy(const TiltPrioritizedController& controller,
                                const Eigen::Vector3d& p_ref);
/// Constant hover thrust (m g, 0, 0, 0): holds a level body at rest, no feedback.
PolicyFunction HoverPolicy(const sim::QuadcopterParams& params);
/// The zero action (free fall).
PolicyFunction ZeroPolicy();
/// The mean K_t x + k_t of a TVLG policy with dX = 13, dU = 4 (the policy is copied).
/// REQUIRES (at call): 0 ≤ t < policy.T().
PolicyFunction LinearGaussianMeanPolicy(const traj::LinearGaussianPolicy& policy);

// ---- initial conditions (docs/quadcopter.md "Conditions and cost") --------------------------

/// `count` positions uniform in [−2, 2]³ from RandomStream(seed, stream), x, y, z per position in
/// order. Streams: "conditions" for the 4 training conditions, "test_conditions" for the 8 held-out
/// ones. The conditions start at rest, level, at these positions (sim::StateAtRest).
std::vector<Eigen::Vector3d> InitialPositions(std::uint64_t seed, int count,
                                              std::string_view stream);

/// Stream name "demo/<purpose>/<condition>" (rollout < 0) or
/// "demo/<purpose>/<condition>/<rollout>". Purposes used here: "squiggly" (noise of a squiggly
/// nominal), "regression" (the linearisation rollouts), "random_subpolicy" (feed-forward of the
/// random sub-policy).
std::string DemoStreamName(std::string_view purpose, int condition, int rollout = -1);

// ---- demonstrations (docs/quadcopter.md "Demonstrations") -----------------------------------

enum class DemoKind {
  kHighQuality,   ///< the controller in closed loop with the plant
  kTargetOffset,  ///< the controller given p_ref = p* + d·(1, 1, 1)
  kSquiggly,      ///< the controller with input noise inside the loop (SquigglyNoise)
  kRandom,        ///< not a demonstration: zero gains, feed-forward ~ N(0, σ²_init I₄) per step
};

/// The two readings of the thesis's squiggly "input-noise variance" s (paper III.F; 7.5 and 15.0).
enum class SquigglyNoise {
  /// s is the smoothing parameter of the reference implementation's noise generator (its agent
  /// setting `smooth_noise_var`, passed to the Gaussian filter as σ in time steps): white N(0, 1)
  /// per step and input, filtered in time with σ = s steps, renormalised to unit variance per
  /// input, scaled by `squiggly_std`. Slow, wandering deviations around the nominal path.
  kSmoothed,
  /// The literal reading: N(0, s·I₄) per step.
  kWhite,
};

/// Which demonstration initialises the sub-policies (and, elsewhere, generates pre-training data).
struct DemoSpec {
  DemoKind kind = DemoKind::kHighQuality;
  double target_offset_m = 0.0;  ///< d (kTargetOffset; 0.25 and 1.0 in the thesis)
  double noise_variance = 0.0;   ///< s (kSquiggly; 7.5 and 15.0 in the thesis), read per `squiggly`
  SquigglyNoise squiggly = SquigglyNoise::kSmoothed;
  /// Standard deviation per input of the smoothed squiggly noise (kSmoothed): the square root of
  /// the thesis's initial sub-policy variance 1e-2 (appendix C.2).
  double squiggly_std = 0.1;
  /// The demonstrator's gains; `smooth` is the default (docs/reproduction.md says why).
  ControllerGains gains = ControllerGains::Smooth();

  /// False (with the reason in *why if non-null) if d, s or squiggly_std is negative or not finite,
  /// or a smoothed squiggly spec has s = 0 (a filter needs σ > 0).
  bool IsValid(std::string* why = nullptr) const;
};

/// The controller's p_ref for this demonstration: target + d·(1, 1, 1) for kTargetOffset, else
/// target.
Eigen::Vector3d ControllerTarget(const DemoSpec& spec, const Eigen::Vector3d& target);

/// A demonstration from one condition: its nominal trajectory (x̄_t, ū_t) and how it was made.
/// The nominal of kHighQuality and kTargetOffset is the noise-free closed loop. The nominal of
/// kSquiggly is ONE noisy rollout (paper III.F): its noise, drawn from DemoStreamName("squiggly",
/// condition) (SquigglyInputNoise), is kept in `nominal_noise`, and ū_t = nominal.U is the noisy action the plant
/// received (before the clamp), so following ū_t from x_0 open loop reproduces x̄ exactly.
struct Demonstration {
  DemoSpec spec;
  Eigen::Vector3d controller_target = Eigen::Vector3d::Zero();  ///< p_ref given to the controller
  Eigen::MatrixXd nominal_noise;  ///< T × 4 input noise of the nominal (zero unless kSquiggly)
  Rollout nominal;                ///< x̄_t = nominal.X row t, ū_t = nominal.U row t
};

/// The T × 4 input noise of a squiggly nominal, drawn from `stream`: white N(0, s) per step
/// (kWhite), or SquigglyNoise::kSmoothed's filtered noise. REQUIRES: spec.IsValid(), T ≥ 1.
Eigen::MatrixXd SquigglyInputNoise(const DemoSpec& spec, int T, RandomStream& stream);

/// Runs the demonstration of `spec` from x0 for T steps toward `target`.
/// REQUIRES: spec.kind != kRandom, spec.IsValid(), T ≥ 1. Throws std::invalid_argument otherwise.
Demonstration MakeDemonstration(const DemoSpec& spec, const sim::SimplifiedQuadcopter& plant,
                                const sim::State& x0, int T, const Eigen::Vector3d& target,
                                std::uint64_t seed, int condition);

/// Direction of the eq. 20 exploration-variance schedule.
enum class VarianceScheduleDirection {
  kAsPrinted,  ///< σ_t² = σ² / exp((T−1−t) δ): grows by e^{d_σ} from t = 0 to T−1 (the default)
  kReversed,  ///< σ_t² = σ² / exp(t δ): shrinks by e^{d_σ} (the text's stated purpose)
};

/// Settings of the demonstration-based and random sub-policies (docs/quadcopter.md "Sub-policies
/// from demonstrations", thesis C.2): demonstrations.* of proto/experiment.proto under the
/// schema's names. No defaults here: the schema holds them (mdgps::DefaultOptions().sub_policy); a
/// default-constructed struct fails IsValid.
struct SubPolicyOptions {
  int regression_rollouts{};           ///< noisy rollouts per condition for the regression
  double regression_noise_variance{};  ///< input-noise variance of those rollouts
  double ridge_lambda{};               ///< Tikhonov λ (absolute, added to every state)
  /// Optional scale-relative Tikhonov term (not in the thesis, not a setting; 0 = off, what
  /// FromConfig fills): state j's diagonal gets λ + ridge_lambda_relative·(X̃ᵀX̃)_jj, i.e. a ridge
  /// on standardised states. For the sub-policy study (tests/control).
  double ridge_lambda_relative{};
  /// Optional pooling (not in the thesis, not a setting; 0 = off, what FromConfig fills): the
  /// gains of step t are fitted on steps max(0, t−w)..min(T−1, t+w), each centred at its own step
  /// mean (one K_t, per-step intercepts). Sums over the pooled steps, so λ weighs relatively less
  /// when w > 0.
  int pooling_half_width{};
  double sub_policy_variance{};  ///< σ² of eq. 20; also σ²_init of the random sub-policy
  double variance_discount{};    ///< d_σ of eq. 20 ("initial variance discount")
  VarianceScheduleDirection schedule_direction{};

  /// False (with the reason in *why) unless rollouts ≥ 2, variances > 0, λ > 0, relative λ ≥ 0,
  /// pooling width ≥ 0, d_σ ≥ 0.
  bool IsValid(std::string* why = nullptr) const;
};

/// σ_t² for t = 0..T−1 (thesis eq. 20): σ_t² = σ² / exp((T−1−t) δ), δ = d_σ / (T−1) (δ = 0 if
/// T = 1), or σ² / exp(t δ) reversed. REQUIRES: T ≥ 1.
std::vector<double> VarianceSchedule(int T, double variance, double discount,
                                     VarianceScheduleDirection direction);

/// The `regression_rollouts` closed-loop rollouts of the demonstration's controller from x̄_0 that
/// LinearizeDemonstration regresses on: rollout n's input noise is the nominal's plus fresh
/// N(0, regression_noise_variance I₄) from DemoStreamName("regression", condition, n).
/// REQUIRES: options.IsValid(); throws std::invalid_argument otherwise.
std::vector<Rollout> RegressionRollouts(const Demonstration& demo,
                                        const sim::SimplifiedQuadcopter& plant,
                                        const SubPolicyOptions& options, std::uint64_t seed,
                                        int condition);

/// The feedback gains K_t (4 × 13, t = 0..T−1) of the ridge regression of rollouts[n].U_policy row
/// t on rollouts[n].X row t (options: ridge_lambda, ridge_lambda_relative, pooling_half_width; see
/// LinearizeDemonstration). REQUIRES: options.IsValid() (throws std::invalid_argument otherwise),
/// ≥ 2 rollouts of equal T ≥ 1.
std::vector<Eigen::MatrixXd> RegressFeedbackGains(const std::vector<Rollout>& rollouts,
                                                  const SubPolicyOptions& options);

/// The TVLG sub-policy p(u|x) = N(ū_t + K_t (x − x̄_t), σ_t² I) of a demonstration (thesis eqs.
/// 18–20), stored as K_t x + k_t with k_t = ū_t − K_t x̄_t. K_t is the ridge regression, per t, of
/// the controller's unmodified outputs on the states of `regression_rollouts` rollouts whose input
/// noise is the nominal's (zero unless squiggly) plus fresh N(0, regression_noise_variance I₄) from
/// DemoStreamName("regression", condition, n): centred at the sample means, intercept unpenalised,
/// K_tᵀ = (X̃ᵀX̃ + λI)⁻¹ X̃ᵀỸ with sums (not averages) over the rollouts. Directions of the state the
/// noise never excites (all of them at t = 0, where every rollout starts at x_0) get K ≈ 0.
/// REQUIRES: options.IsValid(); throws std::invalid_argument otherwise.
traj::LinearGaussianPolicy LinearizeDemonstration(const Demonstration& demo,
                                                  const sim::SimplifiedQuadcopter& plant,
                                                  const SubPolicyOptions& options,
                                                  std::uint64_t seed, int condition);

/// The random sub-policy: K_t = 0, k_t ~ N(0, σ²_init I₄) per step from
/// DemoStreamName("random_subpolicy", condition), C_t = σ²_init I₄. Throws std::invalid_argument
/// unless T ≥ 1 and σ²_init > 0.
traj::LinearGaussianPolicy RandomSubPolicy(int T, double initial_variance, std::uint64_t seed,
                                           int condition);

/// The initial sub-policy of one condition for `spec`: RandomSubPolicy for kRandom (σ²_init =
/// options.sub_policy_variance), otherwise LinearizeDemonstration(MakeDemonstration(...)).
traj::LinearGaussianPolicy MakeSubPolicy(const DemoSpec& spec, const SubPolicyOptions& options,
                                         const sim::SimplifiedQuadcopter& plant,
                                         const sim::State& x0, int T, const Eigen::Vector3d& target,
                                         std::uint64_t seed, int condition);

}  // namespace gps::control
