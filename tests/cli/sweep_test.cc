// `gpsfarm sweep show` as a user runs it.

#include <cstdio>
#include <fstream>
#include <regex>
#include <sstream>
#include <string>

#include <gtest/gtest.h>

#include "gps/testing/subprocess.h"

namespace gps {
namespace {

using testing::RunProcess;

const std::string kThesis = std::string(GPS_SOURCE_DIR) + "/sweeps/thesis.yaml";

TEST(SweepShowCommand, ListsEveryJobOfTheThesisSweep) {
  const auto r = RunProcess({GPSFARM_BINARY, "sweep", "show", kThesis});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  std::istringstream lines(r.out);
  std::string line;
  int count = 0;
  const std::regex row(R"(^\S+\s+\d+\s+[0-9a-f]{12,}$)");
  while (std::getline(lines, line)) {
    EXPECT_TRUE(std::regex_match(line, row)) << line;
    ++count;
  }
  EXPECT_EQ(count, 19 * 5);
}

TEST(SweepShowCommand, PrintsTheResolvedConfigurationOfOneExperiment) {
  const auto r =
      RunProcess({GPSFARM_BINARY, "sweep", "show", kThesis, "--experiment", "RQ2-A", "--resolved"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("random"), std::string::npos) << r.out.substr(0, 500);
  EXPECT_GT(std::count(r.out.begin(), r.out.end(), '\n'), 50);
}

TEST(SweepShowCommand, InvalidFileExitsTwoWithLocatedErrors) {
  const std::string path = ::testing::TempDir() + "/bad_sweep.yaml";
  std::ofstream(path) << "name: bad\nseeds: 2\nexperiments:\n  A:\n    set:\n      itertions: 3\n";
  const auto r = RunProcess({GPSFARM_BINARY, "sweep", "show", path});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_TRUE(r.out.empty());
  EXPECT_NE(r.err.find(path + ":6:7"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("iterations"), std::string::npos) << r.err;  // the suggestion
}

TEST(SweepShowCommand, UsageErrorsExitTwo) {
  EXPECT_EQ(RunProcess({GPSFARM_BINARY, "sweep", "show", kThesis, "--resolved"}).exit_code, 2);
  EXPECT_EQ(
      RunProcess({GPSFARM_BINARY, "sweep", "show", kThesis, "--experiment", "NOPE"}).exit_code, 2);
  EXPECT_EQ(RunProcess({GPSFARM_BINARY, "sweep", "show", "/nonexistent.yaml"}).exit_code, 2);
}

}  // namespace
}  // namespace gps
