#pragma once

// `gpsfarm report`: turns completed runs into tidy CSV, the thesis's three figure kinds (gnuplot,
// SVG and PNG) for the sweep's figure groups, and an index.html that shows every figure beside its
// numbers. The statistics are gps/report/aggregate.h; this header is the file-writing front end.
//
// Output directory layout (paths relative, so the directory can be moved or served as is):
//   index.html       every figure (inline SVG, gps/report/figures.h: the dashboard's figures) with
//                    a table of its numbers; links to everything below
//   iterations.csv   one row per (experiment, iteration)
//   distances.csv    one row per (experiment, iteration, time step), chosen iterations only
//   levels.csv       one row per (cost level, experiment): first iteration at the level
//   snapshot.csv     one row per (experiment, iteration of ReportOptions::snapshot_iterations)
//   tables.md        the snapshot and the levels as Markdown tables, for documents
//   figures/<group>-<kind>.svg and .png   one per figure group and kind (cost|distance|unstable;
//                    with policy_figures also policy-cost and policy-unstable)
//   figures/<group>-<kind>.gp   the gnuplot script that drew them (cd figures && gnuplot X.gp)
//   figures/page/<group>-<kind>.svg   the figure as index.html (and the dashboard) draws it:
//                    small multiples under an overlay of many bands, minor tics labelled on log
//                    axes (figures.h); for documents
//   figures/data/<group>-<kind>.dat   the numbers that script plots, one block per curve
//                    (gnuplot's `index`), space separated, a "#" line naming the columns:
//                    cost     iteration rollouts median lower upper
//                    unstable iteration rollouts unstable_percent
//                    distance time median lower upper (the block's comment line names its
//                             iteration and the rollouts through it)
//                    both x columns whatever ReportOptions::x_axis is; the script plots one
//
// CSV: RFC 4180 (comma separated, fields with a comma or quote are quoted, "" inside quotes), a
// header row, numbers as %.10g, an empty cell where a value is not available (no data, all NaN,
// option off). Experiments in sweep order, then any experiment with data that the sweep lacks.
// Every row that names an iteration ends with `rollouts`: the environment rollouts one run of the
// experiment has flown through that iteration, pre-training and demonstration rollouts included
// (IterationSummary::env_samples_per_run, the count of the rollouts x-axis), mean over the seeds
// that reached it; present whatever ReportOptions::x_axis is. It is always the last column, so
// readers that take columns by position keep working.
//
// iterations.csv columns:
//   experiment, paper      sweep name; paper codes joined by "/" (e.g. "E1/E8"), may be empty
//   iteration              1-based
//   seeds                  seeds with data for this iteration
//   samples                sampled trajectories pooled (M·N·seeds)
//   cost_median, cost_lower, cost_upper
//                          median and central 68.27 % band (type-7 quantiles 0.158655 and
//                          0.841345) of the pooled sample costs: the thesis's curves
//   cost_nan               sample costs that were NaN and left out
//   unstable, unstable_percent
//                          unstable sampled trajectories: count, 100·count/samples
//   seed_median, seed_median_ci_lower, seed_median_ci_upper
//                          median over seeds of each seed's median sample cost, with its
//                          percentile-bootstrap interval (only with seed_median_bootstrap)
//   policy_evaluations, policy_cost_median, policy_cost_lower, policy_cost_upper,
//   policy_unstable_percent
//                          the global policy on the training conditions, seeds pooled
//   test_evaluations, test_cost_median, test_cost_lower, test_cost_upper, test_unstable_percent
//                          the global policy on the held-out conditions, seeds pooled
//   env_samples_per_run    environment rollouts one run used through this iteration:
//                          pre-training rollouts + Σ M·N (mean over seeds)
//   policy_variance_median, policy_variance_lower, policy_variance_upper
//                          mean diag Σ_π of the global policy over the seeds that report it
//   rollouts               the same count as env_samples_per_run (the name every file shares)
// distances.csv columns:
//   experiment, paper, iteration
//   time_step              t = 0 .. T−1
//   time_s                 t·dt with the experiment's plant.dt_s (empty if not in the sweep)
//   trajectories           sampled trajectories pooled at this step (all seeds)
//   distance_median, distance_lower, distance_upper
//                          [m], median and 68.27 % band
//   rollouts               environment rollouts one run used through this iteration
// levels.csv columns:
//   level_name             "level" for ReportOptions::cost_levels, "final:<experiment>" for
//                          ReportOptions::level_experiments (that experiment's last median)
//   level                  the cost level
//   experiment, paper
//   first_iteration        first iteration whose pooled median cost is <= level (empty: never)
//   median_at_first        the median there
//   env_samples_per_run, rollouts
//                          environment rollouts one run used through that iteration (one count)
// snapshot.csv columns (an iteration beyond an experiment's last is its last; the row says which):
//   experiment, paper, iteration, seeds, cost_median, cost_lower, cost_upper, unstable_percent,
//   policy_cost_median, policy_unstable_percent, test_cost_median, test_unstable_percent,
//   env_samples_per_run, rollouts
//                          as in iterations.csv
// seeds.csv columns (one row per experiment, seed and iteration: each seed's own numbers):
//   experiment, paper, seed, iteration, samples, cost_median, cost_min, cost_max, unstable,
//   policy_evaluations, policy_cost_median, policy_unstable, test_evaluations, test_cost_median,
//   test_unstable
//   rollouts               the experiment's count at this iteration, as in iterations.csv

#include <cstdint>
#include <iosfwd>
#include <string>
#include <vector>

#include "gps/base/status.h"
#include "gps/config/sweep.h"
#include "gps/report/aggregate.h"
#include "gps/report/figures.h"

namespace gps::report {

/// What the report computes and draws beyond its defaults.
struct ReportOptions {
  /// Also compute the median over seeds with a percentile-bootstrap interval (iterations.csv
  /// columns seed_median*), with these settings.
  bool seed_median_bootstrap = false;
  BootstrapOptions bootstrap;
  /// Cost levels whose first-reaching iteration goes into levels.csv (drawn as dashed lines on the
  /// cost figures).
  std::vector<double> cost_levels;
  /// Experiments whose final-iteration median cost becomes a level too ("the number of
  /// environment samples each experiment used to reach the control's final cost").
  std::vector<std::string> level_experiments;
  /// Also draw the global policy's cost (training conditions, band; held-out conditions, dashed)
  /// beside every cost figure and its unstable percentage beside every unstable figure, as
  /// `<group>-policy-cost` and `<group>-policy-unstable`.
  bool policy_figures = false;
  /// The x-axis of every cost and unstable figure (gnuplot and index.html): the iteration, or the
  /// environment rollouts one run has spent through it (env_samples_per_run), so algorithms with
  /// different budgets before and per iteration (MD-GPS, BC, DAgger) compare at equal rollouts.
  XAxis x_axis = XAxis::kIteration;
  /// Iterations (1-based) of snapshot.csv and tables.md; empty: the first, middle and last.
  std::vector<int> snapshot_iterations;
  /// Draw the gnuplot figure files (needs gnuplot); without, the CSV files and index.html only
  /// (whose inline figures need no gnuplot).
  bool figures = true;
  /// The gnuplot program: a name looked up on PATH, or a path.
  std::string gnuplot = "gnuplot";
};

/// Everything the report reads. The lead or the farm fills it from the store.
struct ReportInput {
  /// The sweep: figure groups, experiment order, paper codes, labels, dt for the time axis.
  config::Sweep sweep;
  /// The runs, one entry per experiment (any order, names unique). Experiments of the sweep without
  /// an entry (or without seeds) appear as "no data" in index.html and are left out of the figures.
  std::vector<ExperimentData> experiments;
  ReportOptions options;
};

/// Writes the report into `out_dir` (created if needed; files of an earlier report are replaced).
/// Fails with kInvalidArgument on invalid input or options, or gnuplot missing (both checked
/// before anything is written); kIoError for a file or directory that cannot be written;
/// kIncomplete when a gnuplot run failed (its messages go to `err`, as do warnings such as a
/// skipped level; the CSV files and index.html are still written).
Status WriteReport(const ReportInput& input, const std::string& out_dir, std::ostream& err);

}  // namespace gps::report
