#include "gps/mdgps/mdgps.h"

#include <cmath>
#include <cstring>

#include <gtest/gtest.h>

#include "proto/experiment.pb.h"

namespace gps::mdgps {
namespace {

// The defaults: an ExperimentConfig with nothing set (proto2 defaults) through FromConfig.
MdgpsOptions Defaults() { return DefaultOptions(); }

std::vector<IterationReport> RunAll(const MdgpsOptions& options, std::uint64_t seed,
                                    RunStatus* status) {
  std::vector<IterationReport> reports;
  MdgpsRun run(options, seed);
  *status = run.Run([&](const IterationReport& r) {
    reports.push_back(r);
    return IterationAction::kContinue;
  });
  return reports;
}

TEST(IterationWindowTest, CountsFromOneWithOpenEnd) {
  EXPECT_TRUE((IterationWindow{1, 4}.Contains(1)));
  EXPECT_TRUE((IterationWindow{1, 4}.Contains(4)));
  EXPECT_FALSE((IterationWindow{1, 4}.Contains(5)));
  EXPECT_TRUE((IterationWindow{1, 0}.Contains(1000)));
  EXPECT_FALSE((IterationWindow{0, 0}.Contains(1)));
  EXPECT_FALSE((IterationWindow{3, 0}.Contains(2)));
}

TEST(FromConfigTest, DefaultConfigGivesSpecDefaults) {
  const MdgpsOptions o = Defaults();
  EXPECT_EQ(o.T, 80);
  EXPECT_EQ(o.conditions, 4);
  EXPECT_EQ(o.held_out_conditions, 8);
  EXPECT_EQ(o.samples_per_condition, 5);
  EXPECT_EQ(o.iterations, 50);
  EXPECT_DOUBLE_EQ(o.dt_s, 0.03);
  EXPECT_DOUBLE_EQ(o.plant.inertia_kgm2.z(), 8.801e-3);
  EXPECT_EQ(o.policy.hidden_sizes, (std::vector<int>{200, 100}));
  EXPECT_EQ(o.policy.iterations, 1000);
  EXPECT_DOUBLE_EQ(o.step.kl_step, 0.1);
  EXPECT_DOUBLE_EQ(o.step.adaptation_factor, 1.33);
  EXPECT_EQ(o.step_rule, StepRule::kLaplace);
  EXPECT_EQ(o.anchor_sub_policy.first, 1);
  EXPECT_EQ(o.anchor_sub_policy.last, 4);
  EXPECT_EQ(o.sample_sub_policy.last, 9);
  EXPECT_EQ(o.supervised.first, 1);
  EXPECT_EQ(o.supervised.last, 0);
  EXPECT_TRUE(o.pretrain_policy && o.pretrain_dynamics);
  EXPECT_EQ(o.pretrain_policy_rollouts, 30);
  EXPECT_EQ(o.sub_policy_source.spec.kind, control::DemoKind::kHighQuality);
  EXPECT_EQ(o.dynamics_prior.max_trajectories, 10);
  EXPECT_DOUBLE_EQ(o.noise.smooth_sigma_steps, 2.0);
  EXPECT_EQ(o.demonstration_cost_iterations, 0);
  // The settled readings (docs/reproduction.md): smooth demonstrator gains, smoothed squiggly
  // noise, pi_theta's covariance held from iteration 10, the reference's step rule and its start
  // of a vanilla run.
  EXPECT_EQ(o.sub_policy_source.spec.gains.K_omega.z(),
            control::ControllerGains::Smooth().K_omega.z());
  EXPECT_EQ(o.sub_policy_source.spec.squiggly, control::SquigglyNoise::kSmoothed);
  EXPECT_DOUBLE_EQ(o.sub_policy_source.spec.squiggly_std, 0.1);
  EXPECT_EQ(o.policy.covariance, policy::CovarianceMode::kFrozen);
  EXPECT_EQ(o.policy.freeze_covariance_at, 10);
  EXPECT_EQ(o.first_iteration, FirstIteration::kAsConfigured);
}

TEST(FromConfigTest, MapsExperimentOverrides) {
  config::ExperimentConfig c;
  c.mutable_demonstrations()->mutable_sub_policy()->set_kind(config::DemonstrationSource::RANDOM);
  c.mutable_step()->set_rule(config::StepConfig::GLOBAL);
  c.mutable_step()->set_adaptation_factor(4.0);
  c.mutable_structure()->mutable_anchor_sub_policy()->set_first(0);
  c.mutable_structure()->mutable_anchor_sub_policy()->set_last(0);
  c.mutable_pretraining()->mutable_global_policy()->set_enabled(false);
  c.mutable_cost()->set_demonstration_cost_iterations(5);
  const MdgpsOptions o = FromConfig(c);
  EXPECT_EQ(o.sub_policy_source.spec.kind, control::DemoKind::kRandom);
  EXPECT_EQ(o.step_rule, StepRule::kGlobal);
  EXPECT_DOUBLE_EQ(o.step.adaptation_factor, 4.0);
  EXPECT_FALSE(o.anchor_sub_policy.Contains(1));
  EXPECT_FALSE(o.pretrain_policy);
  EXPECT_TRUE(o.pretrain_dynamics);
  EXPECT_EQ(o.demonstration_cost_iterations, 5);
  config::ExperimentConfig rotor;
  rotor.mutable_plant()->set_kind(config::PlantConfig::ROTOR);
  EXPECT_THROW(FromConfig(rotor), std::invalid_argument);
}

bool Same(double a, double b) { return std::memcmp(&a, &b, sizeof(double)) == 0; }
bool Same(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b) {
  return a.rows() == b.rows() && a.cols() == b.cols() &&
         std::memcmp(a.data(), b.data(), sizeof(double) * a.size()) == 0;
}
bool Same(const PolicyEvaluation& a, const PolicyEvaluation& b) {
  return Same(a.cost, b.cost) && a.unstable == b.unstable && Same(a.distance, b.distance);
}

// Every field but the wall times, bit for bit.
void ExpectIdentical(const IterationReport& a, const IterationReport& b) {
  SCOPED_TRACE("iteration " + std::to_string(a.iteration));
  EXPECT_EQ(a.iteration, b.iteration);
  EXPECT_EQ(a.sampler, b.sampler);
  EXPECT_EQ(a.anchor, b.anchor);
  EXPECT_EQ(a.demonstration_cost, b.demonstration_cost);
  EXPECT_EQ(a.unstable_count, b.unstable_count);
  EXPECT_EQ(a.s_step, b.s_step);
  EXPECT_TRUE(Same(a.s_step_loss_before, b.s_step_loss_before));
  EXPECT_TRUE(Same(a.s_step_loss_after, b.s_step_loss_after));
  ASSERT_EQ(a.conditions.size(), b.conditions.size());
  for (size_t m = 0; m < a.conditions.size(); ++m) {
    const ConditionReport& x = a.conditions[m];
    const ConditionReport& y = b.conditions[m];
    ASSERT_EQ(x.sample_costs.size(), y.sample_costs.size());
    for (size_t n = 0; n < x.sample_costs.size(); ++n)
      EXPECT_TRUE(Same(x.sample_costs[n], y.sample_costs[n]));
    EXPECT_EQ(x.sample_unstable, y.sample_unstable);
    EXPECT_TRUE(Same(x.sample_distances, y.sample_distances));
    EXPECT_TRUE(Same(x.step_mult, y.step_mult));
    EXPECT_TRUE(Same(x.epsilon, y.epsilon));
    EXPECT_TRUE(Same(x.eta, y.eta));
    EXPECT_TRUE(Same(x.kl, y.kl));
    EXPECT_TRUE(Same(x.predicted_improvement, y.predicted_improvement));
    EXPECT_TRUE(Same(x.actual_improvement, y.actual_improvement));
    EXPECT_TRUE(Same(x.predicted_cost, y.predicted_cost));
    EXPECT_EQ(x.dual_converged, y.dual_converged);
    EXPECT_EQ(x.c_step_status, y.c_step_status);
    EXPECT_EQ(x.dual_iterations, y.dual_iterations);
    EXPECT_EQ(x.pd_fixes, y.pd_fixes);
    EXPECT_TRUE(Same(x.policy, y.policy));
  }
  ASSERT_EQ(a.test.size(), b.test.size());
  for (size_t h = 0; h < a.test.size(); ++h) EXPECT_TRUE(Same(a.test[h], b.test[h]));
}

void ExpectReportShape(const IterationReport& r, const MdgpsOptions& o) {
  ASSERT_EQ(static_cast<int>(r.conditions.size()), o.conditions);
  EXPECT_EQ(static_cast<int>(r.SampleCosts().size()), o.conditions * o.samples_per_condition);
  EXPECT_EQ(static_cast<int>(r.test.size()), o.held_out_conditions);
  for (const ConditionReport& c : r.conditions) {
    EXPECT_EQ(c.sample_distances.rows(), o.samples_per_condition);
    EXPECT_EQ(c.sample_distances.cols(), o.T);
    EXPECT_EQ(c.policy.distance.size(), o.T);
    // ε = kl_step · step_mult · T (docs/algorithm.md "C-step").
    EXPECT_DOUBLE_EQ(c.epsilon, o.step.kl_step * c.step_mult * o.T);
    EXPECT_GT(c.eta, 0.0);
  }
}

// RQ-CTRL: the defaults, whose demonstrator gain set is `smooth`. (With the printed `thesis` gains
// the demonstrator's body-z rate loop is unstable at dt = 0.03: about half of the first samples
// leave the 6 m ball, measured over seeds 0-4; tests/control/demonstration_test.cc pins the cause.)
MdgpsOptions RqCtrlSmooth() {
  const config::ExperimentConfig c;
  MdgpsOptions o = FromConfig(c);
  return o;
}

TEST(MdgpsRunTest, RqCtrlFiveIterationsStaysStableAndLowersMedianCost) {
  MdgpsOptions o = RqCtrlSmooth();
  o.iterations = 5;
  RunStatus status;
  const std::vector<IterationReport> reports = RunAll(o, 1, &status);
  ASSERT_TRUE(status.ok) << status.ToString();
  ASSERT_EQ(reports.size(), 5u);
  for (const IterationReport& r : reports) {
    ExpectReportShape(r, o);
    EXPECT_EQ(r.unstable_count, 0) << "iteration " << r.iteration;
    EXPECT_EQ(r.sampler, SamplerKind::kSubPolicy);
    EXPECT_EQ(r.anchor,
              r.iteration <= 4 ? AnchorKind::kPreviousSubPolicy : AnchorKind::kGlobalPolicy);
    EXPECT_TRUE(r.s_step);
    EXPECT_TRUE(std::isfinite(r.s_step_loss_before) && std::isfinite(r.s_step_loss_after));
    for (const ConditionReport& c : r.conditions) {
      EXPECT_TRUE(c.dual_converged) << c.c_step_status;
      EXPECT_EQ(std::isnan(c.predicted_improvement), r.iteration == 1);
    }
  }
  EXPECT_LT(reports.back().MedianSampleCost(), reports.front().MedianSampleCost());
  // The first S-step starts from the pre-trained network on new targets and must fit them better.
  // (Later S-steps are not asserted: with the warm-started Adam state the total loss has been seen
  // to rise within an S-step; reported to the policy library.)
  EXPECT_LT(reports.front().s_step_loss_after, reports.front().s_step_loss_before);
}

TEST(MdgpsRunTest, RandomInitialisationStartsMostlyUnstable) {
  MdgpsOptions o = RqCtrlSmooth();
  o.sub_policy_source.spec.kind = control::DemoKind::kRandom;  // RQ2-A
  o.iterations = 3;
  RunStatus status;
  const std::vector<IterationReport> reports = RunAll(o, 1, &status);
  ASSERT_TRUE(status.ok) << status.ToString();
  ASSERT_EQ(reports.size(), 3u);
  const int samples = o.conditions * o.samples_per_condition;
  EXPECT_GT(2 * reports[0].unstable_count, samples);
}

TEST(MdgpsRunTest, SameSeedGivesBitIdenticalReports) {
  // Reduced S-step length (200 instead of 1000 Adam steps) for test time. The structure is
  // shortened so iteration 2 samples π_θ and anchors the C-step on its linearisation, and the
  // laplace rule and demonstration cost are on, so every path of the iteration is compared.
  MdgpsOptions o = RqCtrlSmooth();
  o.iterations = 2;
  o.policy.iterations = 200;
  o.sample_sub_policy = {1, 1};
  o.anchor_sub_policy = {1, 1};
  o.demonstration_cost_iterations = 1;
  RunStatus first_status, second_status;
  const std::vector<IterationReport> first = RunAll(o, 7, &first_status);
  const std::vector<IterationReport> second = RunAll(o, 7, &second_status);
  ASSERT_TRUE(first_status.ok) << first_status.ToString();
  ASSERT_TRUE(second_status.ok) << second_status.ToString();
  ASSERT_EQ(first.size(), 2u);
  ASSERT_EQ(second.size(), 2u);
  EXPECT_EQ(first[1].sampler, SamplerKind::kGlobalPolicy);
  EXPECT_EQ(first[1].anchor, AnchorKind::kGlobalPolicy);
  EXPECT_TRUE(first[0].demonstration_cost);
  EXPECT_FALSE(first[1].demonstration_cost);
  for (int i = 0; i < 2; ++i) ExpectIdentical(first[i], second[i]);
  // A different seed gives different conditions and samples.
  RunStatus other_status;
  MdgpsOptions one = o;
  one.iterations = 1;
  const std::vector<IterationReport> other = RunAll(one, 8, &other_status);
  ASSERT_EQ(other.size(), 1u);
  EXPECT_FALSE(
      Same(other[0].conditions[0].sample_distances, first[0].conditions[0].sample_distances));
}

// A short, cheap run: 2 conditions, 20 S-step iterations.
MdgpsOptions Small(MdgpsOptions o, int iterations) {
  o.iterations = iterations;
  o.conditions = 2;
  o.held_out_conditions = 1;
  o.policy.iterations = 20;
  o.pretrain_policy_rollouts = 3;
  o.pretrain_dynamics_rollouts = 3;
  return o;
}

TEST(MdgpsRunTest, VanillaRunStartsWithTheSubPoliciesAndACatchUpSStep) {
  MdgpsOptions o = Small(Defaults(), 2);
  o.pretrain_policy = false;
  o.anchor_sub_policy = {0, 0};
  o.sample_sub_policy = {0, 0};
  o.first_iteration = FirstIteration::kSubPoliciesThenCatchUp;  // the reference's start
  RunStatus status;
  const std::vector<IterationReport> catch_up = RunAll(o, 3, &status);
  ASSERT_TRUE(status.ok) << status.ToString();
  ASSERT_EQ(catch_up.size(), 2u);
  EXPECT_TRUE(catch_up[0].catch_up_s_step);
  EXPECT_EQ(catch_up[0].sampler, SamplerKind::kSubPolicy);
  EXPECT_EQ(catch_up[0].anchor, AnchorKind::kGlobalPolicy);  // the windows still set the anchor
  EXPECT_FALSE(catch_up[1].catch_up_s_step);
  EXPECT_EQ(catch_up[1].sampler, SamplerKind::kGlobalPolicy);

  o.first_iteration = FirstIteration::kAsConfigured;
  const std::vector<IterationReport> literal = RunAll(o, 3, &status);
  ASSERT_TRUE(status.ok) << status.ToString();
  EXPECT_FALSE(literal[0].catch_up_s_step);
  EXPECT_EQ(literal[0].sampler, SamplerKind::kGlobalPolicy);
  // Different first samples: the untrained network flew in the literal reading.
  EXPECT_NE(literal[0].SampleCosts(), catch_up[0].SampleCosts());

  // The default structure samples and anchors on the sub-policies in iteration 1: no catch-up.
  const std::vector<IterationReport> standard = RunAll(Small(Defaults(), 1), 3, &status);
  ASSERT_TRUE(status.ok) << status.ToString();
  EXPECT_FALSE(standard[0].catch_up_s_step);
}

TEST(MdgpsRunTest, CovarianceModesRefitHoldOrKeepPiThetaVariance) {
  RunStatus status;
  MdgpsOptions o = Small(Defaults(), 3);
  o.policy.covariance = policy::CovarianceMode::kFrozen;
  o.policy.freeze_covariance_at = 3;
  const std::vector<IterationReport> frozen = RunAll(o, 5, &status);
  ASSERT_TRUE(status.ok) << status.ToString();
  ASSERT_EQ(frozen.size(), 3u);
  EXPECT_NE(frozen[1].policy_variance, frozen[0].policy_variance);  // refitted before iteration 3
  EXPECT_EQ(frozen[2].policy_variance, frozen[1].policy_variance);  // held from iteration 3 on

  o.policy.covariance = policy::CovarianceMode::kDiagonal;
  const std::vector<IterationReport> diagonal = RunAll(o, 5, &status);
  ASSERT_TRUE(status.ok) << status.ToString();
  EXPECT_EQ(diagonal[1].policy_variance, frozen[1].policy_variance);  // same run until then
  EXPECT_NE(diagonal[2].policy_variance, diagonal[1].policy_variance);

  o.policy.covariance = policy::CovarianceMode::kConstant;
  const std::vector<IterationReport> constant = RunAll(o, 5, &status);
  ASSERT_TRUE(status.ok) << status.ToString();
  for (const IterationReport& r : constant) {
    EXPECT_EQ(r.policy_variance, Eigen::VectorXd::Constant(4, o.policy.constant_variance));
  }
}

TEST(RunStatusTest, FailureNamesIterationConditionAndPhase) {
  RunStatus failed;
  failed.ok = false;
  failed.iteration = 3;
  failed.condition = 2;
  failed.phase = Phase::kCStep;
  failed.message = "non-PD";
  EXPECT_EQ(failed.ToString(), "iteration 3, condition 2, phase c_step: non-PD");
  RunStatus ok;
  ok.iteration = 5;
  EXPECT_EQ(ok.ToString(), "ok after 5 iterations");
}

TEST(MdgpsOptionsTest, RejectsTooFewSamples) {
  MdgpsOptions o = Defaults();
  o.samples_per_condition = 1;
  std::string why;
  EXPECT_FALSE(o.IsValid(&why));
  EXPECT_NE(why.find("samples_per_condition"), std::string::npos);
  EXPECT_THROW(MdgpsRun(o, 1), std::invalid_argument);
}

}  // namespace
}  // namespace gps::mdgps
