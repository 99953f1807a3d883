#include "gps/mdgps/mdgps.h"

#include <cmath>
#include <cstring>

#include <gtest/gtest.h>

#include "proto/experiment.pb.h"

namespace gps::mdgps {
namespace {

// The spec defaults: an ExperimentConfig with nothing set (proto2 defaults) through FromConfig.
MdgpsOptions Defaults() { return FromConfig(config::ExperimentConfig()); }

[[maybe_unused]] std::vector<IterationReport> RunAll(const MdgpsOptions& options, std::uint64_t seed,
                                    RunStatus* status) {
  std::vector<IterationReport> reports;
  MdgpsRun run(options, seed);
  *status = run.Run([&](const IterationReport& r) { reports.push_back(r); });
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
  const MdgpsOptions spec;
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
  EXPECT_EQ(o.step_rule, StepRule::kGlobal);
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
}

TEST(FromConfigTest, MapsExperimentOverrides) {
  config::ExperimentConfig c;
  c.mutable_demonstrations()->mutable_sub_policy()->set_kind(config::DemonstrationSource::RANDOM);
  c.mutable_step()->set_rule(config::StepConfig::LAPLACE);
  c.mutable_step()->set_adaptation_factor(4.0);
  c.mutable_structure()->mutable_anchor_sub_policy()->set_first(0);
  c.mutable_structure()->mutable_anchor_sub_policy()->set_last(0);
  c.mutable_pretraining()->mutable_global_policy()->set_enabled(false);
  c.mutable_cost()->set_demonstration_cost_iterations(5);
  const MdgpsOptions o = FromConfig(c);
  EXPECT_EQ(o.sub_policy_source.spec.kind, control::DemoKind::kRandom);
  EXPECT_EQ(o.step_rule, StepRule::kLaplace);
  EXPECT_DOUBLE_EQ(o.step.adaptation_factor, 4.0);
  EXPECT_FALSE(o.anchor_sub_policy.Contains(1));
  EXPECT_FALSE(o.pretrain_policy);
  EXPECT_TRUE(o.pretrain_dynamics);
  EXPECT_EQ(o.demonstration_cost_iterations, 5);
  config::ExperimentConfig rotor;
  rotor.mutable_plant()->set_kind(config::PlantConfig::ROTOR);
  EXPECT_THROW(FromConfig(rotor), std::invalid_argument);
}

}  // namespace
}  // namespace gps::mdgps
