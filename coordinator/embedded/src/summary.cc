#include "summary.h"

#include <cmath>
#include <cstdio>
#include <map>
#include <memory>
#include <ostream>
#include <vector>

#include "gps/report/aggregate.h"
#include "gps/report_input/from_store.h"
#include "gps/store/reader.h"

namespace gps::embedded {
namespace {

std::string Number(double value) {
  if (std::isnan(value)) return "nan";
  char text[32];
  std::snprintf(text, sizeof text, "%.4g", value);
  return text;
}

std::string PaperCodes(const config::SweepExperiment& experiment) {
  std::string codes;
  for (const std::string& code : experiment.paper_codes) {
    if (!codes.empty()) codes += '/';
    codes += code;
  }
  return codes.empty() ? "-" : codes;
}

}  // namespace

Status WriteSummary(const std::string& db_path, const config::Sweep& sweep, std::ostream& out,
                    SummaryCounts* counts) {
  std::unique_ptr<store::StoreReader> results;
  Status status = store::StoreReader::Open(db_path, &results);
  std::vector<store::CompletedRun> runs;
  std::vector<store::JobDetail> jobs;
  if (status.ok()) status = results->CompletedRuns(sweep.name, "", /*with_distances=*/false, &runs);
  if (status.ok()) status = results->JobDetails(sweep.name, "", &jobs);
  if (!status.ok()) return Status::Error(status.code(), db_path + ": " + status.ToString());

  *counts = SummaryCounts{};
  std::map<std::string, int> total_by_experiment;
  for (const store::JobDetail& job : jobs) {
    ++counts->total;
    ++total_by_experiment[job.experiment];
    switch (job.state) {
      case store::JobState::kDone: ++counts->done; break;
      case store::JobState::kFailed: ++counts->failed; break;
      case store::JobState::kCancelled: ++counts->cancelled; break;
      default: ++counts->unfinished;
    }
  }
  std::map<std::string, report::ExperimentData> data;
  for (report::ExperimentData& experiment : report_input::FromStoreRuns(sweep, runs)) {
    if (!experiment.seeds.empty()) data.emplace(experiment.name, std::move(experiment));
  }

  char line[512];
  const char* header_format = "%-24s %-8s %9s %5s %11s  %-25s %9s %12s\n";
  std::snprintf(line, sizeof line, header_format, "experiment", "paper", "jobs done", "iter",
                "cost median", "[68.27 % band]", "unstable", "policy cost");
  out << line;
  for (const config::SweepExperiment& experiment : sweep.experiments) {
    const int total = total_by_experiment[experiment.name];
    const auto found = data.find(experiment.name);
    const int done = found == data.end() ? 0 : static_cast<int>(found->second.seeds.size());
    const std::string jobs_done = std::to_string(done) + "/" + std::to_string(total);
    const report::IterationSummary* final_iteration = nullptr;
    report::ExperimentSummary summary;
    if (found != data.end()) {
      summary = report::AggregateExperiment(found->second, {});
      if (!summary.iterations.empty()) final_iteration = &summary.iterations.back();
    }
    if (final_iteration == nullptr) {
      std::snprintf(line, sizeof line, header_format, experiment.name.c_str(),
                    PaperCodes(experiment).c_str(), jobs_done.c_str(), "-", "-", "", "-", "-");
      out << line;
      continue;
    }
    const report::Band& cost = final_iteration->sample_cost;
    char band[96];
    std::snprintf(band, sizeof band, "[%s, %s]", Number(cost.lower).c_str(),
                  Number(cost.upper).c_str());
    char unstable[32];
    std::snprintf(unstable, sizeof unstable, "%.1f %%", final_iteration->sample_unstable_percent);
    const std::string policy = final_iteration->policy_evaluations > 0
                                   ? Number(final_iteration->policy_cost.median)
                                   : std::string("-");
    std::snprintf(
        line, sizeof line, header_format, experiment.name.c_str(), PaperCodes(experiment).c_str(),
        jobs_done.c_str(), std::to_string(final_iteration->iteration).c_str(),
        cost.count > 0 ? Number(cost.median).c_str() : "nan", band, unstable, policy.c_str());
    out << line;
  }
  out << "(cost: pooled sample costs of all seeds at the final iteration; policy cost: median of "
         "the global policy on the training conditions)\n";
  for (const store::JobDetail& job : jobs) {
    if (job.state != store::JobState::kFailed && job.state != store::JobState::kCancelled) continue;
    out << (job.state == store::JobState::kFailed ? "FAILED    " : "CANCELLED ") << job.experiment
        << " seed " << job.seed << " (job " << job.job_id << ", " << job.attempts_used
        << " attempts): " << (job.error.empty() ? "no reason recorded" : job.error) << "\n";
  }
  return Status::Ok();
}

}  // namespace gps::embedded
