#include "gps/imitation/imitation.h"

#include <chrono>
#include <cmath>
#include <optional>
#include <stdexcept>

#include "gps/base/check.h"
#include "gps/base/random.h"
#include "gps/mdgps/pretraining.h"
#include "gps/mdgps/sampler.h"
#include "gps/sim/quadcopter.h"

namespace gps::imitation {

namespace {

constexpr int kDX = sim::kStateDim;
constexpr int kDU = sim::kActionDim;

double Seconds(std::chrono::steady_clock::time_point since) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - since).count();
}

std::string StreamName(const char* purpose, int iteration, int condition, int rollout) {
  return std::string(purpose) + "/" + std::to_string(iteration) + "/" + std::to_string(condition) +
         "/" + std::to_string(rollout);
}

}  // namespace

const char* AlgorithmName(Algorithm algorithm) {
  return algorithm == Algorithm::kBc ? "bc" : "dagger";
}

double DaggerBeta(double p, int iteration) {
  GPS_DEMAND(iteration >= 1);
  return iteration == 1 ? 1.0 : std::pow(p, iteration - 1);
}

bool ImitationOptions::IsValid(std::string* why) const {
  const auto fail = [why](const std::string& reason) {
    if (why != nullptr) *why = reason;
    return false;
  };
  std::string reason;
  if (!base.IsValid(&reason)) return fail(reason);
  if (rollouts_per_condition < 1) return fail("rollouts_per_condition must be >= 1");
  if (!(noise_variance >= 0.0) || !std::isfinite(noise_variance)) {
    return fail("noise_variance must be finite and >= 0");
  }
  if (!(beta_decay >= 0.0 && beta_decay <= 1.0)) return fail("beta_decay must lie in [0, 1]");
  return true;
}

struct ImitationRun::Impl {
  using Failure = std::optional<mdgps::RunStatus>;

  Impl(const ImitationOptions& options, std::uint64_t run_seed)
      : o(options),
        b(options.base),
        seed(run_seed),
        plant(b.plant, b.dt_s, b.substeps),
        zero_noise(Eigen::VectorXd::Zero(kDU)),
        data(kDX, kDU, 0) {
    evaluation_spec.T = b.T;
    evaluation_spec.target = b.target;
    evaluation_spec.noise = b.noise;
    evaluation_spec.noisy = false;
    evaluation_spec.unstable_distance_m = b.unstable_distance_m;
    // Rows are weighted as MD-GPS's pre-training weights them: the demonstration sub-policy's
    // eq. 20 precision σ_t⁻² I (docs/quadcopter.md "Sub-policies from demonstrations").
    const std::vector<double> variance =
        control::VarianceSchedule(b.T, b.sub_policy.sub_policy_variance,
                                  b.sub_policy.variance_discount, b.sub_policy.schedule_direction);
    for (double v : variance) precision.push_back(Eigen::MatrixXd::Identity(kDU, kDU) / v);
  }

  static mdgps::RunStatus Fail(int iteration, int condition, mdgps::Phase phase,
                               std::string message) {
    mdgps::RunStatus status;
    status.ok = false;
    status.iteration = iteration;
    status.condition = condition;
    status.phase = phase;
    status.message = std::move(message);
    return status;
  }

  Failure Setup(const std::vector<Eigen::Vector3d>& training) {
    for (int m = 0; m < b.conditions; ++m) {
      const sim::State x0 = sim::StateAtRest(training[m]);
      x0s.push_back(x0);
      demonstrators.push_back(
          o.demonstrator_override
              ? o.demonstrator_override
              : mdgps::SourcePolicy(b.sub_policy_source, plant, x0, b.T, b.target, seed, m));
    }
    RandomStream init_stream(seed, "policy_init");
    global_policy = std::make_unique<policy::GlobalPolicy>(kDX, kDU, b.policy, init_stream);
    policy_ws = global_policy->MakeWorkspace(b.T);
    learner = [this](const sim::State& x, int) {
      sim::Action u;
      global_policy->Act(x, zero_noise, u, policy_ws);
      return u;
    };
    return std::nullopt;
  }

  // The iteration's rollouts and their labels, appended to the data set.
  Failure Sample(int i, mdgps::IterationReport* report) {
    const int M = b.conditions;
    const int R = o.rollouts_per_condition;
    const int T = b.T;
    const double beta = o.algorithm == Algorithm::kBc ? 1.0 : DaggerBeta(o.beta_decay, i);
    const char* noise_purpose = o.algorithm == Algorithm::kBc ? "bc" : "dagger";
    int row = data.rows();
    const int rows = row + M * R * T;
    data.states.conservativeResize(kDX, rows);
    data.target_means.conservativeResize(kDU, rows);
    data.precisions.conservativeResize(kDU, kDU * rows);
    std::vector<bool> expert(static_cast<std::size_t>(T), true);
    for (int m = 0; m < M; ++m) {
      const control::PolicyFunction& demonstrator = demonstrators[m];
      std::vector<control::Rollout> rollouts;
      rollouts.reserve(R);
      for (int r = 0; r < R; ++r) {
        RandomStream noise_stream(seed, StreamName(noise_purpose, i, m, r));
        const Eigen::MatrixXd noise = control::DrawInputNoise(T, o.noise_variance, noise_stream);
        if (beta >= 1.0) {
          rollouts.push_back(control::RunRollout(plant, demonstrator, x0s[m], T, b.target, noise));
        } else {
          // The per-step choice of π_i = β π* + (1 − β) μ_θ, drawn before the flight.
          RandomStream coins(seed, StreamName("dagger_mix", i, m, r));
          for (int t = 0; t < T; ++t) expert[t] = coins.Uniform() < beta;
          const control::PolicyFunction mixture = [&](const sim::State& x, int t) {
            return expert[t] ? demonstrator(x, t) : learner(x, t);
          };
          rollouts.push_back(control::RunRollout(plant, mixture, x0s[m], T, b.target, noise));
        }
        const control::Rollout& flown = rollouts.back();
        if (!flown.X.allFinite() || !flown.U.allFinite()) {
          return Fail(i, m, mdgps::Phase::kSample, "a rollout is not finite (diverged simulation)");
        }
        // Every visited state x_0..x_{T−1}, labelled with the demonstrator's action there.
        for (int t = 0; t < T; ++t, ++row) {
          const sim::State x = flown.X.row(t).transpose();
          data.states.col(row) = x;
          data.target_means.col(row) = demonstrator(x, t);
          data.precision(row) = precision[t];
        }
      }
      mdgps::SampleBatch batch;
      batch.trajectories = control::ToSamples(rollouts);
      mdgps::ScoreBatch(b.target, b.unstable_distance_m, &batch);
      mdgps::ConditionReport& c = report->conditions[m];
      for (int n = 0; n < R; ++n) {
        c.sample_costs.push_back(batch.MeanCost(n));
        c.sample_unstable.push_back(batch.unstable[n]);
      }
      c.sample_distances = batch.distance;
      report->unstable_count += batch.UnstableCount();
    }
    if (!data.target_means.allFinite()) {
      return Fail(i, -1, mdgps::Phase::kSample, "a demonstrator label is not finite");
    }
    return std::nullopt;
  }

  Failure Fit(int i, mdgps::IterationReport* report) {
    // kFrozen: fits from iteration freeze_covariance_at on keep Σ_π, as MD-GPS's S-steps.
    const bool refit_covariance = !(b.policy.covariance == policy::CovarianceMode::kFrozen &&
                                    i >= b.policy.freeze_covariance_at);
    RandomStream shuffle(seed,
                         std::string(AlgorithmName(o.algorithm)) + "/s_step/" + std::to_string(i));
    const policy::SStepSummary summary = global_policy->Fit(data, shuffle, refit_covariance);
    if (!std::isfinite(summary.loss_after)) {
      return Fail(i, -1, mdgps::Phase::kSStep, "S-step loss is not finite");
    }
    report->s_step = true;
    report->s_step_loss_before = summary.loss_before;
    report->s_step_loss_after = summary.loss_after;
    report->policy_variance = global_policy->covariance().diagonal();
    return std::nullopt;
  }

  // Noise-free rollouts of π_θ, as MdgpsRun's evaluation (same purposes and streams).
  void Evaluate(int i, const std::vector<Eigen::Vector3d>& training,
                const std::vector<Eigen::Vector3d>& held_out, mdgps::IterationReport* report) {
    const mdgps::GlobalPolicySampler noise_free(
        [this](const Eigen::Ref<const Eigen::VectorXd>& x, Eigen::Ref<Eigen::VectorXd> u) {
          global_policy->Act(x, zero_noise, u, policy_ws);
        },
        Eigen::MatrixXd::Zero(kDU, kDU));
    mdgps::EvaluateNoiseFree(plant, noise_free, training, held_out, evaluation_spec, seed, i,
                             report);
  }

  const ImitationOptions& o;
  const mdgps::MdgpsOptions& b;
  const std::uint64_t seed;
  sim::SimplifiedQuadcopter plant;
  const Eigen::VectorXd zero_noise;
  mdgps::RolloutSpec evaluation_spec;
  std::vector<Eigen::MatrixXd> precision;  // T, σ_t⁻² I
  std::vector<sim::State> x0s;
  std::vector<control::PolicyFunction> demonstrators;  // per condition
  std::unique_ptr<policy::GlobalPolicy> global_policy;
  mutable policy::PolicyWorkspace policy_ws;
  control::PolicyFunction learner;  // μ_θ
  policy::PolicyTrainingSet data;
  bool setup_done = false;
  double setup_seconds = 0.0;
};

ImitationRun::ImitationRun(const ImitationOptions& options, std::uint64_t seed)
    : options_(options), seed_(seed) {
  std::string why;
  if (!options_.IsValid(&why)) throw std::invalid_argument("ImitationOptions: " + why);
  const mdgps::MdgpsOptions& b = options_.base;
  // The conditions of MdgpsRun: the same streams and scaling (docs/quadcopter.md "Conditions and
  // cost").
  const double scale = b.position_half_range_m / 2.0;
  training_positions_ = control::InitialPositions(seed, b.conditions, "conditions");
  held_out_positions_ = control::InitialPositions(seed, b.held_out_conditions, "test_conditions");
  for (auto& p : training_positions_) p *= scale;
  for (auto& p : held_out_positions_) p *= scale;
  impl_ = std::make_unique<Impl>(options_, seed);
}

ImitationRun::~ImitationRun() = default;

const policy::GlobalPolicy& ImitationRun::global_policy() const {
  GPS_DEMAND(impl_->global_policy != nullptr);
  return *impl_->global_policy;
}

const policy::PolicyTrainingSet& ImitationRun::data() const { return impl_->data; }

mdgps::RunStatus ImitationRun::Run(const Callback& on_iteration, int max_iterations) {
  using Clock = std::chrono::steady_clock;
  using mdgps::Phase;
  Impl& s = *impl_;
  const int K = options_.base.iterations;
  const int last_iteration = max_iterations > 0 ? std::min(max_iterations, K) : K;
  if (!s.setup_done) {
    const auto start = Clock::now();
    if (Impl::Failure failed = s.Setup(training_positions_)) return *failed;
    s.setup_done = true;
    s.setup_seconds = Seconds(start);
  }
  mdgps::RunStatus done;
  for (int i = 1; i <= last_iteration; ++i) {
    mdgps::IterationReport report;
    report.iteration = i;
    report.trajectory_optimisation = false;
    report.anchor = mdgps::AnchorKind::kNone;
    const double beta =
        options_.algorithm == Algorithm::kBc ? 1.0 : DaggerBeta(options_.beta_decay, i);
    report.sampler = beta >= 1.0   ? mdgps::SamplerKind::kDemonstrator
                     : beta <= 0.0 ? mdgps::SamplerKind::kGlobalPolicy
                                   : mdgps::SamplerKind::kMixture;
    report.conditions.resize(options_.base.conditions);
    report.seconds[static_cast<int>(Phase::kSetup)] = i == 1 ? s.setup_seconds : 0.0;
    auto tick = Clock::now();
    if (Impl::Failure failed = s.Sample(i, &report)) return *failed;
    report.seconds[static_cast<int>(Phase::kSample)] = Seconds(tick);
    tick = Clock::now();
    if (Impl::Failure failed = s.Fit(i, &report)) return *failed;
    report.seconds[static_cast<int>(Phase::kSStep)] = Seconds(tick);
    tick = Clock::now();
    s.Evaluate(i, training_positions_, held_out_positions_, &report);
    report.seconds[static_cast<int>(Phase::kEvaluate)] = Seconds(tick);
    done.iteration = i;
    if (on_iteration && on_iteration(report) == mdgps::IterationAction::kStop) {
      done.stopped = true;
      break;
    }
  }
  return done;
}

}  // namespace gps::imitation
