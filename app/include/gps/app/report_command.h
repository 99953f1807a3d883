#pragma once

// `gpsfarm report --db PATH [--sweep NAME] --out DIR`: reads the completed runs of a store and
// writes the report (CSV, figures, index.html) through gps::report.

#include <iosfwd>
#include <string>
#include <vector>

namespace gps::app {

struct ReportCommandOptions {
  std::string db_path;
  std::string sweep;  ///< empty: every sweep of the store (one report subfolder each if several)
  std::string out_dir;
  std::vector<int> snapshot_iterations;  ///< --at: iterations of snapshot.csv and tables.md
  bool bootstrap = false;
  std::vector<double> levels;
  std::vector<std::string> level_experiments;
  bool policy_figures = false;
  bool figures = true;
  std::string x_axis = "iteration";  ///< --x-axis: iteration | rollouts (gps::report::XAxis)
};

/// Returns kExitOk, or kExitUsage (with a message on `err`) for a missing store or sweep,
/// kExitIncomplete if writing failed (gps/app/exit_codes.h).
int RunReportCommand(const ReportCommandOptions& options, std::ostream& err);

}  // namespace gps::app
