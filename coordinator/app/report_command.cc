#include "report_command.h"

#include <filesystem>
#include <memory>
#include <ostream>

#include "gps/config/sweep.h"
#include "gps/report/from_store.h"
#include "gps/report/report.h"
#include "gps/store/results_store.h"

namespace gps::app {
namespace {

int WriteOneSweep(store::ResultsStore& results, const std::string& name, const std::string& text,
                  const ReportCommandOptions& options, const std::string& out_dir,
                  std::ostream& err) {
  report::ReportInput input;
  try {
    input.sweep = config::LoadSweepText(text, name + " (as submitted)");
  } catch (const config::SweepError& e) {
    err << "gpsfarm report: the stored text of sweep '" << name << "' no longer loads:\n" << e.what();
    return 2;
  }
  std::vector<store::CompletedRun> runs;
  const store::Status status = results.CompletedRuns(name, "", /*with_distances=*/true, &runs);
  if (!status.ok()) {
    err << "gpsfarm report: " << status.ToString() << "\n";
    return 2;
  }
  input.experiments = report::FromStoreRuns(input.sweep, runs);
  input.options.seed_median_bootstrap = options.bootstrap;
  input.options.cost_levels = options.levels;
  input.options.level_experiments = options.level_experiments;
  input.options.policy_figures = options.policy_figures;
  input.options.snapshot_iterations = options.snapshot_iterations;
  input.options.figures = options.figures;
  return report::WriteReport(input, out_dir, err) == 0 ? 0 : 1;
}

}  // namespace

int RunReportCommand(const ReportCommandOptions& options, std::ostream& err) {
  if (!std::filesystem::exists(options.db_path)) {
    err << "gpsfarm report: --db: no store at '" << options.db_path << "'\n";
    return 2;
  }
  std::unique_ptr<store::ResultsStore> results;
  store::Status status = store::ResultsStore::Open(options.db_path, {}, &results);
  if (!status.ok()) {
    err << "gpsfarm report: " << options.db_path << ": " << status.ToString() << "\n";
    return 2;
  }
  std::vector<std::pair<std::string, std::string>> sweeps;
  status = results->SweepTexts(options.sweep, &sweeps);
  if (!status.ok()) {
    err << "gpsfarm report: " << status.ToString() << "\n";
    return 2;
  }
  if (sweeps.empty()) {
    err << "gpsfarm report: the store holds no sweep yet\n";
    return 2;
  }
  for (const auto& [name, text] : sweeps) {
    const std::string out = sweeps.size() == 1 ? options.out_dir : options.out_dir + "/" + name;
    const int rc = WriteOneSweep(*results, name, text, options, out, err);
    if (rc != 0) return rc;
  }
  return 0;
}

}  // namespace gps::app
