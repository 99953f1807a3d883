#include "gps/mdgps/mdgps.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <functional>
#include <limits>
#include <optional>
#include <stdexcept>
#include <string>
#include <utility>

#include "gps/base/check.h"
#include "gps/mdgps/cost.h"
#include "gps/mdgps/iteration_steps.h"
#include "gps/mdgps/pretraining.h"

namespace gps::mdgps {

namespace {

constexpr int kDX = sim::kStateDim;
constexpr int kDU = sim::kActionDim;
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

bool AllFinite(const traj::TrajectorySamples& samples) {
  for (int n = 0; n < samples.N(); ++n) {
    if (!samples.X[n].allFinite() || !samples.U[n].allFinite()) return false;
  }
  return true;
}

bool AllFinite(const traj::LinearGaussianDynamics& dyn) {
  for (int t = 0; t < dyn.T(); ++t) {
    if (!dyn.F[t].allFinite() || !dyn.f[t].allFinite() || !dyn.cov[t].allFinite()) return false;
  }
  return dyn.x0_mean.allFinite() && dyn.x0_cov.allFinite();
}

bool AllFinite(const traj::LinearGaussianPolicy& policy) {
  for (int t = 0; t < policy.T(); ++t) {
    if (!policy.K[t].allFinite() || !policy.k[t].allFinite() || !policy.cov[t].allFinite()) {
      return false;
    }
  }
  return true;
}

double Seconds(std::chrono::steady_clock::time_point since) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - since).count();
}

}  // namespace

const char* SamplerKindName(SamplerKind kind) {
  switch (kind) {
    case SamplerKind::kSubPolicy: return "sub";
    case SamplerKind::kGlobalPolicy: return "global";
    case SamplerKind::kDemonstrator: return "demonstrator";
    case SamplerKind::kMixture: return "mixture";
  }
  return "?";
}

const char* AnchorKindName(AnchorKind kind) {
  switch (kind) {
    case AnchorKind::kPreviousSubPolicy: return "sub";
    case AnchorKind::kGlobalPolicy: return "global";
    case AnchorKind::kNone: return "none";
  }
  return "?";
}

const char* PhaseName(Phase phase) {
  switch (phase) {
    case Phase::kSetup: return "setup";
    case Phase::kSample: return "sample";
    case Phase::kCost: return "cost";
    case Phase::kDynamics: return "dynamics";
    case Phase::kPolicyFit: return "policy_fit";
    case Phase::kStepSize: return "step_size";
    case Phase::kCStep: return "c_step";
    case Phase::kSStep: return "s_step";
    case Phase::kEvaluate: return "evaluate";
  }
  return "unknown";
}

std::vector<double> IterationReport::SampleCosts() const {
  std::vector<double> costs;
  for (const ConditionReport& c : conditions) {
    costs.insert(costs.end(), c.sample_costs.begin(), c.sample_costs.end());
  }
  return costs;
}

double IterationReport::MedianSampleCost() const {
  std::vector<double> costs = SampleCosts();
  GPS_DEMAND(!costs.empty());
  std::sort(costs.begin(), costs.end());
  const size_t n = costs.size();
  return n % 2 == 1 ? costs[n / 2] : 0.5 * (costs[n / 2 - 1] + costs[n / 2]);
}

std::string RunStatus::ToString() const {
  if (ok) return "ok after " + std::to_string(iteration) + " iterations";
  std::string s = "iteration " + std::to_string(iteration);
  if (condition >= 0) s += ", condition " + std::to_string(condition);
  s += ", phase ";
  s += PhaseName(phase);
  s += ": " + message;
  return s;
}

bool MdgpsOptions::IsValid(std::string* why) const {
  const auto fail = [why](const std::string& reason) {
    if (why != nullptr) *why = reason;
    return false;
  };
  if (!(dt_s > 0.0) || substeps < 1) return fail("plant: dt_s > 0 and substeps >= 1 required");
  if (T < 2) return fail("T must be >= 2");
  if (conditions < 1 || held_out_conditions < 0) return fail("conditions: M >= 1, held_out >= 0");
  if (!(position_half_range_m > 0.0)) return fail("position_half_range_m must be > 0");
  if (samples_per_condition < 2) return fail("samples_per_condition must be >= 2 (Gaussian fits)");
  if (iterations < 1) return fail("iterations must be >= 1");
  if (demonstration_cost_iterations < 0) return fail("demonstration_cost_iterations must be >= 0");
  if (!(unstable_distance_m > 0.0)) return fail("unstable_distance_m must be > 0");
  std::string reason;
  if (!noise.IsValid(&reason)) return fail(reason);
  if (!sub_policy.IsValid(&reason)) return fail("sub_policy: " + reason);
  for (const DemonstrationSource* source : {&sub_policy_source, &generating, &imitation}) {
    if (!source->spec.IsValid(&reason)) return fail("demonstration: " + reason);
    if (!(source->random_variance > 0.0)) return fail("demonstration: random_variance must be > 0");
  }
  if (!dynamics_prior.IsValid(&reason)) return fail("dynamics prior: " + reason);
  if (!dynamics_fit.IsValid(&reason)) return fail("dynamics fit: " + reason);
  if (!policy_prior.IsValid(&reason)) return fail("policy prior: " + reason);
  if (!policy_fit.IsValid(&reason)) return fail("policy fit: " + reason);
  if (!c_step.IsValid(&reason)) return fail("c_step: " + reason);
  if (!step.IsValid(&reason)) return fail("step: " + reason);
  if (!policy.IsValid(&reason)) return fail("policy: " + reason);
  if (!(eta_initial > 0.0)) return fail("eta_initial must be > 0");
  if (!(initial_step_mult > 0.0)) return fail("initial_step_mult must be > 0");
  if (pretrain_policy_rollouts < 1 || pretrain_dynamics_rollouts < 1) {
    return fail("pre-training rollouts must be >= 1");
  }
  if (!(rollout_noise_variance >= 0.0)) return fail("rollout_noise_variance must be >= 0");
  return true;
}

// ---------------------------------------------------------------------------------------------
// Per-condition state: the reference's `cur` / `prev` IterationData (docs/algorithm.md "Shift").

struct MdgpsRun::Condition {
  Condition(const MdgpsOptions& o, std::uint64_t seed, int m)
      : dynamics_prior(kDX, kDU, o.dynamics_prior,
                       RandomStream(seed, "dynamics_prior/" + std::to_string(m))),
        policy_prior(kDX, kDU, o.policy_prior, o.policy_sample_mode,
                     RandomStream(seed, "policy_prior/" + std::to_string(m))),
        dynamics(o.T, kDX, kDU),
        prev_dynamics(o.T, kDX, kDU),
        cost(o.T, kDX, kDU),
        prev_cost(o.T, kDX, kDU),
        policy_linearization(o.T, kDX, kDU),
        prev_policy_linearization(o.T, kDX, kDU),
        new_policy(o.T, kDX, kDU),
        eta(o.eta_initial),
        step_mult(o.initial_step_mult) {}

  sim::State x0;
  std::optional<Eigen::MatrixXd> demonstration_states;  // T × dX nominal, none for random init

  traj::LinearGaussianPolicy
      sub_policy;  // p_i: samples (if so scheduled) and anchors this iteration
  traj::LinearGaussianPolicy prev_anchor;  // the anchor of the previous C-step
  bool has_previous = false;

  dynamics::DynamicsPriorGmm dynamics_prior;
  dynamics::PolicyPriorGmm policy_prior;
  SampleBatch samples;
  traj::LinearGaussianDynamics dynamics, prev_dynamics;
  traj::QuadraticCost cost, prev_cost;
  traj::LinearGaussianPolicy policy_linearization, prev_policy_linearization;  // π̄_i, π̄_{i−1}
  traj::LinearGaussianPolicy new_policy;                                       // C-step result
  double eta;
  double step_mult;
};

// The run's state and one method per phase of an iteration (the numbered steps of mdgps.h).
// A phase returns a failure status, or nothing when it succeeded.
struct MdgpsRun::Impl {
  using Failure = std::optional<RunStatus>;

  // Members are initialised in declaration order, so `o` and `seed` are usable below.
  Impl(const MdgpsOptions& options, std::uint64_t run_seed,
       const std::vector<Eigen::Vector3d>& training, const std::vector<Eigen::Vector3d>& held_out)
      : o(options),
        seed(run_seed),
        training_positions(training),
        held_out_positions(held_out),
        plant(o.plant, o.dt_s, o.substeps),
        dynamics_fitter(o.T, kDX, kDU, o.dynamics_fit),
        policy_fitter(o.T, kDX, kDU, o.policy_fit),
        c_step(o.T, kDX, kDU, o.c_step),
        target_cost(PositionCost::ToTarget(o.T, kDX, kDU, o.target)),
        states_t(kDX, o.T),
        means_t(kDU, o.T),
        zero_noise(Eigen::VectorXd::Zero(kDU)) {
    for (int m = 0; m < o.conditions; ++m) conditions.emplace_back(o, seed, m);
    rollout_spec.T = o.T;
    rollout_spec.target = o.target;
    rollout_spec.noise = o.noise;
    rollout_spec.unstable_distance_m = o.unstable_distance_m;
    evaluation_spec = rollout_spec;
    evaluation_spec.noisy = false;
    // μ_θ on T × dX state blocks (row = state), for the policy prior and linearisation.
    policy_mean = [this](const Eigen::Ref<const Eigen::MatrixXd>& states,
                         Eigen::Ref<Eigen::MatrixXd> means) {
      states_t = states.transpose();
      global_policy->Means(states_t, means_t, policy_ws);
      means = means_t.transpose();
    };
  }

  static RunStatus Fail(int iteration, int condition, Phase phase, std::string message) {
    RunStatus status;
    status.ok = false;
    status.iteration = iteration;
    status.condition = condition;
    status.phase = phase;
    status.message = std::move(message);
    return status;
  }

  // Before iteration 1: initial sub-policies, π_θ, optional pre-training.
  Failure Setup();
  // One iteration, phase by phase (mdgps.h steps 1–8, then the evaluation).
  Failure Sample(int i, IterationReport* report);
  void ExpandCosts(const IterationReport& report);
  Failure FitDynamics(int i, IterationReport* report);
  Failure CatchUpSStep(int i, bool refit_covariance);
  Failure LinearizeGlobalPolicy(int i);
  void AdaptStepSizes(int i, IterationReport* report);
  Failure SolveCSteps(int i, IterationReport* report);
  Failure SStep(int i, bool refit_covariance, IterationReport* report);
  void ShiftToPrevious();
  void EvaluateGlobalPolicy(int i, IterationReport* report);

  GlobalPolicySampler MakeGlobalSampler(bool noisy) {
    policy::GlobalPolicy& pi = *global_policy;
    return GlobalPolicySampler(
        [this, &pi](const Eigen::Ref<const Eigen::VectorXd>& x, Eigen::Ref<Eigen::VectorXd> u) {
          pi.Act(x, zero_noise, u, policy_ws);
        },
        noisy ? pi.covariance_cholesky() : Eigen::MatrixXd::Zero(kDU, kDU));
  }

  // The pooled S-step rows (all conditions, samples and steps; thesis eq. 15): target
  // K_t x + k_t of the chosen TVLG policy at each sampled state x, weight its precision C_t⁻¹.
  policy::PolicyTrainingSet SStepTrainingSet(
      const std::function<const traj::LinearGaussianPolicy&(const Condition&)>& target) const;

  const MdgpsOptions& o;
  const std::uint64_t seed;
  const std::vector<Eigen::Vector3d>& training_positions;
  const std::vector<Eigen::Vector3d>& held_out_positions;

  sim::SimplifiedQuadcopter plant;
  std::vector<Condition> conditions;
  dynamics::DynamicsFitter dynamics_fitter;
  dynamics::PolicyFitter policy_fitter;
  traj::CStepSolver c_step;
  std::unique_ptr<policy::GlobalPolicy> global_policy;
  policy::PolicyWorkspace policy_ws;
  bool setup_done = false;
  double setup_seconds = 0.0;  // reported with iteration 1

  const PositionCost target_cost;
  RolloutSpec rollout_spec;
  RolloutSpec evaluation_spec;
  Eigen::MatrixXd states_t, means_t;  // policy_mean's buffers
  const Eigen::VectorXd zero_noise;
  dynamics::PolicyMeanFunction policy_mean;
};

MdgpsRun::MdgpsRun(const MdgpsOptions& options, std::uint64_t seed)
    : options_(options), seed_(seed) {
  std::string why;
  if (!options_.IsValid(&why)) throw std::invalid_argument("MdgpsOptions: " + why);
  // InitialPositions draws from [−2, 2]³ (docs/quadcopter.md "Conditions and cost"); other ranges
  // scale the same draws.
  const double scale = options_.position_half_range_m / 2.0;
  training_positions_ = control::InitialPositions(seed, options_.conditions, "conditions");
  held_out_positions_ =
      control::InitialPositions(seed, options_.held_out_conditions, "test_conditions");
  for (auto& p : training_positions_) p *= scale;
  for (auto& p : held_out_positions_) p *= scale;
  impl_ = std::make_unique<Impl>(options_, seed, training_positions_, held_out_positions_);
  for (int m = 0; m < options_.conditions; ++m) {
    impl_->conditions[m].x0 = sim::StateAtRest(training_positions_[m]);
  }
}

MdgpsRun::~MdgpsRun() = default;

const traj::LinearGaussianPolicy& MdgpsRun::sub_policy(int m) const {
  GPS_DEMAND(m >= 0 && m < options_.conditions);
  return impl_->conditions[m].sub_policy;
}

const policy::GlobalPolicy& MdgpsRun::global_policy() const {
  GPS_DEMAND(impl_->global_policy != nullptr);
  return *impl_->global_policy;
}

MdgpsRun::Impl::Failure MdgpsRun::Impl::Setup() {
  const int M = o.conditions;
  const int T = o.T;
  for (int m = 0; m < M; ++m) {
    Condition& c = conditions[m];
    const DemonstrationSource& source = o.sub_policy_source;
    if (source.spec.kind == control::DemoKind::kRandom) {
      c.sub_policy = control::RandomSubPolicy(T, source.random_variance, seed, m);
    } else {
      const control::Demonstration demo =
          control::MakeDemonstration(source.spec, plant, c.x0, T, o.target, seed, m);
      c.sub_policy = control::LinearizeDemonstration(demo, plant, o.sub_policy, seed, m);
      c.demonstration_states = demo.nominal.X.topRows(T);
    }
    if (!AllFinite(c.sub_policy))
      return Fail(0, m, Phase::kSetup, "initial sub-policy is not finite");
  }
  RandomStream init_stream(seed, "policy_init");
  global_policy = std::make_unique<policy::GlobalPolicy>(kDX, kDU, o.policy, init_stream);
  policy_ws = global_policy->MakeWorkspace(T);

  if (o.pretrain_dynamics) {
    // Pre-training data fill the dynamics prior's buffer and GMM (paper III.D, thesis C.4).
    for (int m = 0; m < M; ++m) {
      Condition& c = conditions[m];
      const control::PolicyFunction generating =
          SourcePolicy(o.generating, plant, c.x0, T, o.target, seed, m);
      const traj::TrajectorySamples data =
          NoisyRollouts(plant, generating, c.x0, T, o.target, o.rollout_noise_variance,
                        o.pretrain_dynamics_rollouts, seed, "pretrain_dynamics", m);
      if (!AllFinite(data)) return Fail(0, m, Phase::kSetup, "pre-training rollout diverged");
      c.dynamics_prior.Update(data);
    }
  }
  if (o.pretrain_policy) {
    // π_θ imitates the imitation policy at the states the generating policy visits (thesis C.5),
    // each row weighted by the initial sub-policy's precision at that step.
    const int rows = M * o.pretrain_policy_rollouts * T;
    policy::PolicyTrainingSet data(kDX, kDU, rows);
    int row = 0;
    for (int m = 0; m < M; ++m) {
      Condition& c = conditions[m];
      const control::PolicyFunction generating =
          SourcePolicy(o.generating, plant, c.x0, T, o.target, seed, m);
      const control::PolicyFunction imitation =
          SourcePolicy(o.imitation, plant, c.x0, T, o.target, seed, m);
      const traj::TrajectorySamples visited =
          NoisyRollouts(plant, generating, c.x0, T, o.target, o.rollout_noise_variance,
                        o.pretrain_policy_rollouts, seed, "pretrain_policy", m);
      if (!AllFinite(visited)) return Fail(0, m, Phase::kSetup, "pre-training rollout diverged");
      const std::vector<Eigen::MatrixXd> precision = SubPolicyPrecisions(c.sub_policy);
      for (int r = 0; r < visited.N(); ++r) {
        for (int t = 0; t < T; ++t, ++row) {
          const sim::State x = visited.X[r].row(t).transpose();
          data.states.col(row) = x;
          data.target_means.col(row) = imitation(x, t);
          data.precision(row) = precision[t];
        }
      }
    }
    RandomStream shuffle(seed, "pretrain_policy/s_step");
    const policy::SStepSummary summary = global_policy->Fit(data, shuffle);
    if (!std::isfinite(summary.loss_after)) {
      return Fail(0, -1, Phase::kSetup, "global-policy pre-training loss is not finite");
    }
  }
  return std::nullopt;
}

policy::PolicyTrainingSet MdgpsRun::Impl::SStepTrainingSet(
    const std::function<const traj::LinearGaussianPolicy&(const Condition&)>& target) const {
  std::vector<const traj::LinearGaussianPolicy*> targets;
  std::vector<const traj::TrajectorySamples*> samples;
  for (const Condition& c : conditions) {
    targets.push_back(&target(c));
    samples.push_back(&c.samples.trajectories);
  }
  return mdgps::SStepTrainingSet(targets, samples);
}

// 1. Sample N trajectories per condition from the iteration's sampler.
MdgpsRun::Impl::Failure MdgpsRun::Impl::Sample(int i, IterationReport* report) {
  const int N = o.samples_per_condition;
  for (int m = 0; m < o.conditions; ++m) {
    Condition& c = conditions[m];
    if (report->sampler == SamplerKind::kSubPolicy) {
      const LinearGaussianSampler sampler(c.sub_policy);
      c.samples = SampleCondition(plant, sampler, c.x0, N, rollout_spec, seed, "sample", i, m);
    } else {
      const GlobalPolicySampler sampler = MakeGlobalSampler(true);
      c.samples = SampleCondition(plant, sampler, c.x0, N, rollout_spec, seed, "sample", i, m);
    }
    if (!AllFinite(c.samples.trajectories)) {
      return Fail(i, m, Phase::kSample, "a sampled trajectory is not finite (diverged simulation)");
    }
    ConditionReport& r = report->conditions[m];
    for (int n = 0; n < N; ++n) {
      r.sample_costs.push_back(c.samples.MeanCost(n));
      r.sample_unstable.push_back(c.samples.unstable[n]);
    }
    r.sample_distances = c.samples.distance;
    report->unstable_count += c.samples.UnstableCount();
  }
  return std::nullopt;
}

// 2. Cost expansion. The demonstration-based cost needs a nominal demonstration; with random
// initialisation there is none and the normal cost is used.
void MdgpsRun::Impl::ExpandCosts(const IterationReport& report) {
  for (Condition& c : conditions) {
    if (report.demonstration_cost && c.demonstration_states.has_value()) {
      ExpandCost(PositionCost::ToDemonstration(*c.demonstration_states, kDU),
                 c.samples.trajectories, &c.cost);
    } else {
      ExpandCost(target_cost, c.samples.trajectories, &c.cost);
    }
  }
}

// 3. Dynamics: prior buffer and GMM first, then the per-step fit on the current samples.
MdgpsRun::Impl::Failure MdgpsRun::Impl::FitDynamics(int i, IterationReport* report) {
  for (int m = 0; m < o.conditions; ++m) {
    Condition& c = conditions[m];
    c.dynamics_prior.Update(c.samples.trajectories);
    const dynamics::FitSummary fit =
        dynamics_fitter.Fit(c.samples.trajectories, &c.dynamics_prior, &c.dynamics);
    report->conditions[m].dynamics_repairs = fit.covariance_repairs;
    if (!AllFinite(c.dynamics))
      return Fail(i, m, Phase::kDynamics, "fitted dynamics are not finite");
  }
  return std::nullopt;
}

// 3b. Catch-up S-step (the reference's first MD-GPS iteration): π_θ imitates the initial
// sub-policies at the samples they just produced, so its first linearisation is not that of an
// untrained network.
MdgpsRun::Impl::Failure MdgpsRun::Impl::CatchUpSStep(int i, bool refit_covariance) {
  const policy::PolicyTrainingSet data = SStepTrainingSet(
      [](const Condition& c) -> const traj::LinearGaussianPolicy& { return c.sub_policy; });
  RandomStream shuffle(seed, "s_step/catch_up");
  const policy::SStepSummary summary = global_policy->Fit(data, shuffle, refit_covariance);
  if (!std::isfinite(summary.loss_after)) {
    return Fail(i, -1, Phase::kSStep, "catch-up S-step loss is not finite");
  }
  return std::nullopt;
}

// 4. Linearise π_θ (the network of the previous S-step) around the current samples → π̄_i.
MdgpsRun::Impl::Failure MdgpsRun::Impl::LinearizeGlobalPolicy(int i) {
  for (int m = 0; m < o.conditions; ++m) {
    Condition& c = conditions[m];
    c.policy_prior.Update(c.samples.trajectories.X, policy_mean);
    traj::TrajectorySamples states_and_means = c.samples.trajectories;
    for (int n = 0; n < o.samples_per_condition; ++n) {
      policy_mean(states_and_means.X[n], states_and_means.U[n]);
    }
    policy_fitter.Fit(states_and_means, global_policy->covariance(), &c.policy_prior,
                      &c.policy_linearization);
    if (!AllFinite(c.policy_linearization)) {
      return Fail(i, m, Phase::kPolicyFit, "policy linearisation is not finite");
    }
  }
  return std::nullopt;
}

// 5. Step size (thesis eqs. 16–17, 5.19–5.21; docs/algorithm.md), from the second iteration on.
void MdgpsRun::Impl::AdaptStepSizes(int i, IterationReport* report) {
  const int M = o.conditions;
  if (i < 2) {
    for (ConditionReport& r : report->conditions) {
      r.predicted_improvement = kNaN;
      r.actual_improvement = kNaN;
    }
    return;
  }
  std::vector<StepSizeCondition> inputs(M);
  for (int m = 0; m < M; ++m) {
    const Condition& c = conditions[m];
    GPS_DEMAND(c.has_previous);
    // c.sub_policy is the previous C-step's result p_i.
    inputs[m] = {
        &c.prev_policy_linearization, &c.prev_anchor, &c.sub_policy, &c.prev_dynamics, &c.prev_cost,
        &c.policy_linearization,      &c.dynamics,    &c.cost,       c.step_mult};
  }
  const std::vector<StepSizeUpdate> updates = AdaptStepMultipliers(o.step_rule, inputs, o.step);
  for (int m = 0; m < M; ++m) {
    conditions[m].step_mult = updates[m].step_mult;
    report->conditions[m].predicted_improvement = updates[m].predicted_improvement;
    report->conditions[m].actual_improvement = updates[m].actual_improvement;
  }
}

// 6. C-step per condition: KL(p ‖ anchor) ≤ ε, η carried over from the previous iteration.
MdgpsRun::Impl::Failure MdgpsRun::Impl::SolveCSteps(int i, IterationReport* report) {
  for (int m = 0; m < o.conditions; ++m) {
    Condition& c = conditions[m];
    ConditionReport& r = report->conditions[m];
    const traj::LinearGaussianPolicy& anchor =
        report->anchor == AnchorKind::kPreviousSubPolicy ? c.sub_policy : c.policy_linearization;
    const double epsilon = traj::KlConstraint(c.step_mult, o.T, o.step);
    const traj::CStepSummary summary =
        c_step.Solve(c.dynamics, c.cost, anchor, epsilon, c.eta, &c.new_policy);
    r.step_mult = c.step_mult;
    r.epsilon = epsilon;
    r.eta = summary.eta;
    r.kl = summary.kl;
    r.predicted_cost = summary.predicted_cost;
    r.dual_converged = summary.converged;
    r.c_step_status = traj::CStepStatusName(summary.status);
    r.dual_iterations = summary.iterations;
    r.pd_fixes = summary.pd_fixes;
    if (!summary.IsSolutionUsable() || !AllFinite(c.new_policy)) {
      return Fail(i, m, Phase::kCStep, summary.message.empty() ? r.c_step_status : summary.message);
    }
    c.eta = summary.eta;
    c.prev_anchor = anchor;
  }
  return std::nullopt;
}

// 7. S-step: all conditions, samples and steps pooled; target K_t x + k_t of the new
// sub-policy at the sampled state, weight its precision C_t⁻¹ (thesis eq. 15).
MdgpsRun::Impl::Failure MdgpsRun::Impl::SStep(int i, bool refit_covariance,
                                              IterationReport* report) {
  report->s_step = o.supervised.Contains(i);
  report->s_step_loss_before = kNaN;
  report->s_step_loss_after = kNaN;
  if (report->s_step) {
    const policy::PolicyTrainingSet data = SStepTrainingSet(
        [](const Condition& c) -> const traj::LinearGaussianPolicy& { return c.new_policy; });
    RandomStream shuffle(seed, "s_step/" + std::to_string(i));
    const policy::SStepSummary summary = global_policy->Fit(data, shuffle, refit_covariance);
    report->s_step_loss_before = summary.loss_before;
    report->s_step_loss_after = summary.loss_after;
    if (!std::isfinite(summary.loss_after))
      return Fail(i, -1, Phase::kSStep, "S-step loss is not finite");
  }
  report->policy_variance = global_policy->covariance().diagonal();
  return std::nullopt;
}

// 8. Shift current → previous: the new sub-policy samples and anchors next.
void MdgpsRun::Impl::ShiftToPrevious() {
  for (Condition& c : conditions) {
    std::swap(c.prev_dynamics, c.dynamics);
    std::swap(c.prev_cost, c.cost);
    std::swap(c.prev_policy_linearization, c.policy_linearization);
    std::swap(c.sub_policy, c.new_policy);
    c.has_previous = true;
  }
}

// Noise-free rollouts of π_θ from the training and held-out conditions (not used by the algorithm).
void MdgpsRun::Impl::EvaluateGlobalPolicy(int i, IterationReport* report) {
  EvaluateNoiseFree(plant, MakeGlobalSampler(false), training_positions, held_out_positions,
                    evaluation_spec, seed, i, report);
}

void EvaluateNoiseFree(const sim::SimplifiedQuadcopter& plant, const SamplingPolicy& policy,
                       const std::vector<Eigen::Vector3d>& training,
                       const std::vector<Eigen::Vector3d>& held_out,
                       const RolloutSpec& noise_free_spec, std::uint64_t seed, int iteration,
                       IterationReport* report) {
  const auto evaluate = [&](const Eigen::Vector3d& position, int index, const char* purpose) {
    const SampleBatch b = SampleCondition(plant, policy, sim::StateAtRest(position), 1,
                                          noise_free_spec, seed, purpose, iteration, index);
    PolicyEvaluation e;
    e.cost = b.MeanCost(0);
    e.unstable = b.unstable[0];
    e.distance = b.distance.row(0).transpose();
    return e;
  };
  for (std::size_t m = 0; m < training.size(); ++m) {
    report->conditions[m].policy = evaluate(training[m], static_cast<int>(m), "eval");
  }
  for (std::size_t h = 0; h < held_out.size(); ++h) {
    report->test.push_back(evaluate(held_out[h], static_cast<int>(h), "test"));
  }
}

RunStatus MdgpsRun::Run(const Callback& on_iteration, int max_iterations) {
  const MdgpsOptions& o = options_;
  Impl& s = *impl_;
  const int last_iteration =
      max_iterations > 0 ? std::min(max_iterations, o.iterations) : o.iterations;
  using Clock = std::chrono::steady_clock;

  if (!s.setup_done) {
    const auto start = Clock::now();
    if (Impl::Failure failed = s.Setup()) return *failed;
    s.setup_done = true;
    s.setup_seconds = Seconds(start);
  }

  RunStatus done;
  for (int i = 1; i <= last_iteration; ++i) {
    IterationReport report;
    report.iteration = i;
    report.seconds[static_cast<int>(Phase::kSetup)] = i == 1 ? s.setup_seconds : 0.0;
    report.conditions.resize(o.conditions);
    report.sampler =
        o.sample_sub_policy.Contains(i) ? SamplerKind::kSubPolicy : SamplerKind::kGlobalPolicy;
    report.anchor = o.anchor_sub_policy.Contains(i) ? AnchorKind::kPreviousSubPolicy
                                                    : AnchorKind::kGlobalPolicy;
    // The reference's start of a vanilla run: sample the initial sub-policies and catch π_θ up
    // to them before its first linearisation (FirstIteration::kSubPoliciesThenCatchUp).
    report.catch_up_s_step = i == 1 &&
                             o.first_iteration == FirstIteration::kSubPoliciesThenCatchUp &&
                             (report.sampler == SamplerKind::kGlobalPolicy ||
                              report.anchor == AnchorKind::kGlobalPolicy);
    if (report.catch_up_s_step) report.sampler = SamplerKind::kSubPolicy;
    // kFrozen: S-steps from iteration freeze_covariance_at on keep Σ_π.
    const bool refit_covariance = !(o.policy.covariance == policy::CovarianceMode::kFrozen &&
                                    i >= o.policy.freeze_covariance_at);
    report.demonstration_cost = i <= o.demonstration_cost_iterations;

    auto tick = Clock::now();
    // Runs one phase and books its wall time; a failure ends the run.
    const auto timed = [&](Phase phase, const std::function<Impl::Failure()>& body) {
      Impl::Failure failed = body();
      report.seconds[static_cast<int>(phase)] += Seconds(tick);
      tick = Clock::now();
      return failed;
    };
    const auto always = [](const std::function<void()>& body) {
      return [body]() -> Impl::Failure {
        body();
        return std::nullopt;
      };
    };
    Impl::Failure failed;
    if ((failed = timed(Phase::kSample, [&] { return s.Sample(i, &report); }))) return *failed;
    timed(Phase::kCost, always([&] { s.ExpandCosts(report); }));
    if ((failed = timed(Phase::kDynamics, [&] { return s.FitDynamics(i, &report); })))
      return *failed;
    if (report.catch_up_s_step) {
      // Booked to the policy fit it prepares (its time was not split out before).
      if ((failed = s.CatchUpSStep(i, refit_covariance))) return *failed;
    }
    if ((failed = timed(Phase::kPolicyFit, [&] { return s.LinearizeGlobalPolicy(i); })))
      return *failed;
    timed(Phase::kStepSize, always([&] { s.AdaptStepSizes(i, &report); }));
    if ((failed = timed(Phase::kCStep, [&] { return s.SolveCSteps(i, &report); }))) return *failed;
    if ((failed = timed(Phase::kSStep, [&] { return s.SStep(i, refit_covariance, &report); }))) {
      return *failed;
    }
    s.ShiftToPrevious();
    timed(Phase::kEvaluate, always([&] { s.EvaluateGlobalPolicy(i, &report); }));

    done.iteration = i;
    if (on_iteration && on_iteration(report) == IterationAction::kStop) {
      done.stopped = true;
      break;
    }
  }
  return done;
}

}  // namespace gps::mdgps
