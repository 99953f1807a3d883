#pragma once

// Private: gnuplot scripts and data files for the three figure kinds, and running gnuplot.

#include <string>
#include <vector>

#include "gps/report/aggregate.h"
#include "gps/report/figures.h"

namespace gps::report::internal {

// The series, reference lines and cost curves are those of the SVG figures (gps/report/figures.h):
// one description of a figure for both writers.

/// The text of a figure's data file and of the gnuplot script that reads it. The script writes
/// `<stem>.svg` and `<stem>.png` into its working directory and reads `data/<stem>.dat`.
struct PlotFiles {
  std::string data;
  std::string script;
};

/// Median line (+ shaded 68.27 % band) per iteration of each curve of each series, log y. The data
/// file's rows are "iteration rollouts median lower upper" (rollouts: env_samples_per_run) on
/// either axis; the script plots column 1 or 2 against the median.
PlotFiles CostPlot(const std::string& stem, const std::string& title, const std::string& ylabel,
                   const std::vector<FigureSeries>& series,
                   const std::vector<CostFigureCurve>& curves,
                   const std::vector<FigureLevel>& levels, XAxis x_axis = XAxis::kIteration);
/// One panel per iteration: median + band of the distance against time, log y, shared y range.
PlotFiles DistancePlot(const std::string& stem, const std::string& title,
                       const std::vector<FigureSeries>& series, const std::vector<int>& iterations);
/// Bars of an unstable percentage per iteration, one bar per experiment: `percent` over
/// `denominator` trajectories (iterations with denominator 0 have no bar). Rows "iteration
/// rollouts unstable_percent" on either axis, as CostPlot's.
PlotFiles UnstablePlot(
    const std::string& stem, const std::string& title, const std::string& ylabel,
    const std::vector<FigureSeries>& series,
    double IterationSummary::*percent = &IterationSummary::sample_unstable_percent,
    int IterationSummary::*denominator = &IterationSummary::samples,
    XAxis x_axis = XAxis::kIteration);

/// The executable `program` resolves to (a path is checked as is, a bare name on PATH), or "".
std::string FindProgram(const std::string& program);

/// Runs `program_path script_name` with working directory `dir`, stdout discarded and stderr
/// kept in `<dir>/<script_name>.log` (removed on success). Returns true if it exited with 0;
/// otherwise `error` holds the reason and gnuplot's messages.
bool RunGnuplot(const std::string& program_path, const std::string& dir,
                const std::string& script_name, std::string* error);

}  // namespace gps::report::internal
