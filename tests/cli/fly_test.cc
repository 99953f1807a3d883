// `gpsfarm fly` as a user runs it: CSV shape and content, and the error contract for bad options
// (exit status 2, exactly one line on stderr, nothing on stdout).

#include <cmath>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "gps/sim/quadcopter.h"
#include "gps/testing/subprocess.h"

namespace gps {
namespace {

using testing::ProcessResult;
using testing::RunProcess;

ProcessResult Fly(std::vector<std::string> args) {
  args.insert(args.begin(), {GPSFARM_BINARY, "fly"});
  return RunProcess(args);
}

std::vector<std::vector<std::string>> ParseCsv(const std::string& text) {
  std::vector<std::vector<std::string>> rows;
  std::istringstream lines(text);
  std::string line;
  while (std::getline(lines, line)) {
    std::vector<std::string> cells;
    std::string::size_type start = 0;
    while (true) {
      const auto comma = line.find(',', start);
      cells.push_back(line.substr(start, comma - start));
      if (comma == std::string::npos) break;
      start = comma + 1;
    }
    rows.push_back(cells);
  }
  return rows;
}

int CountLines(const std::string& s) {
  int n = 0;
  for (char c : s) n += (c == '\n');
  return n;
}

TEST(FlyCommand, WritesHeaderStepsAndFinalRow) {
  const ProcessResult r = Fly({"--x0", "1.5,-1,0.5", "--steps", "80"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto rows = ParseCsv(r.out);
  ASSERT_EQ(rows.size(), 82u);  // header + 80 steps + final state
  EXPECT_EQ(r.out.substr(0, r.out.find('\n')),
            "t,px,py,pz,vx,vy,vz,qw,qx,qy,qz,wx,wy,wz,F,Mx,My,Mz,dist");
  for (std::size_t i = 1; i < rows.size(); ++i) ASSERT_EQ(rows[i].size(), 19u) << "row " << i;
  // First row: the initial state, the distance of (1.5, -1, 0.5).
  EXPECT_DOUBLE_EQ(std::stod(rows[1][0]), 0.0);
  EXPECT_NEAR(std::stod(rows[1][18]), std::sqrt(1.5 * 1.5 + 1 + 0.25), 1e-9);
  // Last row: empty action cells, t = 80 dt, and the demonstrator has arrived (< 0.15 m).
  const auto& last = rows.back();
  for (int c = 14; c < 18; ++c) EXPECT_TRUE(last[c].empty()) << "column " << c;
  EXPECT_NEAR(std::stod(last[0]), 2.4, 1e-12);
  EXPECT_LT(std::stod(last[18]), 0.15);
}

TEST(FlyCommand, RecordsTheCommandBeforeTheClamp) {
  // With the thesis gains the body-z rate loop is unstable in discrete time
  // (docs/quadcopter.md "Gain sets") and asks for
  // far more yaw moment than the plant's |Mz| <= 3.2 clamp lets through; the CSV shows the request.
  const ProcessResult r = Fly({"--x0", "1.5,-1,0.5", "--gains", "thesis"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto rows = ParseCsv(r.out);
  const sim::QuadcopterParams params;
  double max_mz = 0;
  for (std::size_t i = 1; i + 1 < rows.size(); ++i) {
    max_mz = std::max(max_mz, std::abs(std::stod(rows[i][17])));
  }
  EXPECT_GT(max_mz, 10 * params.action_limit(3));
}

TEST(FlyCommand, HoverStaysAndZeroFalls) {
  const ProcessResult hover = Fly({"--x0", "0,0,1", "--policy", "hover"});
  ASSERT_EQ(hover.exit_code, 0) << hover.err;
  const auto h = ParseCsv(hover.out);
  EXPECT_NEAR(std::stod(h.back()[3]), 1.0, 1e-9);
  const ProcessResult zero = Fly({"--policy", "zero", "--steps", "10", "--dt", "0.01"});
  ASSERT_EQ(zero.exit_code, 0) << zero.err;
  const auto z = ParseCsv(zero.out);
  EXPECT_NEAR(std::stod(z.back()[3]), -0.5 * 9.81 * 0.1 * 0.1, 1e-4);  // ½ g t², drag negligible
}

TEST(FlyCommand, NoiseIsSeededAndTargetOffsetSettles) {
  const auto a = Fly({"--noise-var", "7.5", "--seed", "3"});
  const auto b = Fly({"--noise-var", "7.5", "--seed", "3"});
  const auto c = Fly({"--noise-var", "7.5", "--seed", "4"});
  ASSERT_EQ(a.exit_code, 0) << a.err;
  EXPECT_EQ(a.out, b.out);
  EXPECT_NE(a.out, c.out);
  const auto offset = ParseCsv(
      Fly({"--x0", "0,0,0", "--target-offset", "0.25", "--steps", "200", "--gains", "smooth"}).out);
  EXPECT_NEAR(std::stod(offset.back()[18]), 0.25 * std::sqrt(3.0), 0.02 * 0.25 * std::sqrt(3.0));
}

TEST(FlyCommand, RotorPlantFliesTheDemonstratorToo) {
  const ProcessResult r = Fly({"--x0", "1.5,-1,0.5", "--plant", "rotor", "--gains", "smooth"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_LT(std::stod(ParseCsv(r.out).back()[18]), 0.15);
}

// plant.rotor.* is the rotor plant that `fly --plant rotor` flies; the simplified plant does not
// read it. --sweep/--experiment gives an experiment's plant and demonstrator.
TEST(FlyCommand, RotorConstantsComeFromTheConfiguration) {
  const std::vector<std::string> rotor = {"--x0",  "1.5,-1,0.5", "--plant",
                                          "rotor", "--steps",    "20"};
  const ProcessResult base = Fly(rotor);
  ASSERT_EQ(base.exit_code, 0) << base.err;
  std::vector<std::string> args = rotor;
  args.insert(args.end(), {"--set", "plant.rotor.lift_coefficient=3.5e-6"});
  const ProcessResult lift = Fly(args);
  ASSERT_EQ(lift.exit_code, 0) << lift.err;
  EXPECT_NE(lift.out, base.out);
  const std::vector<std::string> simple = {"--x0", "1.5,-1,0.5", "--steps", "20"};
  args = simple;
  args.insert(args.end(), {"--set", "plant.rotor.lift_coefficient=3.5e-6"});
  EXPECT_EQ(Fly(args).out, Fly(simple).out);
  // plant.kind picks the plant when --plant is not given.
  args = {"--x0", "1.5,-1,0.5", "--steps", "20", "--set", "plant.kind=rotor"};
  EXPECT_EQ(Fly(args).out, base.out);
  // The demonstrator's heading: a reference x-axis along y turns the body about z.
  args = simple;
  args.insert(args.end(), {"--set", "demonstrator.reference_x_axis.x=0", "--set",
                           "demonstrator.reference_x_axis.y=1"});
  const ProcessResult heading = Fly(args);
  ASSERT_EQ(heading.exit_code, 0) << heading.err;
  EXPECT_NE(heading.out, Fly(simple).out);
}

struct BadCase {
  std::vector<std::string> args;
  std::string expected_fragment;
};

class FlyBadOptions : public ::testing::TestWithParam<BadCase> {};

TEST_P(FlyBadOptions, ExitTwoWithOneLineAndNoOutput) {
  const ProcessResult r = Fly(GetParam().args);
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_TRUE(r.out.empty()) << r.out.substr(0, 200);
  EXPECT_EQ(CountLines(r.err), 1) << r.err;
  EXPECT_NE(r.err.find(GetParam().expected_fragment), std::string::npos) << r.err;
}

INSTANTIATE_TEST_SUITE_P(
    AllKinds, FlyBadOptions,
    ::testing::Values(BadCase{{"--x0", "1,2"}, "--x0: expected 3, 6, 10 or 13"},
                      BadCase{{"--x0", "1,2,3,4"}, "got 4"},
                      BadCase{{"--x0", "1,x,3"}, "--x0 element 2: 'x' is not a finite number"},
                      BadCase{{"--x0", "0,0,0,0,0,0,1,1,0,0"}, "quaternion"},
                      BadCase{{"--steps", "-3"}, "--steps: must be non-negative"},
                      BadCase{{"--steps", "ten"}, "--steps: 'ten' is not a whole number"},
                      BadCase{{"--dt", "0"}, "--dt: must be positive"},
                      BadCase{{"--dt", "abc"}, "--dt: 'abc' is not a finite number"},
                      BadCase{{"--substeps", "0"}, "--substeps: must be positive"},
                      BadCase{{"--policy", "pid"}, "--policy"},
                      BadCase{{"--gains", "fast"}, "--gains"},
                      BadCase{{"--plant", "heli"}, "--plant"},
                      BadCase{{"--noise-var", "-1"}, "--noise-var: must be non-negative"},
                      BadCase{{"--seed", "-1"}, "--seed"}, BadCase{{"--bogus"}, "bogus"},
                      BadCase{{"--set", "plant.rotor.rate_gain=-1"}, "plant.rotor.rate_gain"},
                      BadCase{{"--set", "dynamics.prior.em_init_jitter=1e-6"},
                              "dynamics.prior.em_init_jitter: 'em_init_jitter' was removed"},
                      BadCase{{"--sweep", "nonexistent.yaml"}, "--sweep and --experiment"}));

}  // namespace
}  // namespace gps
