// ExperimentConfig → MdgpsOptions: the only translation unit of gps::mdgps that sees protobuf.

#include <stdexcept>
#include <string>

#include "gps/config/experiment.h"
#include "gps/mdgps/mdgps.h"
#include "proto/experiment.pb.h"

namespace gps::mdgps {

namespace {

Eigen::Vector3d ToVector(const config::Vector3& v) { return Eigen::Vector3d(v.x(), v.y(), v.z()); }

IterationWindow ToWindow(const config::IterationWindow& w) {
  return IterationWindow{w.first(), w.last()};
}

DemonstrationSource ToSource(const config::DemonstrationSource& source,
                             const control::ControllerGains& gains,
                             const config::SquigglyConfig& squiggly) {
  DemonstrationSource out;
  switch (source.kind()) {
    case config::DemonstrationSource::HIGH_QUALITY:
      out.spec.kind = control::DemoKind::kHighQuality;
      break;
    case config::DemonstrationSource::TARGET_OFFSET:
      out.spec.kind = control::DemoKind::kTargetOffset;
      break;
    case config::DemonstrationSource::SQUIGGLY: out.spec.kind = control::DemoKind::kSquiggly; break;
    case config::DemonstrationSource::RANDOM: out.spec.kind = control::DemoKind::kRandom; break;
  }
  out.spec.target_offset_m = source.target_offset_m();
  out.spec.noise_variance = source.squiggly_variance();
  out.spec.squiggly = squiggly.noise() == config::SquigglyConfig::WHITE
                          ? control::SquigglyNoise::kWhite
                          : control::SquigglyNoise::kSmoothed;
  out.spec.squiggly_std = squiggly.std();
  out.spec.gains = gains;
  out.random_variance = source.random_variance();
  return out;
}

ComputeLevel ToComputeLevel(config::ComputeConfig::Level level);

dynamics::GmmPriorOptions ToPrior(const config::GmmPriorConfig& c, int samples_per_condition,
                                  ComputeLevel level) {
  dynamics::GmmPriorOptions out;
  out.max_trajectories = c.max_trajectories();
  // The dynamics prior buffer has no replace mode; replacing the buffer by the N new samples is
  // keeping exactly the newest N trajectories, since every iteration adds N.
  if (c.buffer_mode() == config::GmmPriorConfig::REPLACE)
    out.max_trajectories = samples_per_condition;
  out.min_clusters = c.min_clusters();
  out.max_clusters = c.max_clusters();
  out.min_samples_per_cluster = c.min_samples_per_cluster();
  out.strength = c.strength();
  out.gmm.em_max_iterations = c.em_max_iterations();
  // The GMM's stopping test is a gain per point (nats), not the reference's relative test
  // (GmmOptions::em_tolerance).
  out.gmm.em_tolerance = c.em_tolerance();
  out.gmm.em_jitter = c.em_jitter();
  out.gmm.em_reboot_mass = c.em_reboot_mass();
  out.gmm.warm_start = c.warm_start();
  out.gmm.compute_level = level;
  return out;
}

ComputeLevel ToComputeLevel(config::ComputeConfig::Level level) {
  switch (level) {
    case config::ComputeConfig::X86_64_V3: return ComputeLevel::kX86_64_v3;
    case config::ComputeConfig::X86_64_V4: return ComputeLevel::kX86_64_v4;
    case config::ComputeConfig::BASELINE: break;
  }
  return ComputeLevel::kBaseline;
}

sim::QuadcopterParams ToPlant(const config::PlantConfig& plant) {
  sim::QuadcopterParams out;
  out.mass_kg = plant.mass_kg();
  out.gravity_mps2 = plant.gravity_mps2();
  out.inertia_kgm2 = ToVector(plant.inertia_kgm2());
  out.drag_Ns2pm2 = ToVector(plant.drag());
  out.action_limit << plant.limits().thrust_n(), plant.limits().moment_x_nm(),
      plant.limits().moment_y_nm(), plant.limits().moment_z_nm();
  return out;
}

control::ControllerGains ToGains(const config::DemonstratorConfig& demonstrator) {
  control::ControllerGains gains = demonstrator.gains() == config::DemonstratorConfig::THESIS
                                       ? control::ControllerGains::Thesis()
                                       : control::ControllerGains::Smooth();
  gains.reference_x_axis = ToVector(demonstrator.reference_x_axis());
  return gains;
}

}  // namespace

Status CheckComputeLevelOf(const config::ExperimentConfig& config) {
  return CheckComputeLevel(ToComputeLevel(config.compute().level()));
}

RotorPlantSettings RotorPlantFromConfig(const config::ExperimentConfig& unresolved) {
  const config::ExperimentConfig config = config::Resolved(unresolved);
  const config::RotorConfig& rotor = config.plant().rotor();
  RotorPlantSettings out;
  out.params.body = ToPlant(config.plant());
  out.params.lift_coefficient = rotor.lift_coefficient();
  out.params.drag_torque_coefficient = rotor.drag_torque_coefficient();
  out.params.propeller_inertia_kgm2 = rotor.propeller_inertia_kgm2();
  out.params.max_motor_torque_nm = rotor.max_motor_torque_nm();
  out.params.arm_x_m = rotor.arm_x_m();
  out.params.arm_y_m = rotor.arm_y_m();
  out.params.rate_gain = rotor.rate_gain();
  out.integration_step_s = rotor.integration_step_s();
  return out;
}

control::ControllerGains DemonstratorFromConfig(const config::ExperimentConfig& config) {
  return ToGains(config::Resolved(config).demonstrator());
}

MdgpsOptions FromConfig(const config::ExperimentConfig& unresolved) {
  const config::ExperimentConfig config = config::Resolved(unresolved);
  MdgpsOptions o;
  const config::PlantConfig& plant = config.plant();
  if (plant.kind() != config::PlantConfig::SIMPLE) {
    throw std::invalid_argument("plant.kind: MD-GPS runs on the simplified plant only");
  }
  o.plant = ToPlant(plant);
  o.dt_s = plant.dt_s();
  o.substeps = plant.substeps();
  o.T = plant.horizon_steps();

  o.conditions = config.conditions().training();
  o.held_out_conditions = config.conditions().held_out();
  o.position_half_range_m = config.conditions().position_half_range_m();
  o.samples_per_condition = config.samples_per_condition();
  o.iterations = config.iterations();
  o.target = ToVector(config.cost().target());
  o.unstable_distance_m = config.cost().unstable_distance_m();
  o.demonstration_cost_iterations = config.cost().demonstration_cost_iterations();

  const control::ControllerGains gains = ToGains(config.demonstrator());
  const config::SquigglyConfig& squiggly = config.demonstrator().squiggly();
  const config::DemonstrationsConfig& demos = config.demonstrations();
  o.sub_policy_source = ToSource(demos.sub_policy(), gains, squiggly);
  o.sub_policy.regression_rollouts = demos.regression_rollouts();
  o.sub_policy.regression_noise_variance = demos.regression_noise_variance();
  o.sub_policy.ridge_lambda = demos.ridge_lambda();
  o.sub_policy.ridge_lambda_relative = 0.0;  // off: not settings (demonstration.h)
  o.sub_policy.pooling_half_width = 0;
  o.sub_policy.sub_policy_variance = demos.sub_policy_variance();
  o.sub_policy.variance_discount = demos.variance_discount();
  o.sub_policy.schedule_direction =
      demos.schedule_direction() == config::DemonstrationsConfig::REVERSED
          ? control::VarianceScheduleDirection::kReversed
          : control::VarianceScheduleDirection::kAsPrinted;

  o.noise.smooth = config.noise().smooth();
  o.noise.smooth_sigma_steps = config.noise().smooth_sigma_steps();
  o.noise.renormalise = config.noise().renormalise();
  o.noise.truncate_sigmas = config.noise().truncate_sigmas();

  o.dynamics_prior = ToPrior(config.dynamics().prior(), o.samples_per_condition,
                             ToComputeLevel(config.compute().level()));
  o.dynamics_fit.regularization = config.dynamics().regularization();
  o.dynamics_fit.initial_state_variance = config.dynamics().initial_state_variance();
  // Not a setting: the thesis's NIW form (dynamics_fit.h); the reference's is for tests against it.
  o.dynamics_fit.initial_state_form = dynamics::InitialStatePriorForm::kNiw;
  const config::GmmPriorConfig& policy_prior = config.policy_linearization().prior();
  o.policy_prior =
      ToPrior(policy_prior, o.samples_per_condition, ToComputeLevel(config.compute().level()));
  o.policy_prior.max_trajectories = policy_prior.max_trajectories();  // the buffer has its own mode
  o.policy_sample_mode = policy_prior.buffer_mode() == config::GmmPriorConfig::REPLACE
                             ? dynamics::PolicySampleMode::kReplace
                             : dynamics::PolicySampleMode::kAdd;
  o.policy_fit.state_regularization = config.policy_linearization().regularization_t0();

  const config::CStepConfig& c_step = config.c_step();
  o.c_step.dual_search = c_step.dual_search() == config::CStepConfig::QUADRATIC
                             ? traj::DualSearchMethod::kQuadraticFit
                             : traj::DualSearchMethod::kLogBisection;
  o.c_step.kl_form = c_step.kl_form() == config::CStepConfig::PREVIOUS_MARGINALS
                         ? traj::CStepKlForm::kAnchorMarginals
                         : traj::CStepKlForm::kNewMarginals;
  o.c_step.eta_min = c_step.eta_min();
  o.c_step.eta_max = c_step.eta_max();
  o.c_step.max_iterations = c_step.max_iterations();
  o.c_step.kl_tolerance = c_step.kl_tolerance();
  o.c_step.bisection_step_cap = c_step.bisection_step_cap();
  o.c_step.pd_fix_initial = c_step.pd_fix_initial();
  o.c_step.max_entropy_weight = c_step.max_entropy_weight();
  o.c_step.anchor_fallback = c_step.anchor_fallback();
  o.c_step.relative_cov_jitter = traj::kRelativeCovJitter;  // not a setting (c_step.h)
  o.eta_initial = c_step.eta_initial();

  const config::StepConfig& step = config.step();
  switch (step.rule()) {
    case config::StepConfig::GLOBAL: o.step_rule = StepRule::kGlobal; break;
    case config::StepConfig::CLASSIC: o.step_rule = StepRule::kClassic; break;
    case config::StepConfig::LAPLACE: o.step_rule = StepRule::kLaplace; break;
  }
  o.step.adaptation_factor = step.adaptation_factor();
  o.step.min_step_mult = step.min_step_mult();
  o.step.max_step_mult = step.max_step_mult();
  o.step.min_improvement_gap = step.min_improvement_gap();
  o.step.kl_step = c_step.kl_step();
  o.initial_step_mult = step.initial_step_mult();

  const config::PolicyConfig& policy = config.policy();
  o.policy.hidden_sizes.assign(policy.network().hidden_sizes().begin(),
                               policy.network().hidden_sizes().end());
  if (policy.network().activation() != config::NetworkConfig::ELU) {
    throw std::invalid_argument("policy.network.activation: only elu is implemented by the policy");
  }
  o.policy.learning_rate = policy.optimizer().learning_rate();
  o.policy.beta1 = policy.optimizer().beta1();
  o.policy.beta2 = policy.optimizer().beta2();
  o.policy.epsilon = policy.optimizer().epsilon();
  o.policy.weight_decay = policy.optimizer().weight_decay();
  o.policy.batch_size = policy.batch_size();
  o.policy.iterations = policy.iterations();
  switch (policy.covariance()) {
    case config::PolicyConfig::DIAGONAL:
      o.policy.covariance = policy::CovarianceMode::kDiagonal;
      break;
    case config::PolicyConfig::FULL: o.policy.covariance = policy::CovarianceMode::kFull; break;
    case config::PolicyConfig::CONSTANT:
      o.policy.covariance = policy::CovarianceMode::kConstant;
      break;
    case config::PolicyConfig::FROZEN: o.policy.covariance = policy::CovarianceMode::kFrozen; break;
  }
  o.policy.constant_variance = policy.constant_variance();
  o.policy.freeze_covariance_at = policy.freeze_covariance_at();
  o.policy.observation_std_floor = policy.observation_std_floor();
  o.policy.initial_variance = policy.initial_variance();
  // Not settings (global_policy.h): the reference's initialisation, a permutation per epoch.
  o.policy.init = policy::MlpInit::kReferenceNormal;
  o.policy.shuffle = policy::ShuffleMode::kEveryEpoch;
  // Every kernel that exists per level runs at the job's level (gps/base/compute_level.h): the
  // network's here, the two GMM priors' in ToPrior.
  o.policy.compute_level = ToComputeLevel(config.compute().level());

  const config::StructureConfig& structure = config.structure();
  o.supervised = ToWindow(structure.supervised());
  o.anchor_sub_policy = ToWindow(structure.anchor_sub_policy());
  o.sample_sub_policy = ToWindow(structure.sample_sub_policy());
  o.first_iteration = structure.first_iteration() == config::StructureConfig::AS_CONFIGURED
                          ? FirstIteration::kAsConfigured
                          : FirstIteration::kSubPoliciesThenCatchUp;

  const config::PretrainingConfig& pre = config.pretraining();
  o.pretrain_policy = pre.global_policy().enabled();
  o.pretrain_policy_rollouts = pre.global_policy().rollouts();
  o.pretrain_dynamics = pre.dynamics().enabled();
  o.pretrain_dynamics_rollouts = pre.dynamics().rollouts();
  o.generating = ToSource(pre.generating(), gains, squiggly);
  o.imitation = ToSource(pre.imitation(), gains, squiggly);
  o.rollout_noise_variance = pre.rollout_noise_variance();

  std::string why;
  if (!o.IsValid(&why)) throw std::invalid_argument("configuration: " + why);
  return o;
}

MdgpsOptions DefaultOptions() { return FromConfig(config::ExperimentConfig()); }

}  // namespace gps::mdgps
