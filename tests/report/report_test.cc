#include "gps/report/report.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include "gnuplot.h"  // private header of gps::report (FindProgram)
#include "gps/base/random.h"
#include "gps/config/sweep.h"
#include "gps/report/figures.h"

namespace gps::report {
namespace {

namespace fs = std::filesystem;

constexpr int kIterations = 6;
constexpr int kSeeds = 3;
constexpr int kSamples = 8;  // M·N
constexpr int kSteps = 10;   // T

const char* kSweepText = R"(name: mini
seeds: 3
defaults:
  iterations: 6
experiments:
  CTRL:
    paper: [E1, E8]
    label: "control"
  RAND:
    paper: E2
    set:
      demonstrations.sub_policy.kind: random
  EMPTY:
    set: {step: {adaptation_factor: 2.0}}
figures:
  f1:
    title: "Cost 'quoted' & <b>escaped</b>"
    kind: cost
    experiments: [CTRL, RAND, EMPTY]
  f2:
    kind: [distance, unstable]
    experiments: [CTRL, RAND]
    iterations: [1, 3, 6]
  f3:
    experiments: [RAND]
)";

std::string ReadFile(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream out;
  out << in.rdbuf();
  return out.str();
}

// RFC 4180 reader for the report's files (quoted fields, "" escapes; no newlines inside fields).
std::vector<std::vector<std::string>> ReadCsv(const fs::path& path) {
  std::vector<std::vector<std::string>> rows;
  std::istringstream in(ReadFile(path));
  std::string line;
  while (std::getline(in, line)) {
    std::vector<std::string> row(1);
    bool quoted = false;
    for (std::size_t i = 0; i < line.size(); ++i) {
      const char c = line[i];
      if (quoted) {
        if (c == '"' && i + 1 < line.size() && line[i + 1] == '"') {
          row.back() += '"';
          ++i;
        } else if (c == '"') {
          quoted = false;
        } else {
          row.back() += c;
        }
      } else if (c == '"') {
        quoted = true;
      } else if (c == ',') {
        row.emplace_back();
      } else {
        row.back() += c;
      }
    }
    rows.push_back(row);
  }
  return rows;
}

std::string Number(double value) {
  char buffer[32];
  std::snprintf(buffer, sizeof(buffer), "%.10g", value);
  return buffer;
}

ExperimentData Synthetic(const std::string& name, double scale, int iterations,
                         double unstable_rate, std::uint64_t seed) {
  RandomStream stream(seed, "synthetic/" + name);
  ExperimentData data;
  data.name = name;
  data.pretraining_rollouts = 120;
  for (int k = 0; k < kSeeds; ++k) {
    SeedRun run;
    run.seed = static_cast<std::uint64_t>(k);
    for (int i = 1; i <= iterations; ++i) {
      IterationData it;
      it.iteration = i;
      for (int j = 0; j < kSamples; ++j) {
        it.sample_cost.push_back(scale * std::exp(0.5 * stream.Normal() - 0.4 * i));
        if (stream.Uniform() < unstable_rate) ++it.sample_unstable;
      }
      for (int j = 0; j < 3; ++j) {
        std::vector<double> curve(kSteps);
        for (int t = 0; t < kSteps; ++t) {
          curve[t] = std::exp(0.3 * stream.Normal()) * (2.0 * std::exp(-0.3 * t) + 0.1 / i);
        }
        it.sample_distance.push_back(curve);
      }
      it.policy_cost = {scale * 0.5 * std::exp(-0.3 * i), scale * 0.7 * std::exp(-0.3 * i)};
      it.test_cost = {scale * std::exp(-0.2 * i)};
      it.test_unstable = 0;
      run.iterations.push_back(it);
    }
    data.seeds.push_back(run);
  }
  return data;
}

ReportInput MakeInput() {
  ReportInput input;
  input.sweep = config::LoadSweepText(kSweepText, "mini.yaml");
  input.experiments.push_back(Synthetic("RAND", 100.0, kIterations, 0.6, 2));
  input.experiments.push_back(Synthetic("CTRL", 1.0, kIterations, 0.0, 1));
  // Not in the sweep, with a comma in its name (as grid names have): quoted, listed last.
  input.experiments.push_back(Synthetic("X@a=1,b=2", 10.0, 4, 0.1, 3));
  input.options.cost_levels = {0.5};
  input.options.level_experiments = {"CTRL"};
  return input;
}

class ReportTest : public ::testing::Test {
 protected:
  fs::path Dir(const std::string& name) {
    const fs::path dir =
        fs::temp_directory_path() / ("gps_report_test_" + std::to_string(::getpid())) / name;
    fs::remove_all(dir);
    return dir;
  }
  void TearDown() override {
    fs::remove_all(fs::temp_directory_path() / ("gps_report_test_" + std::to_string(::getpid())));
  }
  static bool HaveGnuplot() { return !internal::FindProgram("gnuplot").empty(); }
};

TEST_F(ReportTest, SeedsCsvHoldsEverySeedsOwnNumbers) {
  ReportInput input = MakeInput();
  input.options.figures = false;
  const fs::path dir = Dir("seeds");
  std::ostringstream err;
  ASSERT_TRUE(WriteReport(input, dir.string(), err).ok()) << err.str();
  const auto rows = ReadCsv(dir / "seeds.csv");
  ASSERT_FALSE(rows.empty());
  const std::vector<std::string> header = {"experiment",
                                           "paper",
                                           "seed",
                                           "iteration",
                                           "samples",
                                           "cost_median",
                                           "cost_min",
                                           "cost_max",
                                           "unstable",
                                           "policy_evaluations",
                                           "policy_cost_median",
                                           "policy_unstable",
                                           "test_evaluations",
                                           "test_cost_median",
                                           "test_unstable",
                                           "rollouts"};
  EXPECT_EQ(rows[0], header);
  // One row per (experiment, seed, iteration): RAND and CTRL 6 iterations, X 4, 3 seeds each.
  EXPECT_EQ(rows.size(), 1u + kSeeds * (kIterations + kIterations + 4));
  // Each row's numbers (printed %.10g) are that seed's alone: CTRL seed 1, iteration 2.
  const ExperimentData& ctrl = input.experiments[1];
  const IterationData& d = ctrl.seeds[1].iterations[1];
  ASSERT_EQ(d.iteration, 2);
  std::vector<double> sorted = d.sample_cost;
  std::sort(sorted.begin(), sorted.end());
  bool found = false;
  for (const auto& row : rows) {
    if (row[0] != "CTRL" || row[2] != "1" || row[3] != "2") continue;
    found = true;
    EXPECT_EQ(row[1], "E1/E8");
    EXPECT_EQ(row[4], std::to_string(kSamples));
    EXPECT_NEAR(std::stod(row[5]), ComputeBand(d.sample_cost).median,
                1e-9 * std::abs(ComputeBand(d.sample_cost).median));
    EXPECT_NEAR(std::stod(row[6]), sorted.front(), 1e-9 * std::abs(sorted.front()));
    EXPECT_NEAR(std::stod(row[7]), sorted.back(), 1e-9 * std::abs(sorted.back()));
    EXPECT_EQ(row[8], std::to_string(d.sample_unstable));
    EXPECT_EQ(row[9], "2");
    EXPECT_NEAR(std::stod(row[10]), ComputeBand(d.policy_cost).median,
                1e-9 * std::abs(ComputeBand(d.policy_cost).median));
    EXPECT_EQ(row[12], "1");
    EXPECT_EQ(row[14], "0");
    // Every seed flew 8 per iteration after 120 before iteration 1.
    EXPECT_EQ(row[15], Number(120.0 + 2 * kSamples));
  }
  EXPECT_TRUE(found);
}

TEST_F(ReportTest, CsvColumnsRowCountsAndValues) {
  ReportInput input = MakeInput();
  input.options.figures = false;
  input.options.seed_median_bootstrap = true;
  const fs::path dir = Dir("csv");
  std::ostringstream err;
  ASSERT_TRUE(WriteReport(input, dir.string(), err).ok()) << err.str();

  const auto iterations = ReadCsv(dir / "iterations.csv");
  const std::vector<std::string> header = {"experiment",
                                           "paper",
                                           "iteration",
                                           "seeds",
                                           "samples",
                                           "cost_median",
                                           "cost_lower",
                                           "cost_upper",
                                           "cost_nan",
                                           "unstable",
                                           "unstable_percent",
                                           "seed_median",
                                           "seed_median_ci_lower",
                                           "seed_median_ci_upper",
                                           "policy_evaluations",
                                           "policy_cost_median",
                                           "policy_cost_lower",
                                           "policy_cost_upper",
                                           "policy_unstable_percent",
                                           "test_evaluations",
                                           "test_cost_median",
                                           "test_cost_lower",
                                           "test_cost_upper",
                                           "test_unstable_percent",
                                           "env_samples_per_run",
                                           "policy_variance_median",
                                           "policy_variance_lower",
                                           "policy_variance_upper",
                                           "rollouts"};
  ASSERT_FALSE(iterations.empty());
  EXPECT_EQ(iterations[0], header);
  // No iteration here reports the policy variance: its columns are empty, not 0.
  EXPECT_EQ(iterations[1][27], "");
  // CTRL and RAND with 6 iterations each (sweep order), EMPTY none, then X with 4.
  ASSERT_EQ(iterations.size(), 1u + 6 + 6 + 4);
  for (const auto& row : iterations) ASSERT_EQ(row.size(), header.size());
  EXPECT_EQ(iterations[1][0], "CTRL");
  EXPECT_EQ(iterations[1][1], "E1/E8");
  EXPECT_EQ(iterations[7][0], "RAND");
  EXPECT_EQ(iterations[13][0], "X@a=1,b=2");
  EXPECT_NE(ReadFile(dir / "iterations.csv").find("\"X@a=1,b=2\""), std::string::npos);

  // The numbers are the aggregation's, row by row.
  AggregateOptions options;
  options.seed_median_bootstrap = true;
  const ExperimentSummary rand = AggregateExperiment(input.experiments[0], options);
  for (int i = 0; i < kIterations; ++i) {
    const auto& row = iterations[7 + i];
    const IterationSummary& s = rand.iterations[i];
    EXPECT_EQ(row[2], std::to_string(i + 1));
    EXPECT_EQ(row[3], "3");
    EXPECT_EQ(row[4], std::to_string(kSeeds * kSamples));
    EXPECT_EQ(row[5], Number(s.sample_cost.median));
    EXPECT_EQ(row[6], Number(s.sample_cost.lower));
    EXPECT_EQ(row[7], Number(s.sample_cost.upper));
    EXPECT_EQ(row[10], Number(s.sample_unstable_percent));
    EXPECT_EQ(row[11], Number(s.seed_median->median));
    EXPECT_EQ(row[12], Number(s.seed_median->lower));
    EXPECT_EQ(row[14], "6");
    EXPECT_EQ(row[24], Number(120.0 + kSamples * (i + 1)));
    EXPECT_EQ(row[28], row[24]);  // rollouts: the one count, under the name every file shares
  }

  const auto distances = ReadCsv(dir / "distances.csv");
  ASSERT_FALSE(distances.empty());
  EXPECT_EQ(distances[0],
            (std::vector<std::string>{"experiment", "paper", "iteration", "time_step", "time_s",
                                      "trajectories", "distance_median", "distance_lower",
                                      "distance_upper", "rollouts"}));
  // CTRL, RAND at {1, 3, 6} (figures f2, f3); X (in no figure) at the default {1, 2, 4}.
  ASSERT_EQ(distances.size(), 1u + 3 * 3 * kSteps);
  std::map<std::string, std::vector<std::string>> iterations_of;
  for (std::size_t r = 1; r < distances.size(); ++r) {
    if (distances[r][3] == "0") iterations_of[distances[r][0]].push_back(distances[r][2]);
    EXPECT_EQ(distances[r][5], std::to_string(kSeeds * 3));
    EXPECT_EQ(distances[r][9], Number(120.0 + kSamples * std::stoi(distances[r][2])));
  }
  EXPECT_EQ(iterations_of["CTRL"], (std::vector<std::string>{"1", "3", "6"}));
  EXPECT_EQ(iterations_of["X@a=1,b=2"], (std::vector<std::string>{"1", "2", "4"}));
  // time_s = t · dt with the default plant.dt_s = 0.03; empty for X (not in the sweep).
  EXPECT_EQ(distances[2][4], Number(0.03));
  EXPECT_EQ(distances.back()[4], "");

  const auto levels = ReadCsv(dir / "levels.csv");
  ASSERT_EQ(levels.size(), 1u + 2 * 3);  // 2 levels × 3 experiments with data
  EXPECT_EQ(levels[0], (std::vector<std::string>{"level_name", "level", "experiment", "paper",
                                                 "first_iteration", "median_at_first",
                                                 "env_samples_per_run", "rollouts"}));
  const ExperimentSummary ctrl = AggregateExperiment(input.experiments[1], {});
  const double final_ctrl = ctrl.iterations.back().sample_cost.median;
  EXPECT_EQ(levels[4][0], "final:CTRL");
  EXPECT_EQ(levels[4][1], Number(final_ctrl));
  EXPECT_EQ(levels[4][2], "CTRL");
  EXPECT_EQ(levels[4][4], std::to_string(*FirstIterationAtLevel(ctrl, final_ctrl)));
  EXPECT_EQ(levels[4][7], Number(120.0 + kSamples * std::stoi(levels[4][4])));
  EXPECT_EQ(levels[4][7], levels[4][6]);
  // RAND is 100 times costlier: never reaches the control's final cost.
  EXPECT_EQ(levels[5][2], "RAND");
  EXPECT_EQ(levels[5][4], "");
  EXPECT_EQ(levels[5][7], "");

  // Default snapshot: first, middle and last iteration of each experiment with data.
  const auto snapshot = ReadCsv(dir / "snapshot.csv");
  ASSERT_EQ(snapshot.size(), 1u + 3 * 3);
  EXPECT_EQ(snapshot[0][2], "iteration");
  std::vector<std::vector<std::string>> ctrl_rows;
  for (const auto& row : snapshot) {
    if (row[0] == "CTRL") ctrl_rows.push_back(row);
  }
  ASSERT_EQ(ctrl_rows.size(), 3u);
  EXPECT_EQ(ctrl_rows[0][2], "1");
  EXPECT_EQ(ctrl_rows[1][2], "3");  // middle of 6 iterations: the (6 − 1)/2-th of 0..5
  EXPECT_EQ(ctrl_rows[2][2], "6");
  EXPECT_EQ(ctrl_rows[2][4], Number(ctrl.iterations.back().sample_cost.median));
  EXPECT_EQ(snapshot[0].back(), "rollouts");
  EXPECT_EQ(ctrl_rows[1].back(), Number(120.0 + kSamples * 3));
  const std::string tables = ReadFile(dir / "tables.md");
  EXPECT_NE(tables.find("| CTRL | E1/E8 | 6 | "), std::string::npos) << tables;
  EXPECT_NE(tables.find("| final:CTRL |"), std::string::npos) << tables;

  // Chosen iterations; one past the end is the last, named as such, and never repeated.
  input.options.snapshot_iterations = {2, 5, 99, 6};
  const fs::path chosen = Dir("csv-at");
  ASSERT_TRUE(WriteReport(input, chosen.string(), err).ok()) << err.str();
  const auto at = ReadCsv(chosen / "snapshot.csv");
  std::vector<std::string> ctrl_iterations;
  for (const auto& row : at) {
    if (row[0] == "CTRL") ctrl_iterations.push_back(row[2]);
  }
  EXPECT_EQ(ctrl_iterations, (std::vector<std::string>{"2", "5", "6"}));

  const std::string html = ReadFile(dir / "index.html");
  EXPECT_EQ(html.find("<img"), std::string::npos);
  // Without gnuplot the page still draws its figures (inline SVG, gps/report/figures.h).
  EXPECT_NE(html.find("<svg class=\"gps-figure\" data-kind=\"cost\""), std::string::npos);
  EXPECT_NE(html.find("No completed runs yet for: EMPTY"), std::string::npos);
  EXPECT_NE(html.find("&lt;b&gt;escaped&lt;/b&gt;"), std::string::npos);
}

// Every CSV row that names an iteration carries the rollouts one run flew through it (MakeInput:
// 120 before iteration 1, then M·N = 8 per iteration), as its last column, on either x-axis.
TEST_F(ReportTest, EveryCsvRowWithAnIterationCarriesItsRollouts) {
  ReportInput input = MakeInput();
  input.options.figures = false;
  const fs::path by_iteration = Dir("rollouts-iteration");
  std::ostringstream err;
  ASSERT_TRUE(WriteReport(input, by_iteration.string(), err).ok()) << err.str();
  input.options.x_axis = XAxis::kRollouts;
  const fs::path by_rollouts = Dir("rollouts-rollouts");
  ASSERT_TRUE(WriteReport(input, by_rollouts.string(), err).ok()) << err.str();
  std::map<std::string, int> checked;
  for (const char* name :
       {"iterations.csv", "seeds.csv", "distances.csv", "levels.csv", "snapshot.csv"}) {
    // The axis is the figures' business: the files are the same bytes.
    EXPECT_EQ(ReadFile(by_iteration / name), ReadFile(by_rollouts / name)) << name;
    const auto rows = ReadCsv(by_iteration / name);
    ASSERT_GT(rows.size(), 1u) << name;
    const std::vector<std::string>& header = rows[0];
    ASSERT_EQ(header.back(), "rollouts") << name;
    const auto iteration = std::find_if(header.begin(), header.end(), [](const std::string& c) {
      return c == "iteration" || c == "first_iteration";
    });
    ASSERT_NE(iteration, header.end()) << name;
    const std::size_t column = static_cast<std::size_t>(iteration - header.begin());
    for (std::size_t r = 1; r < rows.size(); ++r) {
      ASSERT_EQ(rows[r].size(), header.size()) << name << " row " << r;
      if (rows[r][column].empty()) {  // levels.csv: a level never reached
        EXPECT_EQ(rows[r].back(), "") << name << " row " << r;
        continue;
      }
      EXPECT_EQ(rows[r].back(), Number(120.0 + kSamples * std::stoi(rows[r][column])))
          << name << " row " << r;
      ++checked[name];
    }
  }
  // 16 iterations (CTRL, RAND 6, X 4), of 3 seeds each, 10 distance steps at 3 iterations of each
  // experiment, 3 snapshot rows each, and the levels reached (CTRL reaches its own final median).
  EXPECT_EQ(checked["iterations.csv"], 16);
  EXPECT_EQ(checked["seeds.csv"], 3 * 16);
  EXPECT_EQ(checked["distances.csv"], 3 * 3 * kSteps);
  EXPECT_EQ(checked["snapshot.csv"], 3 * 3);
  EXPECT_GE(checked["levels.csv"], 1);
}

// The gnuplot data files hold the iteration and the rollouts of every row on either axis; only the
// script's choice of x column differs.
TEST_F(ReportTest, PlotDataHoldsTheIterationAndTheRolloutsOnEitherAxis) {
  const ReportInput input = MakeInput();
  AggregateOptions options;
  options.distance_iterations = {1, 6};
  const ExperimentSummary ctrl = AggregateExperiment(input.experiments[1], options);
  const std::vector<FigureSeries> series = {{"CTRL", &ctrl, 0.03}};
  const internal::PlotFiles cost_i =
      internal::CostPlot("c", "t", "cost", series, {{}}, {}, XAxis::kIteration);
  const internal::PlotFiles cost_r =
      internal::CostPlot("c", "t", "cost", series, {{}}, {}, XAxis::kRollouts);
  EXPECT_EQ(cost_i.data, cost_r.data);
  EXPECT_NE(cost_i.data.find("# CTRL: iteration rollouts median lower upper\n1 128 "),
            std::string::npos)
      << cost_i.data;
  EXPECT_NE(cost_i.data.find("\n6 168 "), std::string::npos) << cost_i.data;
  EXPECT_NE(cost_i.script.find("using 1:3 with linespoints"), std::string::npos);
  EXPECT_NE(cost_i.script.find("using 1:4:5 with filledcurves"), std::string::npos);
  EXPECT_NE(cost_r.script.find("using 2:3 with linespoints"), std::string::npos);
  EXPECT_NE(cost_r.script.find("using 2:4:5 with filledcurves"), std::string::npos);
  EXPECT_NE(cost_r.script.find("set xlabel 'environment rollouts per run'"), std::string::npos);

  const internal::PlotFiles unstable_i = internal::UnstablePlot(
      "u", "t", "unstable", series, &IterationSummary::sample_unstable_percent,
      &IterationSummary::samples, XAxis::kIteration);
  const internal::PlotFiles unstable_r = internal::UnstablePlot(
      "u", "t", "unstable", series, &IterationSummary::sample_unstable_percent,
      &IterationSummary::samples, XAxis::kRollouts);
  EXPECT_EQ(unstable_i.data, unstable_r.data);
  EXPECT_NE(unstable_i.data.find("iteration rollouts unstable_percent\n1 128 0\n"),
            std::string::npos)
      << unstable_i.data;
  EXPECT_NE(unstable_i.script.find("using ($1 + 0):3 with boxes"), std::string::npos);
  EXPECT_NE(unstable_r.script.find("using ($2 + 0):3 with boxes"), std::string::npos);

  const internal::PlotFiles distance = internal::DistancePlot("d", "t", series, {1, 6});
  EXPECT_NE(distance.data.find("# CTRL, iteration 6, 168 rollouts: time median lower upper\n"),
            std::string::npos)
      << distance.data;
}

TEST_F(ReportTest, FiguresAndIndexReferenceEveryFigure) {
  if (!HaveGnuplot()) {
    GTEST_SKIP() << "gnuplot is not installed (Debian: apt-get install gnuplot-nox)";
  }
  ReportInput input = MakeInput();
  input.options.policy_figures = true;
  const fs::path dir = Dir("figures");
  std::ostringstream err;
  ASSERT_TRUE(WriteReport(input, dir.string(), err).ok()) << err.str();
  const std::vector<std::string> stems = {
      "f1-cost", "f1-policy-cost", "f2-distance", "f2-unstable", "f2-policy-unstable",
      "f3-cost", "f3-policy-cost", "f3-distance", "f3-unstable", "f3-policy-unstable"};
  // Exactly these figures: one per group and kind, plus the policy figures asked for.
  int svg_files = 0;
  for (const auto& entry : fs::directory_iterator(dir / "figures")) {
    if (entry.path().extension() == ".svg") ++svg_files;
  }
  EXPECT_EQ(svg_files, static_cast<int>(stems.size()));
  const std::string html = ReadFile(dir / "index.html");
  for (const std::string& stem : stems) {
    const std::string svg = ReadFile(dir / "figures" / (stem + ".svg"));
    const std::string png = ReadFile(dir / "figures" / (stem + ".png"));
    EXPECT_NE(svg.find("<svg"), std::string::npos) << stem;
    EXPECT_GT(svg.size(), 1000u) << stem;
    ASSERT_GT(png.size(), 1000u) << stem;
    EXPECT_EQ(png.substr(0, 4), "\x89PNG") << stem;
    EXPECT_FALSE(fs::exists(dir / "figures" / (stem + ".gp.log"))) << stem;
    EXPECT_NE(html.find("href=\"figures/" + stem + ".svg\""), std::string::npos) << stem;
    EXPECT_NE(html.find("href=\"figures/" + stem + ".png\""), std::string::npos) << stem;
    EXPECT_NE(html.find("<div class=figure id=\"" + stem + "\">"), std::string::npos) << stem;
  }
  // Every figure is drawn in the page itself at full width, by the code the
  // dashboard draws it with: here the first group's cost figure, byte for byte.
  std::size_t inline_figures = 0;
  for (std::size_t at = html.find("<svg class=\"gps-figure\""); at != std::string::npos;
       at = html.find("<svg class=\"gps-figure\"", at + 1)) {
    ++inline_figures;
  }
  EXPECT_EQ(inline_figures, stems.size());
  std::vector<ExperimentSummary> summaries;
  for (const ExperimentData& data : input.experiments) {
    summaries.push_back(AggregateExperiment(data, {}));
  }
  std::vector<FigureSeries> f1_series;
  std::vector<std::string> names, papers;
  std::vector<const config::ExperimentConfig*> configs;
  for (const std::string& name : input.sweep.figures[0].experiments) {
    for (std::size_t i = 0; i < input.experiments.size(); ++i) {
      if (input.experiments[i].name != name || summaries[i].iterations.empty()) continue;
      const config::SweepExperiment* e = input.sweep.FindExperiment(name);
      std::string paper;
      for (const std::string& code : e->paper_codes) paper += (paper.empty() ? "" : "/") + code;
      names.push_back(name);
      papers.push_back(paper);
      configs.push_back(&e->config);
      f1_series.push_back({"", &summaries[i], e->config.plant().dt_s()});
    }
  }
  const std::vector<std::string> legends = LegendTitles(names, papers, configs);
  for (std::size_t i = 0; i < f1_series.size(); ++i) f1_series[i].title = legends[i];
  // The levels of MakeInput: 0.5, and CTRL's last median.
  std::string f1_cost = GroupFigureSvg(
      config::FigureKind::kCost, false, input.sweep.figures[0].title, f1_series, {},
      {{"level", 0.5}, {"final:CTRL", summaries[1].iterations.back().sample_cost.median}});
  f1_cost.erase(f1_cost.find(" xmlns="),
                std::string(" xmlns=\"http://www.w3.org/2000/svg\"").size());
  EXPECT_NE(html.find(f1_cost), std::string::npos);
  // The legend names the experiments with their paper codes.
  EXPECT_NE(ReadFile(dir / "figures" / "f1-cost.svg").find("CTRL (E1/E8)"), std::string::npos);
  const std::string ctrl_legend = legends[names[0] == "CTRL" ? 0 : 1];
  ASSERT_EQ(ctrl_legend.rfind("CTRL (E1/E8)", 0), 0u) << ctrl_legend;
  EXPECT_NE(ReadFile(dir / "figures" / "f1-policy-cost.svg").find(ctrl_legend + " held-out"),
            std::string::npos);
  // The cost figures draw the levels; the data file holds the plotted medians.
  EXPECT_NE(ReadFile(dir / "figures" / "f1-cost.svg").find("final:CTRL"), std::string::npos);
  const ExperimentSummary ctrl = AggregateExperiment(input.experiments[1], {});
  EXPECT_NE(ReadFile(dir / "figures" / "data" / "f1-cost.dat")
                .find("\n3 " + Number(120.0 + kSamples * 3) + " " +
                      Number(ctrl.iterations[2].sample_cost.median) + " "),
            std::string::npos);
  for (const char* csv :
       {"iterations.csv", "distances.csv", "levels.csv", "snapshot.csv", "tables.md"}) {
    EXPECT_NE(html.find(std::string("href=\"") + csv + "\""), std::string::npos) << csv;
  }
  // Self-contained: no absolute or remote references.
  EXPECT_EQ(html.find("src=\"/"), std::string::npos);
  EXPECT_EQ(html.find("href=\"/"), std::string::npos);
  EXPECT_EQ(html.find("http"), std::string::npos);

  // Same input → same bytes (CSV and figures).
  const fs::path again = Dir("figures-again");
  ASSERT_TRUE(WriteReport(input, again.string(), err).ok()) << err.str();
  for (const std::string& file :
       {std::string("iterations.csv"), std::string("index.html"),
        std::string("figures/f1-cost.svg"), std::string("figures/f2-distance.png")}) {
    EXPECT_EQ(ReadFile(dir / file), ReadFile(again / file)) << file;
  }
}

TEST_F(ReportTest, QuickstartSweepFileGivesItsTwoFigures) {
  if (!HaveGnuplot()) {
    GTEST_SKIP() << "gnuplot is not installed (Debian: apt-get install gnuplot-nox)";
  }
  ReportInput input;
  input.sweep = config::LoadSweepFile(std::string(GPS_SOURCE_DIR) + "/sweeps/quickstart.yaml");
  input.experiments.push_back(Synthetic("RQ-CTRL", 1.0, 10, 0.0, 4));
  input.experiments.push_back(Synthetic("RQ2-A", 100.0, 10, 0.8, 5));
  const fs::path dir = Dir("quickstart");
  std::ostringstream err;
  ASSERT_TRUE(WriteReport(input, dir.string(), err).ok()) << err.str();
  const std::string html = ReadFile(dir / "index.html");
  for (const std::string stem : {"cost-cost", "unstable-unstable"}) {
    EXPECT_GT(fs::file_size(dir / "figures" / (stem + ".png")), 1000u) << stem;
    EXPECT_NE(html.find("href=\"figures/" + stem + ".svg\""), std::string::npos) << stem;
    // The page's own drawing as a file: a standalone SVG (its namespace declared) whose body is
    // the figure index.html shows inline.
    std::string page = ReadFile(dir / "figures" / "page" / (stem + ".svg"));
    const std::string xmlns = " xmlns=\"http://www.w3.org/2000/svg\"";
    ASSERT_EQ(page.rfind("<svg" + xmlns, 0), 0u) << stem << ": " << page.substr(0, 80);
    page.erase(4, xmlns.size());
    EXPECT_NE(html.find(page), std::string::npos) << stem;
  }
  EXPECT_EQ(ReadCsv(dir / "iterations.csv").size(), 1u + 2 * 10);
  EXPECT_EQ(html.find("No completed runs"), std::string::npos);
}

TEST_F(ReportTest, MissingGnuplotFailsClearlyBeforeWriting) {
  ReportInput input = MakeInput();
  input.options.gnuplot = "/nonexistent/bin/gnuplot";
  const fs::path dir = Dir("missing");
  std::ostringstream err;
  const Status missing = WriteReport(input, dir.string(), err);
  EXPECT_EQ(missing.code(), Status::Code::kInvalidArgument);
  EXPECT_NE(missing.message().find("gnuplot not found"), std::string::npos) << missing.message();
  EXPECT_NE(missing.message().find("apt-get install gnuplot-nox"), std::string::npos)
      << missing.message();
  EXPECT_FALSE(fs::exists(dir));
  EXPECT_EQ(internal::FindProgram("/nonexistent/bin/gnuplot"), "");
  EXPECT_EQ(internal::FindProgram("surely-not-a-program-gpsfarm"), "");
}

TEST_F(ReportTest, InvalidInputIsReported) {
  ReportInput input = MakeInput();
  input.options.figures = false;
  input.experiments.push_back(input.experiments[0]);
  std::ostringstream err;
  const Status twice = WriteReport(input, Dir("dup").string(), err);
  EXPECT_EQ(twice.code(), Status::Code::kInvalidArgument);
  EXPECT_NE(twice.message().find("RAND is given twice"), std::string::npos) << twice.message();

  ReportInput bad = MakeInput();
  bad.options.figures = false;
  bad.experiments[0].seeds[0].iterations[0].sample_unstable = 99;
  const Status unstable = WriteReport(bad, Dir("bad").string(), err);
  EXPECT_EQ(unstable.code(), Status::Code::kInvalidArgument);
  EXPECT_NE(unstable.message().find("sample_unstable"), std::string::npos) << unstable.message();

  ReportInput options = MakeInput();
  options.options.figures = false;
  options.options.seed_median_bootstrap = true;
  options.options.bootstrap.confidence = 1.5;
  const Status confidence = WriteReport(options, Dir("opt").string(), err);
  EXPECT_EQ(confidence.code(), Status::Code::kInvalidArgument);
  EXPECT_NE(confidence.message().find("confidence"), std::string::npos) << confidence.message();
}

TEST_F(ReportTest, UnwritableDirectoryIsAnIoError) {
  ReportInput input = MakeInput();
  input.options.figures = false;
  const fs::path file = Dir("occupied");
  fs::create_directories(file.parent_path());
  std::ofstream(file) << "a file where the report's directory should be";
  std::ostringstream err;
  const Status s = WriteReport(input, file.string(), err);
  EXPECT_EQ(s.code(), Status::Code::kIoError) << s.ToString();
  EXPECT_NE(s.message().find(file.string()), std::string::npos) << s.message();
}

}  // namespace
}  // namespace gps::report
