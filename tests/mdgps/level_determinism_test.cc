// Same (experiment, seed, compute level) → same bits (docs/farm-guide.md "Compute levels"), per
// level this CPU runs: two runs of `train` agree, and the worker's job runner (what `gpsfarm
// worker` runs for an Assign) gives the bits of `train`, compared as the JSON lines of
// `gpsfarm train --jsonl` without their wall times. A level the CPU lacks is skipped with the
// reason; a level other than the baseline must also differ from the baseline somewhere (or the
// setting would not reach the kernels).

#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "gps/config/experiment.h"
#include "gps/config/sweep.h"
#include "gps/farm_worker/job_runner.h"
#include "gps/mdgps/mdgps.h"
#include "gps/results/iteration_result.h"
#include "gps/testing/farm_process.h"
#include "gps/train/train.h"
#include "proto/farm.pb.h"

namespace gps {
namespace {

namespace fs = std::filesystem;

// Everything but wall time: "seconds" is the last key of every line.
std::string WithoutTimes(const std::string& line) {
  return line.substr(0, line.find(",\"seconds\":"));
}

std::vector<std::string> Lines(const fs::path& path) {
  std::vector<std::string> lines;
  std::ifstream in(path);
  for (std::string line; std::getline(in, line);) lines.push_back(WithoutTimes(line));
  return lines;
}

class LevelDeterminism : public ::testing::TestWithParam<config::ComputeConfig::Level> {
 protected:
  void SetUp() override {
    level_ = config::ComputeLevelText(GetParam());
    config::ExperimentConfig probe;
    probe.mutable_compute()->set_level(GetParam());
    if (const Status runs = mdgps::CheckComputeLevelOf(probe); !runs.ok()) {
      GTEST_SKIP() << "compute.level " << level_ << " not checked here: " << runs.message();
    }
    dir_ = fs::temp_directory_path() / ("level_determinism_" + std::to_string(getpid()));
    fs::create_directories(dir_);
    sweep_ = dir_ / "tiny.yaml";
    // Two iterations of the farm tests' tiny job, its S-step shortened.
    std::ofstream(sweep_) << testing::TinySweepText({.name = "levels",
                                                     .seeds = 1,
                                                     .iterations = 2,
                                                     .policy_iterations = 30,
                                                     .held_out = 1,
                                                     .only_control = true});
  }
  void TearDown() override {
    if (!dir_.empty() && !HasFailure()) fs::remove_all(dir_);
  }

  std::vector<std::string> Train(const std::string& level, const std::string& tag) {
    train::TrainOptions options;
    options.sweep_path = sweep_.string();
    options.experiment = "CTRL";
    options.seed = 3;
    options.sets = {"compute.level=" + level};
    options.jsonl_path = (dir_ / (tag + ".jsonl")).string();
    options.quiet = true;
    std::ostringstream out;
    const gps::Status status = train::RunTrain(options, out);
    EXPECT_TRUE(status.ok()) << status.ToString();
    return Lines(options.jsonl_path);
  }

  // The worker's path: the Assign a coordinator sends (the resolved configuration and the seed)
  // through the job runner `gpsfarm worker` uses.
  std::vector<std::string> Worker(const std::string& level) {
    config::Sweep sweep;
    EXPECT_TRUE(config::LoadSweep(sweep_.string(), {}, &sweep, {}).ok());
    farm::Assign assign;
    assign.set_job_id("levels");
    assign.set_attempt(1);
    assign.set_seed(3);
    config::ExperimentConfig resolved = sweep.FindExperiment("CTRL")->config;
    config::ApplyOverrides(&resolved, {"compute.level=" + level});
    *assign.mutable_config() = resolved;
    std::vector<std::string> lines;
    farm_worker::MdgpsJobRunner runner;
    const farm_worker::JobOutcome outcome = runner.Run(
        assign,
        [&](farm::IterationResult result) {
          lines.push_back(WithoutTimes(results::IterationJson(result)));
        },
        [] { return false; });
    EXPECT_EQ(outcome.kind, farm_worker::JobOutcome::Kind::kCompleted) << outcome.message;
    return lines;
  }

  std::string level_;
  fs::path dir_, sweep_;
};

TEST_P(LevelDeterminism, TwoRunsAndTheWorkerPathGiveTheSameBits) {
  const std::vector<std::string> first = Train(level_, "first");
  ASSERT_EQ(first.size(), 2u);
  EXPECT_EQ(Train(level_, "second"), first) << "train twice at " << level_;
  EXPECT_EQ(Worker(level_), first) << "worker path against train at " << level_;
  if (GetParam() != config::ComputeConfig::BASELINE) {
    EXPECT_NE(Train("baseline", "baseline"), first)
        << level_ << " gave the baseline's bits: the setting does not reach the kernels";
  }
}

INSTANTIATE_TEST_SUITE_P(EveryLevel, LevelDeterminism,
                         ::testing::ValuesIn(config::AllComputeLevels()),
                         [](const auto& param_info) {
                           return config::ComputeLevelText(param_info.param);
                         });

}  // namespace
}  // namespace gps
