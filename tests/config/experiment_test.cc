#include "gps/config/experiment.h"

#include <gtest/gtest.h>
#include <sodium.h>

#include <cmath>
#include <cstdio>
#include <set>
#include <sstream>
#include <string>

#include "gps/config/diagnostics.h"
#include "gps/config/sweep.h"

namespace gps::config {
namespace {

namespace pb = google::protobuf;

std::string Exact(double v) {
  char buffer[40];
  std::snprintf(buffer, sizeof buffer, "%.17g", v);
  return buffer;
}

// Every singular field of every nested message is set.
void ExpectAllSet(const pb::Message& m, const std::string& prefix) {
  const pb::Descriptor* d = m.GetDescriptor();
  for (int i = 0; i < d->field_count(); ++i) {
    const pb::FieldDescriptor* f = d->field(i);
    const std::string path = prefix + f->name();
    if (f->is_repeated()) {
      EXPECT_GT(m.GetReflection()->FieldSize(m, f), 0) << path;
      continue;
    }
    EXPECT_TRUE(m.GetReflection()->HasField(m, f)) << path;
    if (f->cpp_type() == pb::FieldDescriptor::CPPTYPE_MESSAGE) {
      ExpectAllSet(m.GetReflection()->GetMessage(m, f), path + ".");
    }
  }
}

std::vector<Diagnostic> OverrideErrors(ExperimentConfig* config,
                                       const std::vector<std::string>& assignments) {
  try {
    ApplyOverrides(config, assignments);
  } catch (const SweepError& e) {
    return e.diagnostics();
  }
  ADD_FAILURE() << "no error for the overrides";
  return {};
}

TEST(DefaultExperimentConfig, SetsEveryField) { ExpectAllSet(DefaultExperimentConfig(), ""); }

TEST(DefaultExperimentConfig, HoldsTheSpecDefaults) {
  const ExperimentConfig& c = DefaultExperimentConfig();
  // Sizes: thesis C.1.
  EXPECT_EQ(c.plant().horizon_steps(), 80);
  EXPECT_EQ(c.plant().dt_s(), 0.03);
  EXPECT_EQ(c.conditions().training(), 4);
  EXPECT_EQ(c.conditions().held_out(), 8);
  EXPECT_EQ(c.samples_per_condition(), 5);
  EXPECT_EQ(c.iterations(), 50);
  // docs/quadcopter.md and table D.1 (fields with a (default_text)).
  EXPECT_EQ(c.plant().inertia_kgm2().x(), 4.856e-3);
  EXPECT_EQ(c.plant().inertia_kgm2().z(), 8.801e-3);
  EXPECT_EQ(c.plant().drag().y(), 4.33e-3);
  EXPECT_EQ(c.plant().limits().moment_z_nm(), 3.2);
  EXPECT_EQ(c.demonstrator().reference_x_axis().x(), 1.0);
  EXPECT_EQ(c.demonstrator().reference_x_axis().y(), 0.0);
  // docs/quadcopter.md "Sub-policies from demonstrations".
  EXPECT_EQ(c.demonstrations().regression_rollouts(), 40);
  EXPECT_EQ(c.demonstrations().ridge_lambda(), 1e-6);
  EXPECT_EQ(c.demonstrations().sub_policy_variance(), 1e-2);
  EXPECT_EQ(c.demonstrations().variance_discount(), 1.0);
  EXPECT_EQ(c.demonstrations().sub_policy().kind(), DemonstrationSource::HIGH_QUALITY);
  // docs/algorithm.md "Dynamics", "C-step", "S-step" and "Step size".
  EXPECT_EQ(c.noise().smooth_sigma_steps(), 2.0);
  EXPECT_EQ(c.dynamics().prior().max_trajectories(), 10);
  EXPECT_EQ(c.dynamics().prior().max_clusters(), 1000);
  EXPECT_EQ(c.dynamics().regularization(), 1e-6);
  EXPECT_EQ(c.policy_linearization().prior().SerializeAsString(),
            c.dynamics().prior().SerializeAsString());  // thesis C.5 = C.4
  EXPECT_EQ(c.c_step().kl_step(), 0.1);
  EXPECT_EQ(c.c_step().eta_max(), 1e16);
  EXPECT_EQ(c.c_step().max_iterations(), 50);
  EXPECT_EQ(c.step().rule(), StepConfig::LAPLACE);
  EXPECT_EQ(c.step().adaptation_factor(), 1.33);
  EXPECT_EQ(c.step().min_step_mult(), 0.01);
  EXPECT_EQ(c.step().max_step_mult(), 3.0);
  ASSERT_EQ(c.policy().network().hidden_sizes_size(), 2);
  EXPECT_EQ(c.policy().network().hidden_sizes(0), 200);
  EXPECT_EQ(c.policy().network().hidden_sizes(1), 100);
  EXPECT_EQ(c.policy().optimizer().weight_decay(), 5e-3);
  EXPECT_EQ(c.policy().batch_size(), 25);
  EXPECT_EQ(c.policy().iterations(), 1000);
  EXPECT_EQ(c.policy().covariance(), PolicyConfig::FROZEN);
  EXPECT_EQ(c.policy().freeze_covariance_at(), 10);
  EXPECT_EQ(c.demonstrator().gains(), DemonstratorConfig::SMOOTH);
  EXPECT_EQ(c.demonstrator().squiggly().noise(), SquigglyConfig::SMOOTHED);
  EXPECT_EQ(c.structure().first_iteration(), StructureConfig::AS_CONFIGURED);
  // Training structure, thesis C.1.
  EXPECT_EQ(c.structure().supervised().first(), 1);
  EXPECT_EQ(c.structure().supervised().last(), 0);
  EXPECT_EQ(c.structure().anchor_sub_policy().first(), 1);
  EXPECT_EQ(c.structure().anchor_sub_policy().last(), 4);
  EXPECT_EQ(c.structure().sample_sub_policy().last(), 9);
  EXPECT_TRUE(c.pretraining().global_policy().enabled());
  EXPECT_EQ(c.pretraining().dynamics().rollouts(), 30);
  EXPECT_TRUE(CheckConfig(c).empty());
}

TEST(Resolved, FillsOnlyUnsetFieldsAndKeepsMessageDefaults) {
  ExperimentConfig partial;
  partial.mutable_structure()->mutable_sample_sub_policy()->set_first(2);
  partial.mutable_policy()->mutable_network()->add_hidden_sizes(64);
  const ExperimentConfig r = Resolved(partial);
  EXPECT_EQ(r.structure().sample_sub_policy().first(), 2);
  EXPECT_EQ(r.structure().sample_sub_policy().last(), 9);  // (default_text), not the type's 0
  ASSERT_EQ(r.policy().network().hidden_sizes_size(), 1);  // a set list is kept whole
  EXPECT_EQ(r.policy().network().hidden_sizes(0), 64);
  // The reference axis default (1, 0, 0) comes from (default_text); a partial set keeps it.
  ExperimentConfig axis;
  axis.mutable_demonstrator()->mutable_reference_x_axis()->set_y(0.5);
  EXPECT_EQ(Resolved(axis).demonstrator().reference_x_axis().x(), 1.0);
  EXPECT_EQ(Resolved(axis).demonstrator().reference_x_axis().y(), 0.5);
  EXPECT_EQ(CanonicalText(ExperimentConfig()), CanonicalText(DefaultExperimentConfig()));
}

TEST(InWindow, FirstLastSemantics) {
  IterationWindow w;
  w.set_first(1);
  w.set_last(4);
  EXPECT_FALSE(InWindow(w, 0));
  EXPECT_TRUE(InWindow(w, 1));
  EXPECT_TRUE(InWindow(w, 4));
  EXPECT_FALSE(InWindow(w, 5));
  w.set_last(0);  // open-ended
  EXPECT_TRUE(InWindow(w, 1000));
  w.set_first(0);  // never
  EXPECT_FALSE(InWindow(w, 1));
  EXPECT_FALSE(InWindow(w, 50));
}

TEST(CanonicalText, ListsEveryLeafInDeclarationOrderWithExactValues) {
  const std::string text = CanonicalText(DefaultExperimentConfig());
  std::istringstream in(text);
  std::vector<std::string> lines;
  for (std::string line; std::getline(in, line);) lines.push_back(line);
  EXPECT_EQ(lines.front(), "plant.kind=simple");
  // The last field of ExperimentConfig that an MD-GPS experiment's text lists (algorithm, bc and
  // dagger are left out of it, so the job ids of earlier sweeps stay).
  EXPECT_EQ(lines.back(), "compute.level=baseline");
  std::set<std::string> unique(lines.begin(), lines.end());
  EXPECT_EQ(unique.size(), lines.size());
  auto has = [&](const std::string& l) {
    return std::find(lines.begin(), lines.end(), l) != lines.end();
  };
  EXPECT_TRUE(has("step.adaptation_factor=" + Exact(1.33)));
  EXPECT_TRUE(has("plant.dt_s=" + Exact(0.03)));
  EXPECT_TRUE(has("c_step.eta_max=" + Exact(1e16)));
  EXPECT_TRUE(has("policy.network.hidden_sizes=[200,100]"));
  EXPECT_TRUE(has("structure.anchor_sub_policy.last=4"));
  EXPECT_TRUE(has("noise.smooth=true"));
  EXPECT_TRUE(has("demonstrations.schedule_direction=printed"));
  // Order: plant before iterations, windows in declaration order.
  const auto pos = [&](const std::string& prefix) { return text.find("\n" + prefix); };
  EXPECT_LT(pos("structure.supervised.first"), pos("structure.anchor_sub_policy.first"));
  EXPECT_LT(pos("structure.anchor_sub_policy.first"), pos("structure.sample_sub_policy.first"));
}

TEST(CanonicalText, AnMdgpsExperimentLeavesOutTheBaselinesSettings) {
  // The job ids of the sweeps from before the imitation baselines stay what they were: an MD-GPS
  // experiment's text names neither the algorithm nor the blocks it does not read.
  ExperimentConfig mdgps;
  const std::string text = CanonicalText(mdgps);
  EXPECT_EQ(text.find("algorithm="), std::string::npos);
  EXPECT_EQ(text.find("bc."), std::string::npos);
  EXPECT_EQ(text.find("dagger."), std::string::npos);
  mdgps.mutable_dagger()->set_beta_decay(0.9);  // not read by MD-GPS: the same job
  EXPECT_EQ(JobId(mdgps, 1), JobId(ExperimentConfig(), 1));
  ExperimentConfig bc;
  bc.set_algorithm(ExperimentConfig::BC);
  const std::string bc_text = CanonicalText(bc);
  EXPECT_NE(bc_text.find("algorithm=bc\n"), std::string::npos);
  EXPECT_NE(bc_text.find("bc.noise_variance="), std::string::npos);
  EXPECT_NE(JobId(bc, 1), JobId(ExperimentConfig(), 1));
  ExperimentConfig dagger = bc;
  dagger.set_algorithm(ExperimentConfig::DAGGER);
  EXPECT_NE(JobId(dagger, 1), JobId(bc, 1));
  dagger.mutable_dagger()->set_beta_decay(0.9);
  EXPECT_NE(CanonicalText(dagger).find("dagger.beta_decay=0.90000000000000002\n"),
            std::string::npos);
}

TEST(CanonicalText, IsExactToTheLastBit) {
  ExperimentConfig a = DefaultExperimentConfig();
  ExperimentConfig b = a;
  b.mutable_step()->set_adaptation_factor(std::nextafter(1.33, 2.0));
  EXPECT_NE(CanonicalText(a), CanonicalText(b));
  EXPECT_NE(JobId(a, 0), JobId(b, 0));
}

TEST(JobId, IsBlake2bOfVersionCanonicalTextAndSeed) {
  ASSERT_GE(sodium_init(), 0);
  const ExperimentConfig& c = DefaultExperimentConfig();
  const std::string text = CanonicalText(c);
  const std::string message =
      std::string("gpsfarm-job-v1") + "\n" + std::to_string(text.size()) + "\n" + text + "seed=3\n";
  unsigned char hash[16];
  crypto_generichash(hash, sizeof hash, reinterpret_cast<const unsigned char*>(message.data()),
                     message.size(), nullptr, 0);
  std::string hex;
  for (unsigned char byte : hash) {
    char two[3];
    std::snprintf(two, sizeof two, "%02x", byte);
    hex += two;
  }
  EXPECT_EQ(JobId(c, 3), hex);
  EXPECT_EQ(JobId(c, 3).size(), 32u);
  EXPECT_NE(JobId(c, 3), JobId(c, 4));
  EXPECT_EQ(JobId(c, 3), JobId(ExperimentConfig(), 3));  // unset = default
}

TEST(ResolvedConfigText, ReadsBackToTheSameConfiguration) {
  ExperimentConfig c = DefaultExperimentConfig();
  c.mutable_step()->set_adaptation_factor(1.15);
  c.mutable_step()->set_rule(StepConfig::CLASSIC);
  c.mutable_policy()->mutable_network()->clear_hidden_sizes();
  c.mutable_policy()->mutable_network()->add_hidden_sizes(64);
  c.mutable_policy()->mutable_network()->add_hidden_sizes(32);
  c.mutable_structure()->mutable_anchor_sub_policy()->set_first(0);
  c.mutable_structure()->mutable_anchor_sub_policy()->set_last(0);
  c.mutable_noise()->set_smooth(false);
  c.mutable_c_step()->set_eta_min(1.0 / 3.0);
  const std::string resolved = ResolvedConfigText(c);
  EXPECT_NE(resolved.find("  adaptation_factor: 1.15  # "), std::string::npos);
  EXPECT_NE(resolved.find("    hidden_sizes: [64, 32]  # hidden layer widths\n"),
            std::string::npos);
  // Indent the text under `defaults:` of a one-experiment sweep and load it back.
  std::string sweep = "name: roundtrip\nseeds: 1\ndefaults:\n";
  std::istringstream in(resolved);
  for (std::string line; std::getline(in, line);) sweep += "  " + line + "\n";
  sweep += "experiments:\n  only: {}\n";
  const Sweep loaded = LoadSweepText(sweep, "roundtrip.yaml");
  ASSERT_EQ(loaded.experiments.size(), 1u);
  EXPECT_EQ(CanonicalText(loaded.experiments[0].config), CanonicalText(c));
}

TEST(ApplyOverride, SetsScalarsEnumsListsAndGroups) {
  ExperimentConfig c = DefaultExperimentConfig();
  ApplyOverrides(&c, {"step.adaptation_factor=2.0", "step.rule=classic",
                      "policy.network.hidden_sizes=[64, 64, 32]", "noise.smooth=false",
                      "structure.anchor_sub_policy={first: 1, last: 9}", "iterations = 7"});
  EXPECT_EQ(c.step().adaptation_factor(), 2.0);
  EXPECT_EQ(c.step().rule(), StepConfig::CLASSIC);
  EXPECT_EQ(c.policy().network().hidden_sizes_size(), 3);
  EXPECT_FALSE(c.noise().smooth());
  EXPECT_EQ(c.structure().anchor_sub_policy().last(), 9);
  EXPECT_EQ(c.iterations(), 7);
  EXPECT_EQ(c.plant().horizon_steps(), 80);  // untouched
}

TEST(ApplyOverride, RejectsBadKeysAndValuesWithColumns) {
  const ExperimentConfig before = DefaultExperimentConfig();
  ExperimentConfig c = before;
  std::vector<Diagnostic> errors = OverrideErrors(&c, {"step.adaptation_factr=1.5"});
  ASSERT_EQ(errors.size(), 1u);
  EXPECT_EQ(errors[0].ToString(),
            "--set:1:6: step.adaptation_factr: unknown key 'adaptation_factr'; did you mean "
            "'adaptation_factor'?");
  EXPECT_EQ(CanonicalText(c), CanonicalText(before));  // unchanged

  errors = OverrideErrors(&c, {"iterations=lots", "step.rule=clasic", "conditions.training=0"});
  ASSERT_EQ(errors.size(), 3u);
  EXPECT_EQ(errors[0].ToString(), "--set:1:12: iterations: expected an integer, got 'lots'");
  EXPECT_EQ(errors[1].ToString(),
            "--set:2:11: step.rule: unknown value 'clasic'; did you mean 'classic'?");
  EXPECT_EQ(errors[2].ToString(), "--set:3:21: conditions.training: must be at least 1, got 0");

  errors = OverrideErrors(&c, {"structure.anchor_sub_policy.first=5"});
  ASSERT_EQ(errors.size(), 1u);
  EXPECT_EQ(errors[0].ToString(),
            "--set:1:29: structure.anchor_sub_policy.first: window ends at iteration 4 before it "
            "starts at iteration 5");

  errors = OverrideErrors(&c, {"no equals sign"});
  ASSERT_EQ(errors.size(), 1u);
  EXPECT_EQ(errors[0].line, 1);
  EXPECT_NE(errors[0].message.find("expected key.path=value"), std::string::npos);

  errors = OverrideErrors(&c, {"plant.kind.x=1"});
  ASSERT_EQ(errors.size(), 1u);
  EXPECT_EQ(errors[0].ToString(),
            "--set:1:7: plant.kind: 'kind' is a single setting, not a group of settings");
  EXPECT_EQ(CanonicalText(c), CanonicalText(before));
}

// A removed key (reserved in the .proto: it configured nothing) is an error naming source, line,
// column and key in what a user writes, and skipped in a stored configuration of an earlier
// version, which names every key of its day.
TEST(RemovedKeys, AreRefusedInSweepsAndSkippedInStoredConfigurations) {
  ExperimentConfig c = DefaultExperimentConfig();
  std::vector<Diagnostic> errors =
      OverrideErrors(&c, {"policy_linearization.prior.em_init_jitter=2e-6"});
  ASSERT_EQ(errors.size(), 1u);
  EXPECT_EQ(errors[0].ToString(),
            "--set:1:28: policy_linearization.prior.em_init_jitter: 'em_init_jitter' was removed: "
            "no run ever read it, so setting it changed nothing; delete it (sweeps/README.md "
            "\"Removed keys\")");
  const std::string sweep =
      "name: old\nseeds: 1\nexperiments:\n  E:\n    set:\n      dynamics:\n        prior:\n"
      "          em_init_jitter: 2.0e-6\n";
  try {
    LoadSweepText(sweep, "old.yaml");
    ADD_FAILURE() << "a sweep that sets a removed key loaded";
  } catch (const SweepError& e) {
    EXPECT_NE(std::string(e.what()).find("old.yaml:8:11: experiments.E.set.dynamics.prior."
                                         "em_init_jitter: 'em_init_jitter' was removed"),
              std::string::npos)
        << e.what();
  }
  // What an earlier version stored: the resolved text with the removed key in it.
  ExperimentConfig changed = DefaultExperimentConfig();
  changed.mutable_step()->set_adaptation_factor(2.0);
  std::string stored = ResolvedConfigText(changed);
  const std::size_t at = stored.find("\n    em_jitter:");  // dynamics.prior, where it stood
  ASSERT_NE(at, std::string::npos) << stored;
  stored.insert(at, "\n    em_init_jitter: 2e-06  # covariance jitter at random initialisation");
  ExperimentConfig parsed;
  ASSERT_TRUE(ParseResolvedConfigText(stored, "stored", &parsed).ok());
  EXPECT_EQ(CanonicalText(parsed), CanonicalText(changed));
}

TEST(CountRolloutsBeforeIteration1, FollowsTheDemonstrationAndPretrainingSettings) {
  // Defaults (RQ-CTRL): 4 conditions x (1 nominal + 40 regression + 30 dynamics + 30 policy).
  const RolloutsBeforeIteration1 defaults =
      CountRolloutsBeforeIteration1(DefaultExperimentConfig());
  EXPECT_EQ(defaults.demonstration, 4 * 41);
  EXPECT_EQ(defaults.dynamics, 4 * 30);
  EXPECT_EQ(defaults.policy, 4 * 30);
  EXPECT_EQ(defaults.total(), 404);
  ExperimentConfig random = DefaultExperimentConfig();  // RQ2-A: nothing to regress
  ApplyOverrides(&random,
                 {"demonstrations.sub_policy.kind=random", "conditions.training=2",
                  "pretraining.dynamics.rollouts=5", "pretraining.global_policy.enabled=false"});
  const RolloutsBeforeIteration1 n = CountRolloutsBeforeIteration1(random);
  EXPECT_EQ(n.demonstration, 0);
  EXPECT_EQ(n.dynamics, 10);
  EXPECT_EQ(n.policy, 0);
}

TEST(CheckConfig, ReportsCrossFieldProblems) {
  ExperimentConfig c = DefaultExperimentConfig();
  c.mutable_step()->set_min_step_mult(20);
  c.mutable_demonstrations()->mutable_sub_policy()->set_kind(DemonstrationSource::SQUIGGLY);
  const std::vector<std::string> problems = CheckConfig(c);
  ASSERT_EQ(problems.size(), 3u);
  EXPECT_EQ(problems[0],
            "step.min_step_mult: step.min_step_mult (20) must be at most "
            "step.max_step_mult (3)");
  EXPECT_EQ(problems[1],
            "step.min_step_mult: step.min_step_mult (20) must be at most "
            "step.initial_step_mult (1)");
  EXPECT_EQ(problems[2],
            "demonstrations.sub_policy.squiggly_variance: kind squiggly needs a "
            "positive demonstrations.sub_policy.squiggly_variance");
}

}  // namespace
}  // namespace gps::config
