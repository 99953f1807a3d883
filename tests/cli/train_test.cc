// `gpsfarm train` as a user runs it: the JSON-lines contract, determinism across processes, and the
// exit statuses for bad arguments and for a numerical failure.

#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "gps/testing/subprocess.h"

namespace gps {
namespace {

using testing::RunProcess;

const std::string kQuickstart = std::string(GPS_SOURCE_DIR) + "/sweeps/quickstart.yaml";
const std::string kThesis = std::string(GPS_SOURCE_DIR) + "/sweeps/thesis.yaml";

std::vector<std::string> Lines(const std::string& text) {
  std::vector<std::string> lines;
  std::istringstream in(text);
  std::string line;
  while (std::getline(in, line)) lines.push_back(line);
  return lines;
}

// A short job: 2 iterations, a shortened S-step (the numbers, not the contract, depend on it).
testing::ProcessResult ShortTrain(const std::string& jsonl, const std::string& seed) {
  return RunProcess({GPSFARM_BINARY, "train", kQuickstart, "--experiment", "RQ-CTRL", "--seed",
                     seed, "--iterations", "2", "--set", "policy.iterations=100", "--jsonl",
                     jsonl});
}

// Everything but wall time: "seconds" is the last key of every line.
std::string WithoutTimes(const std::string& line) {
  return line.substr(0, line.find(",\"seconds\":"));
}

TEST(TrainCommand, WritesOneJsonObjectPerIterationWithTheDocumentedKeys) {
  const std::string path = ::testing::TempDir() + "/train_a.jsonl";
  const auto r = ShortTrain(path, "0");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto table = Lines(r.out);
  ASSERT_EQ(table.size(), 3u) << r.out;  // header + one row per iteration
  const auto json = Lines(testing::ReadWholeFile(path));
  ASSERT_EQ(json.size(), 2u);
  for (std::size_t i = 0; i < json.size(); ++i) {
    const std::string& line = json[i];
    EXPECT_EQ(line.front(), '{');
    EXPECT_EQ(line.back(), '}');
    EXPECT_NE(line.find("\"iteration\":" + std::to_string(i + 1) + ","), std::string::npos);
    for (const char* key :
         {"sampler", "anchor", "sample_cost", "sample_unstable", "policy_cost", "policy_unstable",
          "test_cost", "step_mult", "epsilon", "eta", "kl", "predicted_improvement",
          "actual_improvement", "seconds", "sample_distance"}) {
      EXPECT_NE(line.find(std::string("\"") + key + "\":"), std::string::npos) << key;
    }
    EXPECT_NE(line.find("\"sampler\":\"sub\""), std::string::npos);
    EXPECT_NE(line.find("\"anchor\":\"sub\""), std::string::npos);
  }
}

TEST(TrainCommand, SameSeedGivesIdenticalLinesAndAnotherSeedDoesNot) {
  const std::string a = ::testing::TempDir() + "/train_same_a.jsonl";
  const std::string b = ::testing::TempDir() + "/train_same_b.jsonl";
  const std::string c = ::testing::TempDir() + "/train_same_c.jsonl";
  ASSERT_EQ(ShortTrain(a, "5").exit_code, 0);
  ASSERT_EQ(ShortTrain(b, "5").exit_code, 0);
  ASSERT_EQ(ShortTrain(c, "6").exit_code, 0);
  const auto la = Lines(testing::ReadWholeFile(a)), lb = Lines(testing::ReadWholeFile(b)),
             lc = Lines(testing::ReadWholeFile(c));
  ASSERT_EQ(la.size(), 2u);
  ASSERT_EQ(lb.size(), 2u);
  for (std::size_t i = 0; i < la.size(); ++i) EXPECT_EQ(WithoutTimes(la[i]), WithoutTimes(lb[i]));
  EXPECT_NE(WithoutTimes(la[0]), WithoutTimes(lc[0]));
}

TEST(TrainCommand, BadArgumentsExitTwoWithAMessage) {
  const auto unknown = RunProcess({GPSFARM_BINARY, "train", kQuickstart, "--experiment", "NOPE"});
  EXPECT_EQ(unknown.exit_code, 2);
  EXPECT_NE(unknown.err.find("NOPE"), std::string::npos) << unknown.err;

  const auto bad_key = RunProcess({GPSFARM_BINARY, "train", kQuickstart, "--experiment", "RQ-CTRL",
                                   "--set", "step.adaptaton_factor=2"});
  EXPECT_EQ(bad_key.exit_code, 2);
  EXPECT_NE(bad_key.err.find("adaptation_factor"), std::string::npos) << bad_key.err;  // suggestion

  const auto bad_value = RunProcess({GPSFARM_BINARY, "train", kQuickstart, "--experiment",
                                     "RQ-CTRL", "--set", "samples_per_condition=1"});
  EXPECT_EQ(bad_value.exit_code, 2);
  EXPECT_NE(bad_value.err.find("samples_per_condition"), std::string::npos) << bad_value.err;

  const auto bad_seed =
      RunProcess({GPSFARM_BINARY, "train", kQuickstart, "--experiment", "RQ-CTRL", "--seed", "-4"});
  EXPECT_EQ(bad_seed.exit_code, 2);

  const auto no_file =
      RunProcess({GPSFARM_BINARY, "train", "/nonexistent.yaml", "--experiment", "A"});
  EXPECT_EQ(no_file.exit_code, 2);

  const auto bad_jsonl = RunProcess({GPSFARM_BINARY, "train", kQuickstart, "--experiment",
                                     "RQ-CTRL", "--jsonl", "/nonexistent-dir/x.jsonl"});
  EXPECT_EQ(bad_jsonl.exit_code, 2);
  EXPECT_NE(bad_jsonl.err.find("--jsonl"), std::string::npos) << bad_jsonl.err;
}

// Exit status 3. A deterministic numerical failure: with the C-step's anchor
// fallback switched off (the reference's behaviour), random initialisation seed 3 meets a condition
// for which no η gives a positive-definite solution in iteration 5. The run must stop there, name
// iteration, condition and phase, and still have written the 4 iterations that completed.
TEST(TrainCommand, NumericalFailureExitsThreeNamingWhereAfterWritingCompletedIterations) {
  const std::string jsonl = ::testing::TempDir() + "train_failure.jsonl";
  // A deterministic indefinite Q_uu: RQ2-A seed 3 under the settings that were the defaults before
  // the reproduction settled them (printed demonstrator gains, per-condition global step rule, full
  // π_θ covariance), with the reference's failure instead of the anchor fallback.
  const auto r = RunProcess({GPSFARM_BINARY,
                             "train",
                             kThesis,
                             "--experiment",
                             "RQ2-A",
                             "--seed",
                             "3",
                             "--set",
                             "c_step.anchor_fallback=false",
                             "--set",
                             "demonstrator.gains=thesis",
                             "--set",
                             "step.rule=global",
                             "--set",
                             "policy.covariance=full",
                             "--iterations",
                             "8",
                             "--quiet",
                             "--jsonl",
                             jsonl});
  EXPECT_EQ(r.exit_code, 3) << r.err;
  EXPECT_NE(r.err.find("iteration 5, condition 3, phase c_step: failed to find a PD solution"),
            std::string::npos)
      << r.err;
  std::ifstream in(jsonl);
  std::stringstream text;
  text << in.rdbuf();
  const std::vector<std::string> lines = Lines(text.str());
  ASSERT_EQ(lines.size(), 4u);
  EXPECT_EQ(lines.back().rfind("{\"iteration\":4,", 0), 0u) << lines.back().substr(0, 40);
}

}  // namespace
}  // namespace gps
