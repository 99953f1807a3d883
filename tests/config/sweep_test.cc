#include "gps/config/sweep.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <regex>
#include <set>
#include <sstream>
#include <string>

namespace gps::config {
namespace {

const std::string kThesis = std::string(GPS_SOURCE_DIR) + "/sweeps/thesis.yaml";
const std::string kQuickstart = std::string(GPS_SOURCE_DIR) + "/sweeps/quickstart.yaml";

std::string ReadFile(const std::string& path) {
  std::ifstream in(path);
  std::ostringstream out;
  out << in.rdbuf();
  return out.str();
}

std::string WriteTemp(const std::string& name, const std::string& text) {
  const std::filesystem::path dir =
      std::filesystem::temp_directory_path() / ("gps_config_test_" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  const std::string path = (dir / name).string();
  std::ofstream(path) << text;
  return path;
}

// Replaces exactly one occurrence of `from` (the test fails otherwise).
std::string ReplaceOnce(std::string text, const std::string& from, const std::string& to) {
  const std::size_t at = text.find(from);
  EXPECT_NE(at, std::string::npos) << from;
  EXPECT_EQ(text.find(from, at + 1), std::string::npos) << from;
  if (at != std::string::npos) text.replace(at, from.size(), to);
  return text;
}

std::map<std::pair<std::string, std::uint64_t>, std::string> IdsOf(const Sweep& sweep) {
  std::map<std::pair<std::string, std::uint64_t>, std::string> ids;
  for (const Job& job : sweep.Jobs()) ids[{job.experiment, job.seed}] = job.job_id;
  return ids;
}

std::vector<std::string> ErrorsOf(const std::string& text) {
  try {
    LoadSweepText(text, "t.yaml");
  } catch (const SweepError& e) {
    std::vector<std::string> out;
    for (const Diagnostic& d : e.diagnostics()) out.push_back(d.ToString());
    return out;
  }
  ADD_FAILURE() << "no error for:\n" << text;
  return {};
}

// Lines of b's canonical text that are not in a's.
std::set<std::string> ChangedLines(const ExperimentConfig& a, const ExperimentConfig& b) {
  std::set<std::string> lines_a;
  std::istringstream in_a(CanonicalText(a));
  for (std::string l; std::getline(in_a, l);) lines_a.insert(l);
  std::set<std::string> changed;
  std::istringstream in_b(CanonicalText(b));
  for (std::string l; std::getline(in_b, l);) {
    if (!lines_a.count(l)) changed.insert(l);
  }
  return changed;
}

TEST(ThesisSweep, HasEveryExperimentAndDistinctJobs) {
  const Sweep sweep = LoadSweepFile(kThesis);
  EXPECT_EQ(sweep.name, "thesis");
  EXPECT_EQ(sweep.seeds, (std::vector<std::uint64_t>{0, 1, 2, 3, 4}));
  std::vector<std::string> names;
  for (const SweepExperiment& e : sweep.experiments) names.push_back(e.name);
  EXPECT_EQ(names, (std::vector<std::string>{"RQ-CTRL", "RQ2-A", "RQ3-B", "RQ3-C", "RQ3-D", "RQ3-E",
                                             "RQ3-E-table", "RQ4-B", "RQ4-C", "RQ4-F", "RQ4-A",
                                             "RQ4-D", "RQ5-A", "RQ6-B", "RQ6-C", "RQ7-A", "RQ7-C",
                                             "RQ7-D", "RQ7-E"}));
  const std::vector<Job> jobs = sweep.Jobs();
  ASSERT_EQ(jobs.size(), 95u);
  std::set<std::string> ids;
  for (const Job& j : jobs) {
    EXPECT_EQ(j.job_id, JobId(sweep.experiments[j.experiment_index].config, j.seed));
    ids.insert(j.job_id);
  }
  EXPECT_EQ(ids.size(), 95u);
  EXPECT_EQ(sweep.source_text, ReadFile(kThesis));
  for (const SweepExperiment& e : sweep.experiments) {
    EXPECT_EQ(e.config.iterations(), 50) << e.name;
    EXPECT_FALSE(e.label.empty()) << e.name;
  }
}

TEST(ThesisSweep, PaperCodesFollowTheThesis) {
  const Sweep sweep = LoadSweepFile(kThesis);
  const std::map<std::string, std::vector<std::string>> expected = {
      {"RQ-CTRL", {"E1", "E8"}}, {"RQ2-A", {"E2"}},  {"RQ3-B", {"E3"}}, {"RQ3-C", {"E4"}},
      {"RQ3-D", {"E5"}},         {"RQ3-E", {"E6"}},  {"RQ4-B", {"E7"}}, {"RQ4-C", {"E9"}},
      {"RQ4-F", {"E10"}},        {"RQ4-A", {"E11"}}, {"RQ4-D", {"E12"}}};
  for (const SweepExperiment& e : sweep.experiments) {
    const auto it = expected.find(e.name);
    EXPECT_EQ(e.paper_codes, it == expected.end() ? std::vector<std::string>{} : it->second)
        << e.name;
  }
}

// Each row of docs/experiments.md "The experiments" differs from the control in exactly its
// overrides.
TEST(ThesisSweep, EachExperimentChangesExactlyItsRow) {
  const Sweep sweep = LoadSweepFile(kThesis);
  const ExperimentConfig& control = sweep.FindExperiment("RQ-CTRL")->config;
  EXPECT_EQ(CanonicalText(control), CanonicalText(DefaultExperimentConfig()));
  const auto x = [](double v) {
    char b[40];
    std::snprintf(b, sizeof b, "%.17g", v);
    return std::string(b);
  };
  const std::map<std::string, std::set<std::string>> rows = {
      {"RQ2-A", {"demonstrations.sub_policy.kind=random"}},
      {"RQ3-B",
       {"demonstrations.sub_policy.kind=target_offset",
        "demonstrations.sub_policy.target_offset_m=" + x(0.25),
        "pretraining.imitation.kind=target_offset",
        "pretraining.imitation.target_offset_m=" + x(0.25)}},
      {"RQ3-C",
       {"demonstrations.sub_policy.kind=target_offset",
        "demonstrations.sub_policy.target_offset_m=1", "pretraining.imitation.kind=target_offset",
        "pretraining.imitation.target_offset_m=1"}},
      {"RQ3-D",
       {"demonstrations.sub_policy.kind=squiggly",
        "demonstrations.sub_policy.squiggly_variance=7.5", "pretraining.imitation.kind=squiggly",
        "pretraining.imitation.squiggly_variance=7.5"}},
      {"RQ3-E",
       {"demonstrations.sub_policy.kind=squiggly", "demonstrations.sub_policy.squiggly_variance=15",
        "pretraining.imitation.kind=squiggly", "pretraining.imitation.squiggly_variance=15"}},
      {"RQ3-E-table",
       {"demonstrations.sub_policy.kind=squiggly",
        "demonstrations.sub_policy.squiggly_variance=7.5", "pretraining.imitation.kind=squiggly",
        "pretraining.imitation.squiggly_variance=15"}},
      {"RQ4-B", {"pretraining.global_policy.enabled=false"}},
      {"RQ4-C",
       {"pretraining.global_policy.enabled=false", "structure.anchor_sub_policy.last=9",
        "structure.sample_sub_policy.last=19"}},
      {"RQ4-F", {"structure.anchor_sub_policy.last=9", "structure.sample_sub_policy.last=19"}},
      {"RQ4-A",
       {"pretraining.global_policy.enabled=false", "structure.anchor_sub_policy.first=0",
        "structure.sample_sub_policy.first=0", "structure.anchor_sub_policy.last=0",
        "structure.sample_sub_policy.last=0"}},
      {"RQ4-D",
       {"structure.anchor_sub_policy.first=0", "structure.sample_sub_policy.first=0",
        "structure.anchor_sub_policy.last=0", "structure.sample_sub_policy.last=0"}},
      {"RQ5-A", {"pretraining.dynamics.enabled=false"}},
      {"RQ6-B", {"cost.demonstration_cost_iterations=5"}},
      {"RQ6-C", {"cost.demonstration_cost_iterations=10"}},
      {"RQ7-A", {"step.adaptation_factor=" + x(1.15)}},
      {"RQ7-C", {"step.adaptation_factor=1.5"}},
      {"RQ7-D", {"step.adaptation_factor=2"}},
      {"RQ7-E", {"step.adaptation_factor=4"}},
  };
  ASSERT_EQ(rows.size(), 18u);
  for (const auto& [name, changed] : rows) {
    const SweepExperiment* e = sweep.FindExperiment(name);
    ASSERT_NE(e, nullptr) << name;
    EXPECT_EQ(ChangedLines(control, e->config), changed) << name;
  }
}

TEST(ThesisSweep, FigureGroupsMapToTheThesisCaptions) {
  const Sweep sweep = LoadSweepFile(kThesis);
  std::map<std::string, const SweepFigure*> by_name;
  for (const SweepFigure& f : sweep.figures) by_name[f.name] = &f;
  using V = std::vector<std::string>;
  const V e7_e12 = {"RQ4-B", "RQ-CTRL", "RQ4-C", "RQ4-F", "RQ4-A", "RQ4-D"};
  const V rq7 = {"RQ7-A", "RQ-CTRL", "RQ7-C", "RQ7-D", "RQ7-E"};
  const std::map<std::string, std::pair<FigureKind, V>> expected = {
      {"fig2", {FigureKind::kCost, {"RQ-CTRL", "RQ2-A"}}},
      {"fig3", {FigureKind::kUnstable, {"RQ-CTRL", "RQ2-A"}}},
      {"fig4", {FigureKind::kDistance, {"RQ-CTRL", "RQ2-A"}}},
      {"fig5a", {FigureKind::kCost, {"RQ-CTRL", "RQ3-B", "RQ3-C"}}},
      {"fig5b", {FigureKind::kCost, {"RQ-CTRL", "RQ3-D", "RQ3-E"}}},
      {"fig6", {FigureKind::kDistance, {"RQ-CTRL", "RQ3-B", "RQ3-C"}}},
      {"fig7", {FigureKind::kDistance, {"RQ-CTRL", "RQ3-D", "RQ3-E"}}},
      {"fig8", {FigureKind::kUnstable, {"RQ3-C", "RQ3-E"}}},
      {"fig9", {FigureKind::kCost, e7_e12}},
      {"fig10", {FigureKind::kDistance, e7_e12}},
      {"fig11", {FigureKind::kUnstable, e7_e12}},
      {"fig7.1", {FigureKind::kCost, {"RQ5-A", "RQ-CTRL"}}},
      {"fig7.2", {FigureKind::kDistance, {"RQ5-A", "RQ-CTRL"}}},
      {"fig7.3", {FigureKind::kUnstable, {"RQ5-A", "RQ-CTRL"}}},
      {"fig7.4", {FigureKind::kCost, {"RQ-CTRL", "RQ6-B", "RQ6-C"}}},
      {"fig7.5", {FigureKind::kDistance, {"RQ-CTRL", "RQ6-B", "RQ6-C"}}},
      {"fig7.6", {FigureKind::kCost, rq7}},
      {"fig7.7", {FigureKind::kDistance, rq7}},
      {"fig7.8", {FigureKind::kUnstable, rq7}},
  };
  for (const auto& [name, kind_and_experiments] : expected) {
    ASSERT_TRUE(by_name.count(name)) << name;
    const SweepFigure& f = *by_name[name];
    EXPECT_EQ(f.kinds, std::vector<FigureKind>{kind_and_experiments.first}) << name;
    EXPECT_EQ(f.experiments, kind_and_experiments.second) << name;
    EXPECT_FALSE(f.title.empty()) << name;
    if (kind_and_experiments.first == FigureKind::kDistance) {
      EXPECT_EQ(f.iterations, (std::vector<int>{1, 16, 50})) << name;
    }
  }
  EXPECT_EQ(sweep.figures.size(), expected.size() + 1);  // + the RQ3-E variants group
}

TEST(QuickstartSweep, TwoExperimentsTwoSeedsTenIterations) {
  const Sweep sweep = LoadSweepFile(kQuickstart);
  ASSERT_EQ(sweep.experiments.size(), 2u);
  EXPECT_EQ(sweep.experiments[0].name, "RQ-CTRL");
  EXPECT_EQ(sweep.experiments[1].name, "RQ2-A");
  EXPECT_EQ(sweep.Jobs().size(), 4u);
  for (const SweepExperiment& e : sweep.experiments) EXPECT_EQ(e.config.iterations(), 10);
  ASSERT_EQ(sweep.figures.size(), 2u);
  EXPECT_EQ(sweep.figures[0].kinds, std::vector<FigureKind>{FigureKind::kCost});
  EXPECT_EQ(sweep.figures[1].kinds, std::vector<FigureKind>{FigureKind::kUnstable});
  // Same RQ2-A setting as the thesis sweep, but 10 iterations: different jobs.
  const Sweep thesis = LoadSweepFile(kThesis);
  EXPECT_NE(sweep.Jobs()[2].job_id, thesis.Jobs()[5].job_id);
}

TEST(JobIdentity, SurvivesReorderingCommentsAndEquivalentSpellings) {
  const std::string original = ReadFile(kThesis);
  std::string text = original;
  // Comments everywhere.
  text = std::regex_replace(text, std::regex("\n  (RQ[^:\n]*):\n"), "\n  # a new comment\n  $1:\n");
  // Keys of a flow map swapped; a nested map written as a dotted key; 1.5 written as 1.50.
  text = ReplaceOnce(text, "sub_policy: {kind: target_offset, target_offset_m: 0.25}",
                     "sub_policy: {target_offset_m: 0.25, kind: target_offset}");
  text = ReplaceOnce(text, "set: {step: {adaptation_factor: 1.15}}",
                     "set:\n      # dotted\n      step.adaptation_factor: 1.15");
  text = ReplaceOnce(text, "adaptation_factor: 1.5}", "adaptation_factor: 1.50}");
  // Two blocks of RQ4-C's set swapped.
  text = ReplaceOnce(text,
                     "      pretraining.global_policy.enabled: false\n      structure:\n"
                     "        anchor_sub_policy: {first: 1, last: 9}\n"
                     "        sample_sub_policy: {first: 1, last: 19}\n\n  # | RQ4-F",
                     "      structure:\n        sample_sub_policy: {last: 19, first: 1}\n"
                     "        anchor_sub_policy: {first: 1, last: 9}\n"
                     "      pretraining.global_policy.enabled: false\n\n  # | RQ4-F");
  // The whole RQ2-A experiment moved to the end of the experiments.
  const std::size_t begin = text.find("  # | RQ2-A");
  const std::size_t end = text.find("  # ---- RQ3");
  ASSERT_LT(begin, end);
  const std::string block = text.substr(begin, end - begin);
  text.erase(begin, end - begin);
  text = ReplaceOnce(text, "\n# The thesis's figures", "\n" + block + "\n# The thesis's figures");
  ASSERT_NE(text, original);

  const Sweep a = LoadSweepFile(kThesis);
  const Sweep b = LoadSweepFile(WriteTemp("reordered.yaml", text));
  EXPECT_EQ(IdsOf(a), IdsOf(b));
  EXPECT_EQ(b.experiments.back().name, "RQ2-A");  // file order is kept
}

TEST(JobIdentity, OneChangedSettingChangesOnlyThatExperiment) {
  const std::string text =
      ReplaceOnce(ReadFile(kThesis), "set: {step: {adaptation_factor: 4.0}}",
                  "set: {step: {adaptation_factor: 4.0, min_step_mult: 0.02}}");
  const auto before = IdsOf(LoadSweepFile(kThesis));
  const auto after = IdsOf(LoadSweepFile(WriteTemp("changed.yaml", text)));
  ASSERT_EQ(before.size(), after.size());
  int changed = 0;
  for (const auto& [key, id] : before) {
    if (key.first == "RQ7-E") {
      EXPECT_NE(after.at(key), id) << key.first << " " << key.second;
      ++changed;
    } else {
      EXPECT_EQ(after.at(key), id) << key.first << " " << key.second;
    }
  }
  EXPECT_EQ(changed, 5);
}

TEST(Grid, ExpandsToTheProductInKeyOrder) {
  const Sweep sweep = LoadSweepText(R"(name: g
seeds: [7, 3]
experiments:
  base: {}
  rq7:
    paper: E2
    set: {step.rule: classic}
    grid:
      step.adaptation_factor: [1.15, 1.5]
      policy.network.hidden_sizes: [[64], [64, 32], [8]]
figures:
  all: {experiments: [base, rq7], kind: [cost, distance]}
)",
                                    "g.yaml");
  std::vector<std::string> names;
  for (const SweepExperiment& e : sweep.experiments) names.push_back(e.name);
  EXPECT_EQ(names, (std::vector<std::string>{
                       "base", "rq7@step.adaptation_factor=1.15,policy.network.hidden_sizes=[64]",
                       "rq7@step.adaptation_factor=1.15,policy.network.hidden_sizes=[64,32]",
                       "rq7@step.adaptation_factor=1.15,policy.network.hidden_sizes=[8]",
                       "rq7@step.adaptation_factor=1.5,policy.network.hidden_sizes=[64]",
                       "rq7@step.adaptation_factor=1.5,policy.network.hidden_sizes=[64,32]",
                       "rq7@step.adaptation_factor=1.5,policy.network.hidden_sizes=[8]"}));
  const SweepExperiment& p = sweep.experiments[5];
  EXPECT_EQ(p.base_name, "rq7");
  EXPECT_EQ(p.config.step().adaptation_factor(), 1.5);
  EXPECT_EQ(p.config.step().rule(), StepConfig::CLASSIC);  // `set` applies to every point
  EXPECT_EQ(p.config.policy().network().hidden_sizes_size(), 2);
  EXPECT_EQ(p.grid_point,
            (std::vector<std::pair<std::string, std::string>>{
                {"step.adaptation_factor", "1.5"}, {"policy.network.hidden_sizes", "[64,32]"}}));
  EXPECT_EQ(sweep.Jobs().size(), 14u);
  EXPECT_EQ(sweep.Jobs()[1].seed, 3u);
  ASSERT_EQ(sweep.figures.size(), 1u);
  EXPECT_EQ(sweep.figures[0].experiments.size(), 7u);
  EXPECT_EQ(sweep.figures[0].iterations, (std::vector<int>{1, 25, 50}));  // default {1, (K+1)/2, K}
}

TEST(Grid, BadValuePointsAtTheElement) {
  EXPECT_EQ(ErrorsOf(R"(name: g
seeds: 1
experiments:
  rq7:
    grid:
      step.adaptation_factor: [1.15, 0.5]
)"),
            (std::vector<std::string>{"t.yaml:6:38: experiments.rq7.grid.step.adaptation_factor: "
                                      "must be at least 1, got 0.5"}));
}

// Found by tests/fuzz/sweep_fuzz: the second point of a grid over an unknown key
// crashed the loader (`sweep show`, and a coordinator receiving such a submit): the key's error,
// the same at every point, was recorded once, so the point after it looked valid.
// Every committed sweep loads, and the reproduction's sweeps that say their default points are
// jobs of the thesis sweep (their header comments; scripts/reproduction.sh relies on it, so each
// such job runs once) share those job ids: a setting that drifted in one file would silently run
// the "same" experiment twice with different configurations.
TEST(CommittedSweeps, LoadAndShareTheirDefaultPointsWithTheThesisSweep) {
  std::set<std::string> thesis_ids;
  for (const Job& j : LoadSweepFile(kThesis).Jobs()) thesis_ids.insert(j.job_id);
  int files = 0;
  for (const auto& entry :
       std::filesystem::directory_iterator(std::string(GPS_SOURCE_DIR) + "/sweeps")) {
    if (entry.path().extension() != ".yaml") continue;
    ++files;
    EXPECT_NO_THROW(LoadSweepFile(entry.path().string())) << entry.path();
  }
  EXPECT_GE(files, 8);

  // (file, experiment point, seeds expected in the thesis sweep)
  const std::vector<std::pair<std::string, std::string>> shared = {
      {"first-iteration", "RQ-CTRL"},
      {"first-iteration", "RQ4-A@structure.first_iteration=as_configured"},
      {"first-iteration", "RQ4-D@structure.first_iteration=as_configured"},
      {"deviations", "RQ-CTRL@policy.covariance=frozen"},
      {"deviations", "RQ3-B@policy.covariance=frozen"},
      {"deviations", "RQ3-D@policy.covariance=frozen"},
      {"deviations", "RQ3-E-std@demonstrator.squiggly.std=0.1"},
  };
  for (const auto& [file, point] : shared) {
    const Sweep sweep = LoadSweepFile(std::string(GPS_SOURCE_DIR) + "/sweeps/" + file + ".yaml");
    int found = 0;
    for (const Job& j : sweep.Jobs()) {
      if (sweep.experiments[j.experiment_index].name != point) continue;
      ++found;
      EXPECT_EQ(thesis_ids.count(j.job_id), 1u) << file << " " << point << " seed " << j.seed;
    }
    EXPECT_EQ(found, 5) << file << " " << point;
  }
  // The other reading of the vanilla start is not a thesis job.
  const Sweep first = LoadSweepFile(std::string(GPS_SOURCE_DIR) + "/sweeps/first-iteration.yaml");
  for (const Job& j : first.Jobs()) {
    const std::string& name = first.experiments[j.experiment_index].name;
    if (name.find("sub_policies_then_catch_up") != std::string::npos) {
      EXPECT_EQ(thesis_ids.count(j.job_id), 0u) << name;
    }
  }
}

TEST(Grid, UnknownKeyIsRefusedAtEveryPointWithoutCrashing) {
  EXPECT_EQ(
      ErrorsOf(R"(name: g
seeds: 1
experiments:
  rq7:
    grid:
      policy.covqriance: [diagonal, frozen]
)"),
      (std::vector<std::string>{"t.yaml:6:14: experiments.rq7.grid.policy.covqriance: unknown "
                                "key 'covqriance'; did you mean 'covariance'?"}));
}

TEST(Overrides, ApplyAfterEverySetAndGridValue) {
  const Sweep sweep = LoadSweepText(R"(name: o
seeds: 1
defaults: {iterations: 20}
overrides:
  demonstrator.gains: thesis
  iterations: 7
experiments:
  plain: {}
  own: {set: {iterations: 30, step.rule: classic}}
  rq7:
    grid: {step.adaptation_factor: [1.5, 2.0], iterations: [40]}
)",
                                    "o.yaml");
  ASSERT_EQ(sweep.experiments.size(), 4u);
  for (const SweepExperiment& e : sweep.experiments) {
    EXPECT_EQ(e.config.demonstrator().gains(), DemonstratorConfig::THESIS) << e.name;
    EXPECT_EQ(e.config.iterations(), 7) << e.name;  // over defaults, set and grid alike
  }
  EXPECT_EQ(sweep.experiments[1].config.step().rule(), StepConfig::CLASSIC);  // the rest of `set`
  EXPECT_EQ(sweep.experiments[3].config.step().adaptation_factor(), 2.0);
}

TEST(Overrides, ThatMakeTwoExperimentsIdenticalAreRefused) {
  const std::vector<std::string> errors = ErrorsOf(R"(name: o
seeds: 1
overrides: {iterations: 7}
experiments:
  a: {set: {iterations: 30}}
  b: {set: {iterations: 40}}
)");
  ASSERT_EQ(errors.size(), 1u);
  EXPECT_NE(errors[0].find("'b' has the same resolved configuration as 'a'"), std::string::npos)
      << errors[0];
}

TEST(Overrides, ABadKeyIsReportedOnceWithItsLine) {
  EXPECT_EQ(ErrorsOf(R"(name: o
seeds: 1
overrides: {step.adaptation_factr: 2}
experiments:
  a: {}
  b: {set: {iterations: 3}}
)"),
            (std::vector<std::string>{"t.yaml:3:18: overrides.step.adaptation_factr: unknown key "
                                      "'adaptation_factr'; did you mean 'adaptation_factor'?"}));
}

TEST(DeriveSweepText, RenamesAndAppendsOverridesKeepingTheFileByteForByte) {
  const std::string text = ReadFile(kThesis);
  const std::string derived = DeriveSweepText(
      text, kThesis, SweepDerivation{"thesis-gains", {"demonstrator.gains=thesis"}});
  // Everything but the name line is the file itself (comments included), then the block.
  const std::size_t name_line = text.find("name: thesis\n");
  ASSERT_NE(name_line, std::string::npos);
  EXPECT_EQ(derived.substr(0, name_line), text.substr(0, name_line));
  EXPECT_NE(derived.find("name: thesis-gains  # derived from sweep 'thesis' (--name)\n"),
            std::string::npos);
  EXPECT_TRUE(derived.ends_with("overrides:\n  demonstrator.gains: thesis\n")) << derived;

  const Sweep original = LoadSweepText(text, kThesis);
  const Sweep variant = LoadSweepText(derived, "derived");
  EXPECT_EQ(variant.name, "thesis-gains");
  ASSERT_EQ(variant.experiments.size(), original.experiments.size());
  for (std::size_t i = 0; i < original.experiments.size(); ++i) {
    // Each experiment differs from its original in the gains and nothing else.
    EXPECT_EQ(ChangedLines(original.experiments[i].config, variant.experiments[i].config),
              (std::set<std::string>{"demonstrator.gains=thesis"}))
        << original.experiments[i].name;
  }
  EXPECT_EQ(variant.figures.size(), original.figures.size());
  // Deriving is deterministic, and a rename alone changes no job id.
  EXPECT_EQ(derived,
            DeriveSweepText(text, kThesis,
                            SweepDerivation{"thesis-gains", {"demonstrator.gains=thesis"}}));
  EXPECT_EQ(
      IdsOf(LoadSweepText(DeriveSweepText(text, kThesis, SweepDerivation{"renamed", {}}), "r")),
      IdsOf(original));
}

TEST(DeriveSweepText, RefusesBadOverridesNamesAndAnExistingBlock) {
  const std::string text = "name: s\nseeds: 1\nexperiments:\n  a: {}\n";
  auto error_of = [&](const std::string& t, const SweepDerivation& d) -> std::string {
    try {
      DeriveSweepText(t, "s.yaml", d);
    } catch (const SweepError& e) {
      return e.what();
    }
    return "no error";
  };
  EXPECT_NE(error_of(text, {"", {"step.adaptation_factor=0.5"}}).find("--set:1:"),
            std::string::npos);
  EXPECT_NE(error_of(text, {"", {"no_such_key=1"}}).find("unknown key"), std::string::npos);
  EXPECT_NE(error_of(text, {"bad name!", {}}).find("--name 'bad name!'"), std::string::npos);
  EXPECT_NE(error_of(text + "overrides: {iterations: 3}\n", {"", {"iterations=4"}})
                .find("already has an 'overrides' block"),
            std::string::npos);
  EXPECT_NE(error_of("{name: s, seeds: 1, experiments: {a: {}}}", {"t", {}}).find("on one line"),
            std::string::npos);
  EXPECT_EQ(DeriveSweepText(text, "s.yaml", {}), text);  // nothing asked, nothing changed
  // A rename alone is fine with an existing block.
  EXPECT_EQ(
      LoadSweepText(DeriveSweepText(text + "overrides: {iterations: 3}\n", "s.yaml", {"t", {}}),
                    "t.yaml")
          .experiments[0]
          .config.iterations(),
      3);
}

TEST(SweepErrors, UnknownKeyWithSuggestion) {
  EXPECT_EQ(ErrorsOf(R"(name: t
seeds: 2
experiments:
  A:
    set:
      step:
        adaptation_factr: 1.5
)"),
            (std::vector<std::string>{"t.yaml:7:9: experiments.A.set.step.adaptation_factr: "
                                      "unknown key 'adaptation_factr'; did you mean "
                                      "'adaptation_factor'?"}));
  // A dotted key points at the misspelt part.
  EXPECT_EQ(ErrorsOf("name: t\nseeds: 2\nexperiments:\n  A: {set: {pretraning.dynamics.enabled: "
                     "false}}\n"),
            (std::vector<std::string>{"t.yaml:4:13: experiments.A.set.pretraning: unknown key "
                                      "'pretraning'; did you mean 'pretraining'?"}));
  EXPECT_EQ(ErrorsOf("name: t\nseeds: 2\nexperiment:\n  A: {}\n"),
            (std::vector<std::string>{
                "t.yaml:1:1: missing key 'experiments'",
                "t.yaml:3:1: experiment: unknown key 'experiment'; did you mean 'experiments'?"}));
}

TEST(SweepErrors, WrongTypes) {
  EXPECT_EQ(ErrorsOf(R"(name: t
seeds: 2
experiments:
  A:
    set:
      iterations: many
      samples_per_condition: "5"
      noise: {smooth: maybe}
      plant: 3
      step.rule: [global]
)"),
            (std::vector<std::string>{
                "t.yaml:6:19: experiments.A.set.iterations: expected an integer, got 'many'",
                "t.yaml:7:30: experiments.A.set.samples_per_condition: expected an integer, got "
                "the quoted string '5'",
                "t.yaml:8:23: experiments.A.set.noise.smooth: expected true or false, got 'maybe'",
                "t.yaml:9:14: experiments.A.set.plant: expected a map of settings (keys: kind, "
                "dt_s, substeps, horizon_steps, mass_kg, gravity_mps2, inertia_kgm2, drag, "
                "limits, rotor), got '3'",
                "t.yaml:10:18: experiments.A.set.step.rule: expected one of global | classic | "
                "laplace, got a list"}));
}

TEST(SweepErrors, OutOfRange) {
  EXPECT_EQ(ErrorsOf(R"(name: t
seeds: 2
defaults:
  demonstrations: {sub_policy_variance: -1e-2}
experiments:
  A:
    set:
      conditions.training: 0
      plant.dt_s: 0
      policy.network.hidden_sizes: []
)"),
            (std::vector<std::string>{
                "t.yaml:4:41: defaults.demonstrations.sub_policy_variance: must be greater than 0, "
                "got -1e-2",
                "t.yaml:8:28: experiments.A.set.conditions.training: must be at least 1, got 0",
                "t.yaml:9:19: experiments.A.set.plant.dt_s: must be greater than 0, got 0",
                "t.yaml:10:36: experiments.A.set.policy.network.hidden_sizes: needs at least 1 "
                "element"}));
}

TEST(SweepErrors, InconsistentWindowsAndValues) {
  EXPECT_EQ(ErrorsOf(R"(name: t
seeds: 2
defaults:
  structure.anchor_sub_policy.first: 5
experiments:
  A:
    set:
      structure:
        anchor_sub_policy: {last: 3}
  B:
    set:
      structure.sample_sub_policy: {first: 0, last: 4}
      demonstrations.sub_policy.kind: target_offset
)"),
            (std::vector<std::string>{
                // B keeps the defaults' anchor window, whose first 5 is past its last 4.
                "t.yaml:4:31: defaults.structure.anchor_sub_policy.first: window ends at "
                "iteration 4 before it starts at iteration 5",
                "t.yaml:9:29: experiments.A.set.structure.anchor_sub_policy.last: window ends at "
                "iteration 3 before it starts at iteration 5",
                "t.yaml:12:47: experiments.B.set.structure.sample_sub_policy.last: an empty "
                "window (first: 0) cannot have last: 4",
                "t.yaml:13:33: experiments.B.set.demonstrations.sub_policy.kind: kind "
                "target_offset needs a non-zero demonstrations.sub_policy.target_offset_m"}));
}

TEST(SweepErrors, FigureProblems) {
  EXPECT_EQ(ErrorsOf(R"(name: t
seeds: 2
experiments:
  RQ-CTRL: {set: {iterations: 10}}
  RQ2-A: {set: {demonstrations.sub_policy.kind: random, iterations: 10}}
figures:
  f1: {kind: cost, experiments: [RQ-CTRL, RQ2A]}
  f2: {kind: distance, experiments: [RQ-CTRL], iterations: [1, 50]}
  f3: {kind: costs, experiments: [RQ-CTRL], iterations: [1]}
  f4: {title: no experiments}
)"),
            (std::vector<std::string>{
                "t.yaml:7:43: figures.f1.experiments[1]: unknown experiment 'RQ2A'; did you mean "
                "'RQ2-A'?",
                "t.yaml:8:64: figures.f2.iterations[1]: iteration 50 is beyond the 10 iterations "
                "of the figure's shortest experiment",
                "t.yaml:9:14: figures.f3.kind: unknown figure kind 'costs'; did you mean 'cost'?",
                "t.yaml:9:57: figures.f3.iterations: iterations apply to distance figures only",
                "t.yaml:10:3: figures.f4: missing key 'experiments'"}));
}

TEST(SweepErrors, BadSeeds) {
  const std::string rest = "experiments:\n  A: {}\n";
  EXPECT_EQ(ErrorsOf("name: t\nseeds: 0\n" + rest),
            (std::vector<std::string>{
                "t.yaml:2:8: seeds: seed count must be between 1 and 1000000, got 0"}));
  EXPECT_EQ(ErrorsOf("name: t\nseeds: [1, -2, 1, x]\n" + rest),
            (std::vector<std::string>{
                "t.yaml:2:12: seeds[1]: seed must be non-negative, got -2",
                "t.yaml:2:16: seeds[2]: seed 1 is listed twice",
                "t.yaml:2:19: seeds[3]: expected a non-negative integer seed, got 'x'"}));
  EXPECT_EQ(ErrorsOf("name: t\nseeds: []\n" + rest),
            (std::vector<std::string>{"t.yaml:2:8: seeds: the list of seeds is empty"}));
  EXPECT_EQ(ErrorsOf("name: t\nseeds: {n: 3}\n" + rest),
            (std::vector<std::string>{
                "t.yaml:2:8: seeds: expected a seed count or a list of seeds, got a map"}));
}

TEST(SweepErrors, InvalidOrTruncatedYaml) {
  EXPECT_EQ(ErrorsOf("name: t\nseeds: 1\nexperiments:\n  A: {set: {iterations: 5}\n"),
            (std::vector<std::string>{"t.yaml:5:1: invalid YAML: end of map flow not found"}));
  EXPECT_EQ(ErrorsOf("name: t\nseeds: 1\nexperiments:\n  A:\n    set:\n      iterations: [1, 2\n"),
            (std::vector<std::string>{"t.yaml:7:1: invalid YAML: end of sequence flow not found"}));
  EXPECT_EQ(ErrorsOf("name: t\n  seeds: 1\n"),
            (std::vector<std::string>{"t.yaml:2:8: invalid YAML: illegal map value"}));
  EXPECT_EQ(ErrorsOf("- just\n- a list\n"),
            (std::vector<std::string>{"t.yaml:1:1: a sweep file is a map (name, seeds, defaults, "
                                      "experiments, figures), got a list"}));
}

TEST(SweepErrors, DuplicatesAndIdenticalExperimentsAndManyAtOnce) {
  EXPECT_EQ(ErrorsOf(R"(name: t
seeds: 1
experiments:
  A:
    paper: E1
    set:
      iterations: 5
      iterations: 6
  B: {paper: E1, set: {iterations: 7}}
  C: {set: {step: {rule: laplace}, step.rule: classic}}
  D: {set: {iterations: 7}}
  bad name: {}
)"),
            (std::vector<std::string>{
                "t.yaml:8:7: experiments.A.set.iterations: duplicate key (first at line 7)",
                "t.yaml:9:14: experiments.B.paper: paper code E1 already belongs to experiment 'A'",
                "t.yaml:10:41: experiments.C.set.step.rule: set more than once (first at line "
                "10, column 20)",
                "t.yaml:11:3: experiments.D: 'D' has the same resolved configuration as 'B' "
                "(their jobs would share ids)",
                "t.yaml:12:3: experiments.bad name: experiment names use only letters, digits, "
                "'_', '-' and '.'"}));
}

TEST(SweepErrors, WhatListsEveryMessageOnItsOwnLine) {
  try {
    LoadSweepText("name: t\nseeds: -1\nexperiments:\n  A: {set: {iterations: 0}}\n", "t.yaml");
    FAIL() << "no error";
  } catch (const SweepError& e) {
    EXPECT_STREQ(e.what(),
                 "t.yaml:2:8: seeds: seed count must be between 1 and 1000000, got -1\n"
                 "t.yaml:4:25: experiments.A.set.iterations: must be at least 1, got 0");
  }
  try {
    LoadSweepFile("/nonexistent/sweep.yaml");
    FAIL() << "no error";
  } catch (const SweepError& e) {
    EXPECT_STREQ(e.what(), "/nonexistent/sweep.yaml: cannot open the sweep file");
  }
}

// ---- Text validated at the edge, one schema, limits counted before the work ----------

// The message of the SweepError `text` throws (empty if it loads).
std::string LoadError(const std::string& text, const SweepLimits& limits = {}) {
  try {
    LoadSweepText(text, "t.yaml", limits);
  } catch (const SweepError& e) {
    return e.what();
  }
  return "";
}

std::string GridSweep(int axes, int values) {
  static const char* const kKeys[] = {"step.adaptation_factor", "iterations",
                                      "samples_per_condition",  "conditions.training",
                                      "conditions.held_out",    "policy.iterations"};
  std::string text = "name: t\nseeds: 1\nexperiments:\n  A:\n    grid:\n";
  for (int a = 0; a < axes; ++a) {
    text += std::string("      ") + kKeys[a] + ": [";
    for (int v = 0; v < values; ++v) {
      text += (v ? ", " : "") + (a == 0 ? "1." + std::to_string(v + 1) : std::to_string(v + 2));
    }
    text += "]\n";
  }
  return text;
}

TEST(SweepLimits, AGridIsCountedBeforeItIsExpandedAndTheMessageNamesFileGridAndCount) {
  // The issue's file: six settings of 50 values, 1.6e10 points in 1.5 kB.
  const std::string text = GridSweep(6, 50);
  EXPECT_LT(text.size(), 2000u);
  const std::string error = LoadError(text);
  EXPECT_EQ(error,
            "t.yaml:6:7: experiments.A.grid: the grid has 50 x 50 x 50 x 50 x 50 x 50 = "
            "15625000000 points, more than the limit of 10000 (raise it with "
            "--max-grid-points N)");
  // Within the grid limit, the experiments it expands to are still bounded.
  SweepLimits wide;
  wide.grid_points = std::numeric_limits<std::int64_t>::max();
  EXPECT_EQ(LoadError(text, wide),
            "t.yaml:3:1: experiments: the sweep expands to 15625000000 "
            "experiments, more than the limit of 10000 (raise it with "
            "--max-experiments N)");
  wide.experiments = wide.grid_points;
  EXPECT_EQ(LoadError(text, wide),
            "t.yaml:3:1: experiments: the sweep expands to 15625000000 "
            "experiments x 1 seed = 15625000000 jobs, more than the limit "
            "of 100000 (raise it with --max-jobs N)");
  // A grid within its limit expands as before; one point more is refused.
  SweepLimits limits;
  limits.grid_points = 9;
  EXPECT_EQ(LoadError(GridSweep(2, 3), limits), "");
  EXPECT_EQ(LoadSweepText(GridSweep(2, 3), "t.yaml", limits).experiments.size(), 9u);
  limits.grid_points = 8;
  EXPECT_NE(LoadError(GridSweep(2, 3), limits)
                .find("the grid has 3 x 3 = 9 points, more than the "
                      "limit of 8"),
            std::string::npos);
}

TEST(SweepLimits, JobsAreExperimentsTimesSeedsCountedBeforeExpansion) {
  const std::string text =
      "name: t\nseeds: 4\nexperiments:\n  A: {}\n  B:\n    grid: {iterations: [3, 4]}\n";
  SweepLimits limits;
  limits.jobs = 12;
  EXPECT_EQ(LoadSweepText(text, "t.yaml", limits).Jobs().size(), 12u);
  limits.jobs = 11;
  EXPECT_EQ(LoadError(text, limits),
            "t.yaml:3:1: experiments: the sweep expands to 3 experiments x 4 seeds = 12 jobs, "
            "more than the limit of 11 (raise it with --max-jobs N)");
  // Experiments are counted as written, then as the grids expand them.
  limits = {};
  limits.experiments = 1;
  EXPECT_EQ(LoadError(text, limits),
            "t.yaml:3:1: experiments: 2 experiments, more than the limit of 1 (raise it with "
            "--max-experiments N)");
  limits.experiments = 2;
  EXPECT_EQ(LoadError(text, limits),
            "t.yaml:3:1: experiments: the sweep expands to 3 experiments, more than the limit of 2 "
            "(raise it with --max-experiments N)");
}

TEST(SweepLimits, AFileIsMeasuredBeforeItIsReadWhole) {
  const std::string text = "name: t\nseeds: 1\nexperiments:\n  A: {}\n";
  SweepLimits limits;
  limits.file_bytes = static_cast<std::int64_t>(text.size());
  EXPECT_EQ(LoadError(text, limits), "");
  limits.file_bytes -= 1;
  EXPECT_EQ(LoadError(text, limits),
            "t.yaml: the file has 38 bytes, more than the limit of 37 "
            "(raise it with --max-sweep-bytes N)");
  // An endless file costs one read of the limit.
  try {
    LoadSweepFile("/dev/zero");
    FAIL() << "no error";
  } catch (const SweepError& e) {
    EXPECT_STREQ(e.what(),
                 "/dev/zero: the file is larger than the limit of 262144 bytes (raise "
                 "it with --max-sweep-bytes N)");
  }
}

TEST(SweepLimits, DeepNestingAndAliasBombsAreRefusedBeforeTheReaderWalksThem) {
  const auto nested = [](int depth) {
    return "name: t\nseeds: 1\nexperiments:\n  A: {}\nfigures: " + std::string(depth, '[') +
           std::string(depth, ']') + "\n";
  };
  // The root map is level 1, `figures` adds the lists.
  EXPECT_EQ(LoadError(nested(31)).find("nested"), std::string::npos);
  EXPECT_EQ(LoadError(nested(32)),
            "t.yaml:5:41: maps and lists nested more than 32 deep (raise it "
            "with --max-yaml-depth N)");
  SweepLimits limits;
  limits.yaml_depth = 40;
  EXPECT_EQ(LoadError(nested(32), limits).find("nested"), std::string::npos);

  // Nine levels of ten aliases each: 1e9 nodes for the reader to visit, in 300 bytes.
  std::string bomb = "name: t\nseeds: 1\nexperiments:\n  A: {}\nx0: &x0 [1,1,1,1,1,1,1,1,1,1]\n";
  for (int i = 1; i < 9; ++i) {
    // Appended piecewise: GCC 12 flags `"x" + std::to_string(...)` with a false -Wrestrict.
    const std::string name = std::to_string(i);
    bomb.append("x").append(name).append(": &x").append(name).append(" [");
    for (int k = 0; k < 10; ++k) bomb.append(k ? ",*x" : "*x").append(std::to_string(i - 1));
    bomb.append("]\n");
  }
  EXPECT_NE(LoadError(bomb).find("the file has more than 1000000 YAML nodes (an alias counts once "
                                 "per use)"),
            std::string::npos)
      << LoadError(bomb);
}

TEST(SweepText, TextThatIsNotUtf8IsRefusedFirstWithItsByteAndLine) {
  // A Latin-1 é in a label, an invalid UTF-8 sequence, a BOM-less UTF-16 file.
  EXPECT_EQ(LoadError("name: t\nseeds: 1\nexperiments:\n  A:\n    label: \"caf\xE9\"\n"),
            "t.yaml: not UTF-8 at byte 51 (line 5): byte 0xe9 is not part of a valid UTF-8 "
            "sequence");
  EXPECT_EQ(LoadError("name: t\nseeds: 1\nexperiments:\n  A: {label: \"\xE2\x82\"}\n"),
            "t.yaml: not UTF-8 at byte 45 (line 4): byte 0xe2 is not part of a valid UTF-8 "
            "sequence");
  std::string utf16;
  for (char c : std::string("name: t\nseeds: 1\n")) utf16 += std::string{c, '\0'};
  EXPECT_EQ(LoadError(utf16),
            "t.yaml: not UTF-8 at byte 2 (line 1): a NUL byte (UTF-16 text? "
            "save the file as UTF-8)");
}

TEST(SweepText, MessagesQuoteInputOnlyAsShortEscapedExcerpts) {
  // Printable garbage that parses as one long YAML scalar, and a key of 10,000 characters.
  std::string garbage;
  for (int i = 0; i < 4200; ++i) garbage += static_cast<char>('!' + (i * 7919) % 90);
  garbage.erase(
      std::remove_if(
          garbage.begin(), garbage.end(),
          [](char c) { return std::string("#:,[]{}&*!|>'\"%@`-?").find(c) != std::string::npos; }),
      garbage.end());
  const std::string long_key = "name: t\nseeds: 1\nexperiments:\n  A: {set: {" +
                               std::string(10'000, 'k') + ": 1}}\n" + std::string(1, '\x01');
  for (const std::string& text :
       {garbage, long_key.substr(0, long_key.size() - 1),
        "name: t\nseeds: 1\nexperiments:\n  A: {set: {iterations: \"\\x01" +
            std::string(5000, 'x') + "\"}}\n"}) {
    const std::string error = LoadError(text);
    ASSERT_FALSE(error.empty());
    std::istringstream lines(error);
    for (std::string line; std::getline(lines, line);) {
      EXPECT_LE(line.size(), 300u) << line.substr(0, 300);
    }
  }
  EXPECT_NE(LoadError(garbage).find("a sweep file is a map"), std::string::npos);
}

TEST(SweepText, LoadingStopsAtAScreenfulOfProblems) {
  std::string text = "name: t\nseeds: 1\nexperiments:\n  A:\n    set:\n";
  for (int i = 0; i < 500; ++i) text += "      unknown" + std::to_string(i) + ": 1\n";
  try {
    LoadSweepText(text, "t.yaml");
    FAIL() << "no error";
  } catch (const SweepError& e) {
    EXPECT_EQ(e.diagnostics().size(), kMaxDiagnostics);
    EXPECT_NE(std::string(e.what()).find("(stopped after 100 problems; fix these and load again "
                                         "for the rest)"),
              std::string::npos);
  }
}

TEST(SweepSchema, TheTopLevelDescriptionIsCheckedLikeAnExperimentsOne) {
  EXPECT_EQ(LoadError("name: t\nseeds: 1\ndescription: {a: [1, 2]}\nexperiments:\n  A: {}\n"),
            "t.yaml:3:14: description: expected a string, got a map");
  EXPECT_EQ(LoadError("name: t\nseeds: 1\nexperiments:\n  A:\n    description: {a: [1, 2]}\n"),
            "t.yaml:5:18: experiments.A.description: expected a string, got a map");
  EXPECT_EQ(LoadError("name: t\nseeds: 1\ndescription: [1]\nexperiments:\n  A: {}\n"),
            "t.yaml:3:14: description: expected a string, got a list");
  const Sweep sweep = LoadSweepText(
      "name: t\nseeds: 1\ndescription: what this sweep is for\nexperiments:\n  A: {}\n", "t.yaml");
  EXPECT_EQ(sweep.description, "what this sweep is for");
}

}  // namespace
}  // namespace gps::config
