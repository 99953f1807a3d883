// The SVG figures and their CSV (gps/report/figures.h): what index.html and the dashboard show.

#include "gps/report/figures.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <limits>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "gps/config/experiment.h"

namespace gps::report {
namespace {

// Counts non-overlapping occurrences of `needle`.
int Count(const std::string& text, const std::string& needle) {
  int n = 0;
  for (std::size_t at = text.find(needle); at != std::string::npos; at = text.find(needle, at + 1))
    ++n;
  return n;
}

// The value of attribute `name` on the root element.
std::string RootAttribute(const std::string& svg, const std::string& name) {
  const std::size_t end = svg.find('>');
  const std::size_t at = svg.find(" " + name + "=\"");
  if (at == std::string::npos || at > end) return "";
  const std::size_t start = at + name.size() + 3;
  return svg.substr(start, svg.find('"', start) - start);
}

// Iterations 1..n of `seeds` seeds, `samples` sample costs each, decaying; iteration `gap` absent.
ExperimentSummary Summary(const std::string& name, int n, double scale, int gap = 0,
                          std::int64_t pretraining_rollouts = 0) {
  ExperimentData data;
  data.name = name;
  data.pretraining_rollouts = pretraining_rollouts;
  for (int seed = 0; seed < 2; ++seed) {
    SeedRun run;
    run.seed = static_cast<std::uint64_t>(seed);
    for (int i = 1; i <= n; ++i) {
      if (i == gap) continue;
      IterationData it;
      it.iteration = i;
      for (int j = 0; j < 5; ++j) it.sample_cost.push_back(scale * (1.0 + j + seed) / i);
      it.sample_unstable = i % 3 == 0 ? 1 : 0;
      it.policy_cost = {scale / i, 2 * scale / i};
      it.test_cost = {3 * scale / i};
      it.test_unstable = 0;
      for (int c = 0; c < 2; ++c) {
        std::vector<double> curve;
        for (int t = 0; t < 8; ++t) curve.push_back((2.0 + c + seed) * std::exp(-0.3 * t) / i);
        it.sample_distance.push_back(curve);
      }
      run.iterations.push_back(it);
    }
    data.seeds.push_back(run);
  }
  AggregateOptions options;
  options.distance_iterations = {1, n};
  return AggregateExperiment(data, options);
}

TEST(FiguresTest, CostFigureDrawsOneMarkerPerMedianWithItsNumbersInTheTooltip) {
  const ExperimentSummary a = Summary("A", 6, 1.0);
  const ExperimentSummary b = Summary("B & <C>", 6, 10.0, /*gap=*/3);
  const std::string svg =
      CostFigureSvg("Cost \"quoted\" <b>", "cost", {{"A (E1)", &a, 0.03}, {"B & <C>", &b, 0.03}});
  EXPECT_EQ(svg.rfind("<svg xmlns=\"http://www.w3.org/2000/svg\" class=\"gps-figure\"", 0), 0u);
  EXPECT_EQ(svg.substr(svg.size() - 7), "</svg>\n");
  EXPECT_EQ(RootAttribute(svg, "data-kind"), "cost");
  EXPECT_EQ(RootAttribute(svg, "data-points"), "11");  // 6 + 5 (B has no iteration 3)
  EXPECT_EQ(Count(svg, "<circle "), 11);
  // B's gap splits its line and band in two; A has one of each.
  EXPECT_EQ(Count(svg, "<polyline "), 3);
  EXPECT_EQ(Count(svg, "<polygon "), 3);
  // Text is escaped; nothing of it can open an element.
  EXPECT_NE(svg.find("Cost &quot;quoted&quot; &lt;b&gt;"), std::string::npos);
  EXPECT_NE(svg.find("B &amp; &lt;C&gt;"), std::string::npos);
  EXPECT_EQ(svg.find("<b>"), std::string::npos);
  EXPECT_EQ(svg.find("<C>"), std::string::npos);
  // The tooltip of A's first point holds its median and band, three significant digits.
  const Band& first = a.iterations.front().sample_cost;
  char text[160];
  std::snprintf(text, sizeof text,
                "A (E1), iteration 1 (2 seeds): median %.3g, 68.27 %% band [%.3g, %.3g]",
                first.median, first.lower, first.upper);
  EXPECT_NE(svg.find(text), std::string::npos) << text;
  // Same numbers, same bytes (the dashboard compares figures by their text).
  EXPECT_EQ(svg, CostFigureSvg("Cost \"quoted\" <b>", "cost",
                               {{"A (E1)", &a, 0.03}, {"B & <C>", &b, 0.03}}));
}

TEST(FiguresTest, LogAxisLabelsAtLeastThreeTicksAndIgnoresInfinities) {
  ExperimentSummary narrow;
  narrow.name = "narrow";
  for (int i = 1; i <= 3; ++i) {
    IterationSummary s;
    s.iteration = i;
    s.seeds = 1;
    s.sample_cost = {0.3 + 0.05 * i, 0.25, i == 2 ? std::numeric_limits<double>::infinity() : 0.5,
                     4, 0};
    narrow.iterations.push_back(s);
  }
  const std::string svg = CostFigureSvg("t", "cost", {{"narrow", &narrow, 0.0}});
  // Within 0.22..0.58 no decade falls: 0.3, 0.4, 0.5 are labelled instead.
  for (const char* label : {">0.3<", ">0.4<", ">0.5<"})
    EXPECT_NE(svg.find(label), std::string::npos) << label;
  EXPECT_EQ(svg.find("nan"), std::string::npos);
  EXPECT_EQ(svg.find("inf\""), std::string::npos);  // no infinite coordinate
  EXPECT_EQ(RootAttribute(svg, "data-points"), "3");
}

TEST(FiguresTest, NarrowLogAxisLabelsHundredthsSoNearbyMediansCanBeReadOff) {
  // Final costs such as 0.209 and 0.223 (two experiments' medians): labels 0.2 and 0.3 alone
  // cannot tell them apart.
  ExperimentSummary narrow;
  narrow.name = "narrow";
  for (int i = 1; i <= 2; ++i) {
    IterationSummary s;
    s.iteration = i;
    s.seeds = 1;
    s.sample_cost = {i == 1 ? 0.209 : 0.223, 0.205, 0.228, 4, 0};
    narrow.iterations.push_back(s);
  }
  const std::string svg = CostFigureSvg("t", "cost", {{"narrow", &narrow, 0.0}});
  for (const char* label : {">0.21<", ">0.22<"})
    EXPECT_NE(svg.find(label), std::string::npos) << label;
  // At most ten labels on the axis.
  int labels = 0;
  for (std::size_t at = svg.find("text-anchor=\"end\">0."); at != std::string::npos;
       at = svg.find("text-anchor=\"end\">0.", at + 1))
    ++labels;
  EXPECT_GE(labels, 3);
  EXPECT_LE(labels, 10);
}

TEST(FiguresTest, WideLogAxisLabelsOneTwoFive) {
  ExperimentSummary wide;
  wide.name = "wide";
  for (int i = 1; i <= 2; ++i) {
    IterationSummary s;
    s.iteration = i;
    s.seeds = 1;
    s.sample_cost = {i == 1 ? 50.0 : 0.2, 0.2, 50.0, 4, 0};
    wide.iterations.push_back(s);
  }
  const std::string svg = CostFigureSvg("t", "cost", {{"wide", &wide, 0.0}});
  for (const char* label : {">0.2<", ">0.5<", ">1<", ">2<", ">5<", ">10<", ">20<", ">50<"})
    EXPECT_NE(svg.find(label), std::string::npos) << label;
  EXPECT_EQ(svg.find(">0.3<"), std::string::npos);
}

TEST(FiguresTest, ReferenceLinesHaveOneDashPatternEach) {
  const ExperimentSummary a = Summary("A", 4, 1.0);
  const std::string svg = CostFigureSvg("t", "cost", {{"A", &a, 0.0}}, {CostFigureCurve()},
                                        {{"control", 0.3}, {"vanilla", 0.4}, {"thesis", 0.5}});
  std::set<std::string> dashes;
  for (const char* name : {"control = 0.3", "vanilla = 0.4", "thesis = 0.5"}) {
    const std::size_t title = svg.find(std::string("<title>") + name);
    ASSERT_NE(title, std::string::npos) << name;
    const std::size_t line = svg.rfind("<line", title);
    const std::size_t dash = svg.find("stroke-dasharray=\"", line);
    ASSERT_LT(dash, title) << name;
    dashes.insert(svg.substr(dash, svg.find('"', dash + 18) - dash));
  }
  EXPECT_EQ(dashes.size(), 3u);
}

TEST(FiguresTest, LegendTitlesNameTheVariedSetting) {
  config::ExperimentConfig a, b, c;
  a.mutable_step()->set_adaptation_factor(1.15);
  b.mutable_step()->set_adaptation_factor(4.0);
  // c: the default factor.
  const std::vector<std::string> titles =
      LegendTitles({"RQ7-A", "RQ7-E", "CTRL"}, {"", "", "E1/E8"}, {&a, &b, &c});
  EXPECT_EQ(titles[0], "RQ7-A: adaptation_factor 1.15");
  EXPECT_EQ(titles[1], "RQ7-E: adaptation_factor 4");
  // The default factor (thesis C.3), in the fewest digits that read back exactly.
  EXPECT_EQ(titles[2], "CTRL (E1/E8): adaptation_factor 1.33");
  // Two settings varied: both named.
  b.mutable_plant()->set_dt_s(0.02);
  EXPECT_EQ(LegendTitles({"A", "B"}, {"", ""}, {&a, &b})[1], "B: dt_s 0.02, adaptation_factor 4");
  // Three varied: the experiments' labels say what they are, the legend only names them.
  b.mutable_plant()->set_horizon_steps(60);
  EXPECT_EQ(LegendTitles({"A", "B"}, {"", "E2"}, {&a, &b}),
            (std::vector<std::string>{"A", "B (E2)"}));
  // Whole numbers without an exponent; a setting the canonical text leaves out for one of them
  // (`algorithm` for MD-GPS) is varied too, and named as the default there.
  config::ExperimentConfig mdgps, bc;
  mdgps.set_iterations(10);
  bc.set_iterations(21);
  bc.set_algorithm(config::ExperimentConfig::BC);
  EXPECT_EQ(LegendTitles({"RQ-CTRL", "BC-CTRL"}, {"E1", ""}, {&mdgps, &bc}),
            (std::vector<std::string>{"RQ-CTRL (E1): algorithm default, iterations 10",
                                      "BC-CTRL: algorithm bc, iterations 21"}));
  // One experiment, or one the sweep does not know: nothing to compare.
  EXPECT_EQ(LegendTitles({"A"}, {""}, {&a}), std::vector<std::string>{"A"});
  EXPECT_EQ(LegendTitles({"A", "X"}, {"", ""}, {&a, nullptr}),
            (std::vector<std::string>{"A", "X"}));
}

TEST(FiguresTest, FourOrMoreCostSeriesAddOnePanelPerExperiment) {
  std::vector<ExperimentSummary> summaries;
  for (int i = 0; i < 5; ++i) summaries.push_back(Summary("E" + std::to_string(i), 6, 1.0 + i));
  std::vector<FigureSeries> series;
  for (const ExperimentSummary& s : summaries) series.push_back({s.name, &s, 0.0});
  const std::string five = CostFigureSvg("t", "cost", series);
  EXPECT_EQ(RootAttribute(five, "data-panels"), "5");
  std::size_t panels = 0;
  for (std::size_t at = five.find("<g class=\"panel\">"); at != std::string::npos;
       at = five.find("<g class=\"panel\">", at + 1))
    ++panels;
  EXPECT_EQ(panels, 5u);
  // The point count is the overlay's: one marker per median of each series.
  EXPECT_EQ(RootAttribute(five, "data-points"), "30");
  // Each panel names its experiment in the experiment's colour.
  EXPECT_NE(five.find(">E3</text>"), std::string::npos);
  // Three series: the overlay alone.
  series.resize(3);
  const std::string three = CostFigureSvg("t", "cost", series);
  EXPECT_EQ(three.find("class=\"panel\""), std::string::npos);
  EXPECT_EQ(three.find("data-panels"), std::string::npos);
}

TEST(FiguresTest, UnstableBarsAndDistancePanels) {
  const ExperimentSummary a = Summary("A", 6, 1.0);
  const std::string bars = UnstableFigureSvg("u", "unstable [%]", {{"A", &a, 0.0}});
  EXPECT_EQ(RootAttribute(bars, "data-kind"), "unstable");
  EXPECT_EQ(RootAttribute(bars, "data-points"), "6");
  // Iteration 3: one of 5 samples in each of 2 seeds.
  EXPECT_NE(bars.find("A, iteration 3: 20 % unstable (2 of 10)"), std::string::npos);

  const std::string distance = DistanceFigureSvg("d", {{"A", &a, 0.5}}, {1, 6, 9});
  EXPECT_EQ(RootAttribute(distance, "data-kind"), "distance");
  EXPECT_EQ(RootAttribute(distance, "data-points"), "16");  // 8 steps at 1 and at 6; none at 9
  for (const char* panel : {">iteration 1<", ">iteration 6<", ">iteration 9<"}) {
    EXPECT_NE(distance.find(panel), std::string::npos) << panel;
  }
  EXPECT_EQ(Count(distance, ">no data<"), 1);
  EXPECT_NE(distance.find(">time [s]<"), std::string::npos);
  EXPECT_NE(DistanceFigureSvg("d", {{"A", &a, 0.0}}, {1}).find(">time step<"), std::string::npos);

  const std::string empty = CostFigureSvg("e", "cost", {});
  EXPECT_NE(empty.find(">no data<"), std::string::npos);
  EXPECT_EQ(RootAttribute(empty, "data-points"), "0");
}

TEST(FiguresTest, CsvHoldsExactlyWhatTheFigureDraws) {
  // 100 rollouts before iteration 1, then 5 per seed and iteration: 100 + 5 i through iteration i.
  const ExperimentSummary a = Summary("A", 4, 1.0, 0, 100);
  const std::vector<FigureSeries> series = {{"A, \"x\"", &a, 0.5}};
  std::istringstream cost(GroupFigureCsv(config::FigureKind::kCost, false, series, {}));
  std::string line;
  std::getline(cost, line);
  EXPECT_EQ(line, "experiment,curve,iteration,seeds,values,median,lower,upper,rollouts");
  std::getline(cost, line);
  const Band& b = a.iterations.front().sample_cost;
  char expected[200];
  std::snprintf(expected, sizeof expected, "\"A, \"\"x\"\"\",sample,1,2,10,%.10g,%.10g,%.10g,105",
                b.median, b.lower, b.upper);
  EXPECT_EQ(line, expected);
  int rows = 0;
  while (std::getline(cost, line)) ++rows;
  EXPECT_EQ(rows, 3);

  const std::string policy = GroupFigureCsv(config::FigureKind::kCost, true, series, {});
  EXPECT_EQ(Count(policy, ",training,"), 4);
  EXPECT_EQ(Count(policy, ",held-out,"), 4);
  EXPECT_EQ(Count(policy, ",120\n"), 2);  // iteration 4 of both curves

  std::istringstream unstable(GroupFigureCsv(config::FigureKind::kUnstable, false, series, {}));
  std::getline(unstable, line);
  EXPECT_EQ(line, "experiment,iteration,trajectories,unstable,unstable_percent,rollouts");
  for (int i = 0; i < 3; ++i) std::getline(unstable, line);
  EXPECT_EQ(line, "\"A, \"\"x\"\"\",3,10,2,20,115");

  std::istringstream distance(GroupFigureCsv(config::FigureKind::kDistance, false, series, {4}));
  std::getline(distance, line);
  EXPECT_EQ(line, "experiment,iteration,time_step,time_s,trajectories,median,lower,upper,rollouts");
  std::getline(distance, line);
  EXPECT_EQ(line.rfind("\"A, \"\"x\"\"\",4,0,0,4,", 0), 0u) << line;
  rows = 1;
  while (std::getline(distance, line)) {
    ++rows;
    EXPECT_EQ(line.substr(line.rfind(',')), ",120") << line;
  }
  EXPECT_EQ(rows, 8);
}

}  // namespace
}  // namespace gps::report

namespace gps::report {
namespace {

// The centre x of every marker <circle> in `svg`, in document order.
std::vector<double> CircleXs(const std::string& svg) {
  std::vector<double> xs;
  for (std::size_t at = svg.find("<circle "); at != std::string::npos;
       at = svg.find("<circle ", at + 1)) {
    const std::size_t cx = svg.find("cx=\"", at) + 4;
    xs.push_back(std::stod(svg.substr(cx, svg.find('"', cx) - cx)));
  }
  return xs;
}

TEST(FiguresTest, RolloutsAxisPlacesEveryIterationAtTheRolloutsSpentByThen) {
  // "MD" spends 404 rollouts before iteration 1, "BC" none; both 5 per iteration.
  ExperimentSummary md = Summary("MD", 4, 1.0), bc = Summary("BC", 4, 1.0);
  for (IterationSummary& s : md.iterations) s.env_samples_per_run = 404 + 5.0 * s.iteration;
  for (IterationSummary& s : bc.iterations) s.env_samples_per_run = 5.0 * s.iteration;
  const std::vector<FigureSeries> series = {{"MD", &md, 0.03}, {"BC", &bc, 0.03}};
  const std::string by_iteration = CostFigureSvg("t", "cost", series);
  // The default axis is the iteration, and the same bytes as before the axis was a choice.
  EXPECT_EQ(by_iteration,
            CostFigureSvg("t", "cost", series, {CostFigureCurve()}, {}, XAxis::kIteration));
  const std::vector<double> xi = CircleXs(by_iteration);
  ASSERT_EQ(xi.size(), 8u);
  EXPECT_DOUBLE_EQ(xi[0], xi[4]);  // iteration 1 of both at one x
  const std::string by_rollouts =
      CostFigureSvg("t", "cost", series, {CostFigureCurve()}, {}, XAxis::kRollouts);
  EXPECT_NE(by_rollouts.find("environment rollouts per run"), std::string::npos);
  EXPECT_NE(by_rollouts.find("MD, iteration 1 (2 seeds, 409 rollouts)"), std::string::npos);
  const std::vector<double> xr = CircleXs(by_rollouts);
  ASSERT_EQ(xr.size(), 8u);
  EXPECT_GT(xr[0], xr[7]);  // MD's first iteration lies right of BC's last
  // Equal steps of rollouts are equal steps on the axis.
  EXPECT_NEAR(xr[1] - xr[0], xr[5] - xr[4], 0.15);  // pixels are written to 0.1
  const std::string unstable =
      GroupFigureSvg(config::FigureKind::kUnstable, false, "t", series, {}, {}, XAxis::kRollouts);
  EXPECT_EQ(RootAttribute(unstable, "data-points"), "8");
  EXPECT_NE(unstable.find("BC, iteration 2, 10 rollouts:"), std::string::npos);
  XAxis axis = XAxis::kIteration;
  EXPECT_TRUE(XAxisFromName("rollouts", &axis));
  EXPECT_EQ(axis, XAxis::kRollouts);
  EXPECT_FALSE(XAxisFromName("seconds", &axis));
}

}  // namespace
}  // namespace gps::report
