// `gpsfarm report` on a store filled through the store's own API with known numbers: the command
// finds the submitted sweep text, keeps only completed attempts, and its CSV medians are the direct
// computation.

#include <filesystem>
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

// Fills a store: every job of the tiny sweep completes with sample costs (seed + 1) * iteration * k.
std::string MakeStore(const std::string& dir) {
  const std::string db = dir + "/tiny.db";
  std::filesystem::remove(db);
  const config::Sweep sweep = config::LoadSweepText(kSweepText, "tiny.yaml");
  std::unique_ptr<store::StoreWriter> results;
  EXPECT_TRUE(store::StoreWriter::Open(db, {}, &results).ok());
  store::SweepSubmission submission;
  submission.name = sweep.name;
  submission.file_text = kSweepText;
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
    for (int it = 1; it <= 2; ++it) {
      // One training condition of four samples, one held-out condition.
      farm::IterationResult& r = batch.iterations.emplace_back();
      r.set_iteration(it);
      r.set_sampler("sub");
      r.set_anchor("sub");
      farm::ConditionResult* condition = r.add_conditions();
      for (int k = 1; k <= 4; ++k) condition->add_sample_cost((job.seed + 1.0) * it * k);
      condition->set_policy_cost(1.0);
      condition->set_step_mult(0.0);
      condition->set_epsilon(1.0);
      condition->set_eta(1.0);
      condition->set_kl(1.0);
      r.add_test()->set_cost(1.0);
    }
    EXPECT_TRUE(results->AppendIterations(batch, 3).ok());
    EXPECT_TRUE(results->Complete(job.job_id, 1, 4).ok());
  }
  return db;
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
