#include "gps/control/demonstration.h"

#include <algorithm>
#include <cmath>
#include <memory>
#include <stdexcept>
#include <utility>

#include <Eigen/Cholesky>

#include "gps/base/check.h"
#include "gps/base/smoothed_noise.h"

namespace gps::control {

using Eigen::MatrixXd;
using Eigen::Vector3d;
using Eigen::VectorXd;
using sim::kActionDim;
using sim::kStateDim;

namespace {

double SquaredDistance(const Eigen::Ref<const MatrixXd>& states, int row, const Vector3d& target) {
  return (states.row(row).segment<3>(sim::StateIndex::kPosition).transpose() - target)
      .squaredNorm();
}

}  // namespace

// ---- rollouts -----------------------------------------------------------------------------------

double Rollout::Cost() const { return TrajectoryCost(X.topRows(T()), target); }

bool Rollout::Unstable() const { return IsUnstable(X.topRows(T()), target); }

MatrixXd DrawInputNoise(int T, double variance, RandomStream& stream) {
  GPS_DEMAND(T >= 0 && variance >= 0.0);
  MatrixXd noise(T, kActionDim);
  const double sd = std::sqrt(variance);
  // Row by row, so that the noise of step t does not depend on T.
  for (int t = 0; t < T; ++t) {
    for (int i = 0; i < kActionDim; ++i) noise(t, i) = sd * stream.Normal();
  }
  return noise;
}

Rollout RunRollout(const sim::SimplifiedQuadcopter& plant, const PolicyFunction& policy,
                   const sim::State& x0, int T, const Vector3d& target,
                   const Eigen::Ref<const MatrixXd>& input_noise) {
  GPS_DEMAND(T >= 1);
  const bool noisy = input_noise.size() > 0;
  GPS_DEMAND(!noisy || (input_noise.rows() == T && input_noise.cols() == kActionDim));
  Rollout r;
  r.X.resize(T + 1, kStateDim);
  r.U.resize(T, kActionDim);
  r.U_policy.resize(T, kActionDim);
  r.target_distance.resize(T + 1);
  r.target = target;

  sim::State x = x0;
  for (int t = 0; t < T; ++t) {
    r.X.row(t) = x.transpose();
    r.target_distance(t) = (x.segment<3>(sim::StateIndex::kPosition) - target).norm();
    const sim::Action u_policy = policy(x, t);
    sim::Action u = u_policy;
    if (noisy) u += input_noise.row(t).transpose();
    r.U_policy.row(t) = u_policy.transpose();
    r.U.row(t) = u.transpose();
    x = plant.Step(x, u);  // the plant clamps u
  }
  r.X.row(T) = x.transpose();
  r.target_distance(T) = (x.segment<3>(sim::StateIndex::kPosition) - target).norm();
  return r;
}

double StepCost(const sim::State& x, const Vector3d& target) {
  // Paper III.A: mean over the three axes of the squared position error (docs/quadcopter.md
  // "Conditions and cost").
  return (x.segment<3>(sim::StateIndex::kPosition) - target).squaredNorm() / 3.0;
}

double TrajectoryCost(const Eigen::Ref<const MatrixXd>& states, const Vector3d& target) {
  GPS_DEMAND(states.cols() == kStateDim && states.rows() > 0);
  double sum = 0.0;
  for (int t = 0; t < states.rows(); ++t) sum += SquaredDistance(states, t, target) / 3.0;
  return sum / static_cast<double>(states.rows());
}

bool IsUnstable(const Eigen::Ref<const MatrixXd>& states, const Vector3d& target) {
  GPS_DEMAND(states.cols() == kStateDim);
  const double limit_sq = sim::kUnstableDistance_m * sim::kUnstableDistance_m;
  for (int t = 0; t < states.rows(); ++t) {
    if (SquaredDistance(states, t, target) > limit_sq) return true;
  }
  return false;
}

traj::TrajectorySamples ToSamples(const std::vector<Rollout>& rollouts) {
  GPS_DEMAND(!rollouts.empty());
  const int T = rollouts.front().T();
  GPS_DEMAND(T >= 1);
  traj::TrajectorySamples samples(static_cast<int>(rollouts.size()), T, kStateDim, kActionDim);
  for (int n = 0; n < samples.N(); ++n) {
    GPS_DEMAND(rollouts[n].T() == T);
    samples.X[n] = rollouts[n].X.topRows(T);
    samples.U[n] = rollouts[n].U;
  }
  return samples;
}

// ---- policies -----------------------------------------------------------------------------------

PolicyFunction ControllerPolicy(const TiltPrioritizedController& controller,
                                const Vector3d& p_ref) {
  return [controller, p_ref](const sim::State& x, int) { return controller.Compute(x, p_ref); };
}

PolicyFunction HoverPolicy(const sim::QuadcopterParams& params) {
  const sim::Action hover(params.mass_kg * params.gravity_mps2, 0.0, 0.0, 0.0);
  return [hover](const sim::State&, int) { return hover; };
}

PolicyFunction ZeroPolicy() {
  return [](const sim::State&, int) { return sim::Action::Zero().eval(); };
}

PolicyFunction LinearGaussianMeanPolicy(const traj::LinearGaussianPolicy& policy) {
  GPS_DEMAND(policy.dX() == kStateDim && policy.dU() == kActionDim);
  // Shared so that copies of the std::function do not copy the T gain matrices.
  auto shared = std::make_shared<const traj::LinearGaussianPolicy>(policy);
  return [shared](const sim::State& x, int t) {
    GPS_DEMAND(t >= 0 && t < shared->T());
    sim::Action u;
    u.noalias() = shared->K[t] * x;  // into fixed-size storage: no temporary
    u += shared->k[t];
    return u;
  };
}

// ---- initial conditions -------------------------------------------------------------------------

std::vector<Vector3d> InitialPositions(std::uint64_t seed, int count, std::string_view stream) {
  GPS_DEMAND(count >= 0);
  RandomStream rng(seed, stream);
  std::vector<Vector3d> positions(count);
  for (Vector3d& p : positions) {
    const double x = rng.Uniform(-2.0, 2.0);
    const double y = rng.Uniform(-2.0, 2.0);
    const double z = rng.Uniform(-2.0, 2.0);
    p = Vector3d(x, y, z);
  }
  return positions;
}

std::string DemoStreamName(std::string_view purpose, int condition, int rollout) {
  // Appends rather than operator+ on temporaries, which trips GCC 12's -Wrestrict false positive.
  std::string name = "demo/";
  name.append(purpose).append(1, '/').append(std::to_string(condition));
  if (rollout >= 0) name.append(1, '/').append(std::to_string(rollout));
  return name;
}

// ---- demonstrations -----------------------------------------------------------------------------

bool DemoSpec::IsValid(std::string* why) const {
  auto fail = [why](const char* reason) {
    if (why != nullptr) *why = reason;
    return false;
  };
  if (!std::isfinite(target_offset_m) || target_offset_m < 0.0)
    return fail("demonstration target offset must be finite and >= 0");
  if (!std::isfinite(noise_variance) || noise_variance < 0.0)
    return fail("demonstration noise variance must be finite and >= 0");
  if (!std::isfinite(squiggly_std) || squiggly_std < 0.0)
    return fail("squiggly noise std must be finite and >= 0");
  if (kind == DemoKind::kSquiggly && squiggly == SquigglyNoise::kSmoothed &&
      !(noise_variance > 0.0))
    return fail("smoothed squiggly noise needs a smoothing parameter s > 0");
  return true;
}

Vector3d ControllerTarget(const DemoSpec& spec, const Vector3d& target) {
  if (spec.kind == DemoKind::kTargetOffset) return target + spec.target_offset_m * Vector3d::Ones();
  return target;
}

MatrixXd SquigglyInputNoise(const DemoSpec& spec, int T, RandomStream& stream) {
  std::string why;
  if (!spec.IsValid(&why)) throw std::invalid_argument(why);
  if (spec.squiggly == SquigglyNoise::kWhite) return DrawInputNoise(T, spec.noise_variance, stream);
  // The reference's generate_noise with smooth_noise_var = s: filter σ = s steps, 4σ truncation,
  // 'reflect' boundary, unit variance per input afterwards; then the per-input scale. A fixed
  // shape, not the exploration noise's noise.* settings.
  constexpr double kSquigglyTruncateSigmas = 4.0;
  NoiseOptions shape;
  shape.smooth = true;
  shape.smooth_sigma_steps = spec.noise_variance;
  shape.renormalise = true;
  shape.truncate_sigmas = kSquigglyTruncateSigmas;
  NoiseGenerator generator(T, kActionDim, shape);
  MatrixXd noise(T, kActionDim);
  generator.Generate(&stream, noise);
  return spec.squiggly_std * noise;
}

Demonstration MakeDemonstration(const DemoSpec& spec, const sim::SimplifiedQuadcopter& plant,
                                const sim::State& x0, int T, const Vector3d& target,
                                std::uint64_t seed, int condition) {
  std::string why;
  if (!spec.IsValid(&why)) throw std::invalid_argument(why);
  if (spec.kind == DemoKind::kRandom)
    throw std::invalid_argument("the random sub-policy is not a demonstration");
  if (T < 1) throw std::invalid_argument("demonstration horizon must be >= 1");

  Demonstration demo;
  demo.spec = spec;
  demo.controller_target = ControllerTarget(spec, target);
  if (spec.kind == DemoKind::kSquiggly) {
    RandomStream noise(seed, DemoStreamName("squiggly", condition));
    demo.nominal_noise = SquigglyInputNoise(spec, T, noise);
  } else {
    demo.nominal_noise = MatrixXd::Zero(T, kActionDim);
  }
  const TiltPrioritizedController controller(spec.gains, plant.params());
  demo.nominal = RunRollout(plant, ControllerPolicy(controller, demo.controller_target), x0, T,
                            target, demo.nominal_noise);
  return demo;
}

bool SubPolicyOptions::IsValid(std::string* why) const {
  auto fail = [why](const char* reason) {
    if (why != nullptr) *why = reason;
    return false;
  };
  if (regression_rollouts < 2) return fail("regression_rollouts must be >= 2");
  if (!(regression_noise_variance > 0.0)) return fail("regression_noise_variance must be > 0");
  if (!(ridge_lambda > 0.0)) return fail("ridge_lambda must be > 0");
  if (!(ridge_lambda_relative >= 0.0) || !std::isfinite(ridge_lambda_relative))
    return fail("ridge_lambda_relative must be finite and >= 0");
  if (pooling_half_width < 0) return fail("pooling_half_width must be >= 0");
  if (!(sub_policy_variance > 0.0)) return fail("sub_policy_variance must be > 0");
  if (!(variance_discount >= 0.0) || !std::isfinite(variance_discount))
    return fail("variance_discount must be finite and >= 0");
  return true;
}

std::vector<double> VarianceSchedule(int T, double variance, double discount,
                                     VarianceScheduleDirection direction) {
  GPS_DEMAND(T >= 1);
  // Thesis eq. 20 with k = t + 1, K = T: σ_t² = σ² / exp((T − 1 − t) δ), δ = d_σ / (T − 1).
  const double delta = T > 1 ? discount / (T - 1) : 0.0;
  std::vector<double> schedule(T);
  for (int t = 0; t < T; ++t) {
    const int steps = direction == VarianceScheduleDirection::kAsPrinted ? T - 1 - t : t;
    schedule[t] = variance / std::exp(steps * delta);
  }
  return schedule;
}

std::vector<Rollout> RegressionRollouts(const Demonstration& demo,
                                        const sim::SimplifiedQuadcopter& plant,
                                        const SubPolicyOptions& options, std::uint64_t seed,
                                        int condition) {
  std::string why;
  if (!options.IsValid(&why)) throw std::invalid_argument(why);
  const Rollout& nominal = demo.nominal;
  const int T = nominal.T();
  const TiltPrioritizedController controller(demo.spec.gains, plant.params());
  const PolicyFunction policy = ControllerPolicy(controller, demo.controller_target);
  const sim::State x0 = nominal.X.row(0).transpose();
  // Thesis III.C: rollouts near the nominal, input noise in the loop, the controller's unmodified
  // outputs stored with the visited states. A squiggly nominal keeps its own noise underneath.
  std::vector<Rollout> rollouts;
  rollouts.reserve(options.regression_rollouts);
  for (int n = 0; n < options.regression_rollouts; ++n) {
    RandomStream stream(seed, DemoStreamName("regression", condition, n));
    const MatrixXd noise =
        demo.nominal_noise + DrawInputNoise(T, options.regression_noise_variance, stream);
    rollouts.push_back(RunRollout(plant, policy, x0, T, nominal.target, noise));
  }
  return rollouts;
}

std::vector<MatrixXd> RegressFeedbackGains(const std::vector<Rollout>& rollouts,
                                           const SubPolicyOptions& options) {
  std::string why;
  if (!options.IsValid(&why)) throw std::invalid_argument(why);
  const int N = static_cast<int>(rollouts.size());
  GPS_DEMAND(N >= 2);
  const int T = rollouts.front().T();
  GPS_DEMAND(T >= 1);
  for (const Rollout& r : rollouts) GPS_DEMAND(r.T() == T);
  const int w = options.pooling_half_width;

  std::vector<MatrixXd> K(T);
  MatrixXd Xc(N, kStateDim), Yc(N, kActionDim);
  MatrixXd gram(kStateDim, kStateDim), cross(kStateDim, kActionDim);
  Eigen::LLT<MatrixXd> llt(kStateDim);
  for (int t = 0; t < T; ++t) {
    gram.setZero();
    cross.setZero();
    for (int s = std::max(0, t - w); s <= std::min(T - 1, t + w); ++s) {
      for (int n = 0; n < N; ++n) {
        Xc.row(n) = rollouts[n].X.row(s);
        Yc.row(n) = rollouts[n].U_policy.row(s);
      }
      // Centre each step at its own mean, so the unpenalised per-step intercept drops out of the
      // ridge problem.
      const VectorXd x_mean = Xc.colwise().mean().transpose();
      const VectorXd y_mean = Yc.colwise().mean().transpose();
      Xc.rowwise() -= x_mean.transpose();
      Yc.rowwise() -= y_mean.transpose();
      gram.noalias() += Xc.transpose() * Xc;
      cross.noalias() += Xc.transpose() * Yc;
    }
    // Tikhonov λ (thesis III.C), optionally plus a part relative to each state's spread.
    const VectorXd ridge = options.ridge_lambda_relative * gram.diagonal();
    gram.diagonal().array() += options.ridge_lambda + ridge.array();
    llt.compute(gram);
    GPS_DEMAND(llt.info() == Eigen::Success);  // SPD by construction (λ > 0)
    llt.solveInPlace(cross);                   // cross = K_tᵀ = (X̃ᵀX̃ + Λ)⁻¹ X̃ᵀỸ
    K[t] = cross.transpose();
  }
  return K;
}

traj::LinearGaussianPolicy LinearizeDemonstration(const Demonstration& demo,
                                                  const sim::SimplifiedQuadcopter& plant,
                                                  const SubPolicyOptions& options,
                                                  std::uint64_t seed, int condition) {
  const std::vector<Rollout> rollouts = RegressionRollouts(demo, plant, options, seed, condition);
  std::vector<MatrixXd> K = RegressFeedbackGains(rollouts, options);
  const Rollout& nominal = demo.nominal;
  const int T = nominal.T();
  traj::LinearGaussianPolicy result(T, kStateDim, kActionDim);
  const std::vector<double> variance = VarianceSchedule(
      T, options.sub_policy_variance, options.variance_discount, options.schedule_direction);
  for (int t = 0; t < T; ++t) {
    result.K[t] = std::move(K[t]);
    // Thesis eqs. 18–19: mean ū_t + K_t (x − x̄_t) = K_t x + k_t.
    const sim::State x_bar = nominal.X.row(t).transpose();
    result.k[t] = nominal.U.row(t).transpose() - result.K[t] * x_bar;
    result.cov[t] = variance[t] * MatrixXd::Identity(kActionDim, kActionDim);  // eq. 20
  }
  return result;
}

traj::LinearGaussianPolicy RandomSubPolicy(int T, double initial_variance, std::uint64_t seed,
                                           int condition) {
  if (T < 1) throw std::invalid_argument("random sub-policy horizon must be >= 1");
  if (!(initial_variance > 0.0))
    throw std::invalid_argument("random sub-policy variance must be > 0");
  traj::LinearGaussianPolicy result(T, kStateDim, kActionDim, initial_variance);
  RandomStream stream(seed, DemoStreamName("random_subpolicy", condition));
  const double sd = std::sqrt(initial_variance);
  for (int t = 0; t < T; ++t) {
    for (int i = 0; i < kActionDim; ++i) result.k[t](i) = sd * stream.Normal();
  }
  return result;
}

traj::LinearGaussianPolicy MakeSubPolicy(const DemoSpec& spec, const SubPolicyOptions& options,
                                         const sim::SimplifiedQuadcopter& plant,
                                         const sim::State& x0, int T, const Vector3d& target,
                                         std::uint64_t seed, int condition) {
  if (spec.kind == DemoKind::kRandom)
    return RandomSubPolicy(T, options.sub_policy_variance, seed, condition);
  return LinearizeDemonstration(MakeDemonstration(spec, plant, x0, T, target, seed, condition),
                                plant, options, seed, condition);
}

}  // namespace gps::control
