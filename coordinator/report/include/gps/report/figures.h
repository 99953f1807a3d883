#pragma once

// The thesis's three figure kinds as self-contained SVG text, drawn from the report's statistics
// (gps/report/aggregate.h) without any external program, and the CSV of exactly what each figure
// shows. These are the figures `index.html` shows and the live dashboard serves
// (coordinator/dashboard): both call GroupFigureSvg, so they show the same picture of the same
// numbers. The gnuplot files of the report (figures/*.svg, *.png) stay the print versions.
//
// Every figure is one <svg> element with a viewBox (it scales to its container), a legend row
// under the title, and a <title> tooltip on each plotted point or bar. Attributes for scripts
// and tests: class="gps-figure", data-kind="cost|unstable|distance" and data-points = the number
// of plotted medians (cost), bars (unstable) or time samples over all panels (distance).
// Colours: the Okabe–Ito palette, as the gnuplot figures.

#include <string>
#include <vector>

#include "gps/config/sweep.h"
#include "gps/report/aggregate.h"

namespace gps::report {

/// One experiment's curves in a figure.
struct FigureSeries {
  std::string title;                           ///< legend text
  const ExperimentSummary* summary = nullptr;  ///< never null
  double dt_s = 0.0;                           ///< control period; 0 = time axis in steps
};

/// A horizontal reference line on cost figures (drawn only if > 0: the axis is logarithmic).
struct FigureLevel {
  std::string name;
  double value = 0.0;
};

/// The x-axis of cost and unstable figures: the iteration, or the environment rollouts one run has
/// spent through it (IterationSummary::env_samples_per_run: pre-training and demonstration
/// rollouts included), on which MD-GPS and the imitation baselines compare at equal budgets.
enum class XAxis { kIteration, kRollouts };
/// "iteration" | "rollouts" (the report's `--x-axis` values); FromName returns false otherwise.
const char* XAxisName(XAxis axis);
bool XAxisFromName(const std::string& name, XAxis* axis);

/// Which statistic of IterationSummary a cost figure draws, and how.
struct CostFigureCurve {
  Band IterationSummary::*band = &IterationSummary::sample_cost;
  std::string suffix;  ///< appended to the series title in the legend ("" for one curve)
  bool dashed = false;
  bool shaded = true;  ///< draw the 68.27 % band
};

/// Median line with its shaded 68.27 % band per iteration for each curve of each series; log y.
std::string CostFigureSvg(const std::string& title, const std::string& ylabel,
                          const std::vector<FigureSeries>& series,
                          const std::vector<CostFigureCurve>& curves = {CostFigureCurve()},
                          const std::vector<FigureLevel>& levels = {},
                          XAxis x_axis = XAxis::kIteration);

/// Bars of an unstable percentage per iteration, one bar per series, side by side: `percent` over
/// `denominator` trajectories (an iteration with denominator 0 has no bar).
std::string UnstableFigureSvg(
    const std::string& title, const std::string& ylabel, const std::vector<FigureSeries>& series,
    double IterationSummary::*percent = &IterationSummary::sample_unstable_percent,
    int IterationSummary::*denominator = &IterationSummary::samples,
    XAxis x_axis = XAxis::kIteration);

/// One panel per iteration: median and band of the distance to the target against time, log y
/// with one range for all panels. Panels of iterations without curves say so.
std::string DistanceFigureSvg(const std::string& title, const std::vector<FigureSeries>& series,
                              const std::vector<int>& iterations);

/// Legend titles of the experiments one figure compares, in their order: "NAME (PAPER)" and, when
/// the experiments' resolved configurations differ in one or two settings, what this one sets them
/// to ("RQ7-A: adaptation_factor 1.15"), so a legend names the varied value. The setting is named
/// by its last key (its full dotted key if two such names clash); no suffix when more settings
/// differ (the experiments' labels then say what they are) or for a single experiment.
/// `configs[i]` may be null (an experiment the sweep does not know): it gets no suffix.
std::vector<std::string> LegendTitles(const std::vector<std::string>& names,
                                      const std::vector<std::string>& papers,
                                      const std::vector<const config::ExperimentConfig*>& configs);

/// The figure of one kind of a sweep's figure group: the samples' cost, unstable share or distance,
/// or with `policy` the global policy's cost (training conditions with band, held-out dashed) or
/// unstable share. `iterations` are the distance panels; `levels` are drawn on cost figures;
/// `x_axis` applies to cost and unstable figures (distance figures are against time).
std::string GroupFigureSvg(config::FigureKind kind, bool policy, const std::string& title,
                           const std::vector<FigureSeries>& series,
                           const std::vector<int>& iterations,
                           const std::vector<FigureLevel>& levels = {},
                           XAxis x_axis = XAxis::kIteration);

/// The numbers GroupFigureSvg draws, as tidy CSV (RFC 4180, a header row, numbers %.10g, empty
/// cells for undefined values). Columns:
///   cost:     experiment, curve (sample | training | held-out), iteration, seeds, values, median,
///             lower, upper, rollouts
///   unstable: experiment, iteration, trajectories, unstable, unstable_percent, rollouts
///   distance: experiment, iteration, time_step, time_s, trajectories, median, lower, upper,
///             rollouts
/// `experiment` is the series title; `rollouts` is the iteration's env_samples_per_run (the
/// rollouts x-axis), whichever axis the figure is drawn on (for distance it needs the summary of
/// every iteration up to the panel's, not only the panel's curves).
std::string GroupFigureCsv(config::FigureKind kind, bool policy,
                           const std::vector<FigureSeries>& series,
                           const std::vector<int>& iterations);

}  // namespace gps::report
