// `gpsfarm report` on a store filled through the store's own API with known numbers: the command
// finds the submitted sweep text, keeps only completed attempts, its CSV medians are the direct
// computation, and every row that names an iteration carries the rollouts spent through it.

#include <algorithm>
#include <cstdint>
#include <filesystem>
#include <map>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "gps/config/experiment.h"
#include "gps/config/sweep.h"
#include "gps/store/writer.h"
#include "gps/testing/subprocess.h"

namespace gps {
namespace {

using testing::RunProcess;

constexpr const char* kSweepText = R"(name: tiny
seeds: 2
defaults:
  iterations: 2
experiments:
  A: {}
  B:
    set:
      step: {adaptation_factor: 2.0}
figures:
  both: {title: "A and B", kind: cost, experiments: [A, B]}
)";

// Fills a store with the sweep `text`: every job completes `iterations` iterations of `conditions`
// training conditions × `samples` samples, sample k (condition-major, from 1) costing
// (seed + 1) * iteration * k, each condition with one distance curve, and one held-out condition.
std::string FillStore(const std::string& db, const char* text, int iterations, int conditions,
                      int samples) {
  std::filesystem::remove(db);
  const config::Sweep sweep = config::LoadSweepText(text, "sweep.yaml");
  std::unique_ptr<store::StoreWriter> results;
  EXPECT_TRUE(store::StoreWriter::Open(db, {}, &results).ok());
  store::SweepSubmission submission;
  submission.name = sweep.name;
  submission.file_text = text;
  submission.spec_hash = "test";
  for (const auto& e : sweep.experiments) {
    store::ExperimentSubmission es;
    es.name = e.name;
    es.config_text = config::CanonicalText(e.config);
    es.config_hash = config::JobId(e.config, 0);
    for (auto seed : sweep.seeds)
      es.jobs.push_back({config::JobId(e.config, seed), static_cast<std::int64_t>(seed)});
    submission.experiments.push_back(es);
  }
  store::AddSweepResult added;
  EXPECT_TRUE(results->AddSweep(submission, 1, &added).ok());
  for (const auto& job : sweep.Jobs()) {
    EXPECT_TRUE(results->Grant(job.job_id, 1, "w", 1000, 2).ok());
    store::IterationBatch batch{job.job_id, 1, {}};
    for (int it = 1; it <= iterations; ++it) {
      farm::IterationResult& r = batch.iterations.emplace_back();
      r.set_iteration(it);
      r.set_sampler("sub");
      r.set_anchor("sub");
      for (int c = 0; c < conditions; ++c) {
        farm::ConditionResult* condition = r.add_conditions();
        for (int k = 1; k <= samples; ++k)
          condition->add_sample_cost((job.seed + 1.0) * it * (c * samples + k));
        farm::DistanceCurve* curve = condition->add_sample_distance();
        for (int t = 0; t < 4; ++t) curve->add_distance_m(1.0 / (1.0 + t + it));
        condition->set_policy_cost(1.0);
        condition->set_step_mult(0.0);
        condition->set_epsilon(1.0);
        condition->set_eta(1.0);
        condition->set_kl(1.0);
      }
      r.add_test()->set_cost(1.0);
    }
    EXPECT_TRUE(results->AppendIterations(batch, 3).ok());
    EXPECT_TRUE(results->Complete(job.job_id, 1, 4).ok());
  }
  return db;
}

// Every job of the tiny sweep: two iterations of one training condition of four samples.
std::string MakeStore(const std::string& dir) {
  return FillStore(dir + "/tiny.db", kSweepText, 2, 1, 4);
}

// RFC 4180 rows of a file (the report quotes no field here, so a split at commas is enough).
std::vector<std::vector<std::string>> CsvRows(const std::string& path) {
  std::vector<std::vector<std::string>> rows;
  std::istringstream lines(testing::ReadWholeFile(path));
  for (std::string line; std::getline(lines, line);) {
    std::vector<std::string>& cells = rows.emplace_back();
    std::stringstream s(line);
    for (std::string cell; std::getline(s, cell, ',');) cells.push_back(cell);
    if (!line.empty() && line.back() == ',') cells.emplace_back();
  }
  return rows;
}

TEST(ReportCommand, WritesCsvWithTheDirectMedians) {
  const std::string dir = ::testing::TempDir() + "/report_cli";
  std::filesystem::create_directories(dir);
  const std::string db = MakeStore(dir);
  const std::string out = dir + "/out";
  std::filesystem::remove_all(out);
  const auto r = RunProcess({GPSFARM_BINARY, "report", "--db", db, "--out", out, "--no-figures"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  ASSERT_TRUE(std::filesystem::exists(out + "/index.html"));
  const std::string csv = testing::ReadWholeFile(out + "/iterations.csv");
  // Iteration 1 pools seeds 0 and 1: {1,2,3,4} ∪ {2,4,6,8} → median (3 + 4) / 2 = 3.5.
  std::istringstream lines(csv);
  std::string header, line;
  std::getline(lines, header);
  const auto columns = [&](const std::string& row) {
    std::vector<std::string> cells;
    std::stringstream s(row);
    std::string cell;
    while (std::getline(s, cell, ',')) cells.push_back(cell);
    return cells;
  };
  const auto names = columns(header);
  const auto column = [&](const std::string& name) {
    for (std::size_t i = 0; i < names.size(); ++i)
      if (names[i] == name) return i;
    ADD_FAILURE() << "no column " << name << " in " << header;
    return std::size_t{0};
  };
  int rows = 0;
  while (std::getline(lines, line)) {
    const auto cells = columns(line);
    if (cells[column("experiment")] == "A" && cells[column("iteration")] == "1") {
      EXPECT_DOUBLE_EQ(std::stod(cells[column("cost_median")]), 3.5);
    }
    ++rows;
  }
  EXPECT_EQ(rows, 4);  // 2 experiments × 2 iterations
}

// An MD-GPS and a BC experiment with known budgets: MD-GPS flies 2 × (1 + 4) demonstration and
// regression rollouts, 2 × 5 for the dynamics and 2 × 6 for the global policy's pre-training (32)
// before iteration 1, BC nothing; each iteration of both flies M·N = 2 × 3 = 6.
constexpr const char* kBudgetSweepText = R"(name: budgets
seeds: 2
defaults:
  iterations: 4
  conditions.training: 2
  samples_per_condition: 3
experiments:
  MD:
    set:
      demonstrations.regression_rollouts: 4
      pretraining.dynamics.rollouts: 5
      pretraining.global_policy.rollouts: 6
  BC:
    set: {algorithm: bc}
figures:
  both: {kind: [cost, unstable, distance], experiments: [MD, BC], iterations: [1, 4]}
)";

double ExpectedRollouts(const std::string& experiment, int iteration) {
  return (experiment == "MD" ? 32.0 : 0.0) + 6.0 * iteration;
}

TEST(ReportCommand, EveryRowWithAnIterationCarriesTheRolloutsSpentThroughIt) {
  const std::string dir = ::testing::TempDir() + "/report_cli_rollouts";
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  const std::string db = FillStore(dir + "/budgets.db", kBudgetSweepText, 4, 2, 3);
  // The columns do not depend on the x-axis of the figures: both reports, CSV files only.
  std::map<std::string, std::string> outs = {{"iteration", dir + "/by-iteration"},
                                             {"rollouts", dir + "/by-rollouts"}};
  for (const auto& [axis, out] : outs) {
    const auto r = RunProcess({GPSFARM_BINARY, "report", "--db", db, "--out", out, "--no-figures",
                               "--x-axis", axis, "--level", "1e9"});
    ASSERT_EQ(r.exit_code, 0) << r.err;
  }
  std::map<std::string, int> rows_checked;
  for (const char* name :
       {"iterations.csv", "seeds.csv", "distances.csv", "levels.csv", "snapshot.csv"}) {
    const std::string path = outs["iteration"] + "/" + name;
    EXPECT_EQ(testing::ReadWholeFile(path), testing::ReadWholeFile(outs["rollouts"] + "/" + name))
        << name;
    const auto rows = CsvRows(path);
    ASSERT_GT(rows.size(), 1u) << name;
    const std::vector<std::string>& header = rows[0];
    const auto find = [&](const std::string& column) {
      return static_cast<std::size_t>(std::find(header.begin(), header.end(), column) -
                                      header.begin());
    };
    const std::size_t rollouts = find("rollouts");
    ASSERT_LT(rollouts, header.size()) << name << ": no rollouts column";
    std::size_t iteration = find("iteration");
    if (iteration == header.size()) iteration = find("first_iteration");
    ASSERT_LT(iteration, header.size()) << name;
    const std::size_t experiment = find("experiment");
    for (std::size_t r = 1; r < rows.size(); ++r) {
      ASSERT_EQ(rows[r].size(), header.size()) << name << " row " << r;
      const int it = std::stoi(rows[r][iteration]);
      EXPECT_DOUBLE_EQ(std::stod(rows[r][rollouts]), ExpectedRollouts(rows[r][experiment], it))
          << name << " " << rows[r][experiment] << " iteration " << it;
      ++rows_checked[name];
    }
  }
  EXPECT_EQ(rows_checked["iterations.csv"], 2 * 4);
  EXPECT_EQ(rows_checked["seeds.csv"], 2 * 2 * 4);
  EXPECT_EQ(rows_checked["distances.csv"], 2 * 2 * 4);  // iterations 1 and 4, 4 steps each
  EXPECT_EQ(rows_checked["levels.csv"], 2);             // both reach 1e9 at iteration 1
  EXPECT_EQ(rows_checked["snapshot.csv"], 2 * 3);

  // With figures (needs gnuplot): every row of the plot data holds the iteration and its rollouts.
  if (RunProcess({"/bin/sh", "-c", "command -v gnuplot"}).exit_code != 0) {
    GTEST_SKIP() << "gnuplot is not installed (Debian: apt-get install gnuplot-nox)";
  }
  const std::string out = dir + "/figures";
  const auto r =
      RunProcess({GPSFARM_BINARY, "report", "--db", db, "--out", out, "--x-axis", "rollouts"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  for (const char* kind : {"cost", "unstable"}) {
    std::istringstream data(
        testing::ReadWholeFile(out + "/figures/data/both-" + std::string(kind) + ".dat"));
    std::string experiment;
    int rows = 0;
    for (std::string line; std::getline(data, line);) {
      if (line.rfind("# ", 0) == 0) {
        experiment = line.substr(2, line.find_first_of(" :", 2) - 2);
        EXPECT_NE(line.find(": iteration rollouts "), std::string::npos) << line;
        continue;
      }
      if (line.empty()) continue;
      std::istringstream cells(line);
      int iteration = 0;
      double rollouts = 0;
      cells >> iteration >> rollouts;
      EXPECT_DOUBLE_EQ(rollouts, ExpectedRollouts(experiment, iteration)) << kind << ": " << line;
      ++rows;
    }
    EXPECT_EQ(rows, 2 * 4) << kind;
  }
}

TEST(ReportCommand, MissingStoreOrSweepExitsTwo) {
  EXPECT_EQ(RunProcess({GPSFARM_BINARY, "report", "--db", "/nonexistent.db", "--out", "/tmp/x"})
                .exit_code,
            2);
  const std::string dir = ::testing::TempDir() + "/report_cli2";
  std::filesystem::create_directories(dir);
  const std::string db = MakeStore(dir);
  const auto r =
      RunProcess({GPSFARM_BINARY, "report", "--db", db, "--sweep", "nope", "--out", dir + "/o"});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("nope"), std::string::npos) << r.err;
}

}  // namespace
}  // namespace gps
