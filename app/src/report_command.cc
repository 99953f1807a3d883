#include "gps/app/report_command.h"

#include <CLI/CLI.hpp>

#include <filesystem>
#include <iostream>
#include <memory>
#include <ostream>

#include "gps/app/args.h"
#include "gps/app/commands.h"
#include "gps/app/exit_codes.h"
#include "gps/config/sweep.h"
#include "gps/report/figures.h"
#include "gps/report/report.h"
#include "gps/report_input/from_store.h"
#include "gps/store/reader.h"

namespace gps::app {
namespace {

int WriteOneSweep(store::StoreReader& results, const std::string& name, const std::string& text,
                  const ReportCommandOptions& options, const std::string& out_dir,
                  std::ostream& err) {
  report::ReportInput input;
  try {
    // The coordinator accepted this text under its own limits, which may be higher than ours.
    input.sweep =
        config::LoadSweepText(text, name + " (as submitted)", config::SweepLimits::Unbounded());
  } catch (const config::SweepError& e) {
    err << "gpsfarm report: the stored text of sweep '" << name << "' no longer loads:\n"
        << e.what();
    return kExitUsage;
  }
  std::vector<store::CompletedRun> runs;
  const Status status = results.CompletedRuns(name, "", /*with_distances=*/true, &runs);
  if (!status.ok()) {
    err << "gpsfarm report: " << status.ToString() << "\n";
    return kExitUsage;
  }
  input.experiments = report_input::FromStoreRuns(input.sweep, runs);
  input.options.seed_median_bootstrap = options.bootstrap;
  input.options.cost_levels = options.levels;
  input.options.level_experiments = options.level_experiments;
  input.options.policy_figures = options.policy_figures;
  input.options.snapshot_iterations = options.snapshot_iterations;
  input.options.figures = options.figures;
  report::XAxisFromName(options.x_axis, &input.options.x_axis);  // checked by RunReportCommand
  if (const Status s = report::WriteReport(input, out_dir, err); !s.ok()) {
    err << "report: " << s.message() << "\n";
    return kExitIncomplete;
  }
  return kExitOk;
}

}  // namespace

int RunReportCommand(const ReportCommandOptions& options, std::ostream& err) {
  if (report::XAxis axis; !report::XAxisFromName(options.x_axis, &axis)) {
    err << "gpsfarm report: --x-axis: expected iteration or rollouts, got '" << options.x_axis
        << "'\n";
    return kExitUsage;
  }
  if (!std::filesystem::exists(options.db_path)) {
    err << "gpsfarm report: --db: no store at '" << options.db_path << "'\n";
    return kExitUsage;
  }
  std::unique_ptr<store::StoreReader> results;
  Status status = store::StoreReader::Open(options.db_path, &results);
  if (!status.ok()) {
    err << "gpsfarm report: " << options.db_path << ": " << status.ToString() << "\n";
    return kExitUsage;
  }
  std::vector<std::pair<std::string, std::string>> sweeps;
  status = results->SweepTexts(options.sweep, &sweeps);
  if (!status.ok()) {
    err << "gpsfarm report: " << status.ToString() << "\n";
    return kExitUsage;
  }
  if (sweeps.empty()) {
    err << "gpsfarm report: the store holds no sweep yet\n";
    return kExitUsage;
  }
  for (const auto& [name, text] : sweeps) {
    const std::string out = sweeps.size() == 1 ? options.out_dir : options.out_dir + "/" + name;
    const int rc = WriteOneSweep(*results, name, text, options, out, err);
    if (rc != kExitOk) return rc;
  }
  return kExitOk;
}

void AddReportCommand(CLI::App& app, int* exit_code) {
  static ReportCommandOptions options;
  static std::vector<std::string> levels;
  options = ReportCommandOptions{};
  levels.clear();
  CLI::App* report = app.add_subcommand("report", "Write CSV, figures and index.html from a store");
  report->add_option("--db", options.db_path, "Results store (SQLite)")->required();
  report->add_option("--sweep", options.sweep,
                     "Only this sweep (default: every sweep in the store)");
  report->add_option("--out", options.out_dir, "Output directory")->required();
  report->add_flag("--bootstrap", options.bootstrap,
                   "Also the median over seeds with a bootstrap confidence interval");
  report->add_option("--level", levels, "Mark the first iteration reaching this cost (repeatable)");
  report->add_option("--level-of", options.level_experiments,
                     "Use this experiment's final median cost as a level (repeatable)");
  report->add_flag("--policy-figures", options.policy_figures,
                   "Also draw the global policy's cost");
  report
      ->add_option("--at", options.snapshot_iterations,
                   "Iteration of snapshot.csv and tables.md (repeatable; default first, middle, "
                   "last)")
      ->check(CLI::PositiveNumber);
  report->add_flag("--no-figures{false}", options.figures, "CSV and index.html only (no gnuplot)");
  report->add_option("--x-axis", options.x_axis,
                     "x-axis of cost and unstable figures: iteration (default) | rollouts "
                     "(environment rollouts per run, pre-training included)");
  report->callback([exit_code] {
    for (const auto& level : levels) options.levels.push_back(ParseNumber(level, "--level"));
    *exit_code = RunReportCommand(options, std::cerr);
  });
}

}  // namespace gps::app
