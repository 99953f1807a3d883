// `gpsfarm sweep show` in-process (gps::app::RunSweepShow); tests/cli/sweep_test.cc runs the binary.

#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <regex>
#include <sstream>
#include <string>
#include <vector>

#include "gps/app/commands.h"
#include "gps/config/experiment.h"
#include "gps/config/sweep.h"

namespace gps::app {
namespace {

using config::Job;
using config::LoadSweepFile;
using config::ResolvedConfigText;
using config::Sweep;

const std::string kThesis = std::string(GPS_SOURCE_DIR) + "/sweeps/thesis.yaml";

std::string WriteTemp(const std::string& name, const std::string& text) {
  const std::filesystem::path dir =
      std::filesystem::temp_directory_path() / ("gps_app_test_" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  const std::string path = (dir / name).string();
  std::ofstream(path) << text;
  return path;
}

TEST(RunSweepShow, ListsJobsAndResolvedConfigurations) {
  std::ostringstream out;
  std::ostringstream err;
  ASSERT_EQ(RunSweepShow(kThesis, "", false, out, err), 0);
  EXPECT_EQ(err.str(), "");
  const Sweep sweep = LoadSweepFile(kThesis);
  const std::vector<Job> jobs = sweep.Jobs();
  std::istringstream lines(out.str());
  const std::regex format(R"(^(\S+) +(\d+)  ([0-9a-f]{32})$)");
  std::size_t n = 0;
  for (std::string line; std::getline(lines, line); ++n) {
    std::smatch m;
    ASSERT_TRUE(std::regex_match(line, m, format)) << line;
    ASSERT_LT(n, jobs.size());
    EXPECT_EQ(m[1], jobs[n].experiment);
    EXPECT_EQ(std::stoull(m[2]), jobs[n].seed);
    EXPECT_EQ(m[3], jobs[n].job_id);
  }
  EXPECT_EQ(n, 95u);

  out.str("");
  ASSERT_EQ(RunSweepShow(kThesis, "RQ4-C", false, out, err), 0);
  const std::string rq4c_jobs = out.str();
  EXPECT_EQ(std::count(rq4c_jobs.begin(), rq4c_jobs.end(), '\n'), 5);

  out.str("");
  ASSERT_EQ(RunSweepShow(kThesis, "RQ4-C", true, out, err), 0);
  const std::string resolved = out.str();
  EXPECT_EQ(resolved.rfind("# experiment RQ4-C E9 (sweep thesis)\n", 0), 0u);
  EXPECT_EQ(resolved.substr(resolved.find('\n') + 1),
            ResolvedConfigText(sweep.FindExperiment("RQ4-C")->config));
  EXPECT_NE(resolved.find("  anchor_sub_policy:  # "), std::string::npos);
  EXPECT_NE(resolved.find("    last: 9  # "), std::string::npos);
}

TEST(RunSweepShow, ExitCodeTwoOnErrors) {
  std::ostringstream out;
  std::ostringstream err;
  EXPECT_EQ(RunSweepShow(kThesis, "RQ4C", false, out, err), 2);
  EXPECT_EQ(out.str(), "");
  EXPECT_NE(err.str().find("unknown experiment 'RQ4C'; did you mean 'RQ4-C'?"), std::string::npos);

  const std::string bad =
      WriteTemp("bad.yaml", "name: t\nseeds: 1\nexperiments:\n  A: {set: {x: 1}}\n");
  err.str("");
  EXPECT_EQ(RunSweepShow(bad, "", false, out, err), 2);
  EXPECT_EQ(err.str(), bad +
                           ":4:13: experiments.A.set.x: unknown key 'x'; valid: plant, "
                           "demonstrator, demonstrations, conditions, cost, noise, dynamics, "
                           "policy_linearization, c_step, step, policy, structure, pretraining, "
                           "samples_per_condition, iterations, compute, algorithm, bc, dagger\n");
  EXPECT_EQ(out.str(), "");
}

}  // namespace
}  // namespace gps::app
