#include "gps/train/train.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <ostream>
#include <stdexcept>

#include "gps/base/statistics.h"
#include "gps/config/experiment.h"
#include "gps/config/sweep.h"
#include "gps/imitation/imitation.h"
#include "gps/results/iteration_result.h"

namespace gps::train {
namespace {

double Mean(const std::vector<double>& v) {
  double sum = 0;
  for (double x : v) sum += x;
  return v.empty() ? std::nan("") : sum / static_cast<double>(v.size());
}

}  // namespace

std::string IterationJson(const mdgps::IterationReport& report) {
  return results::IterationJson(results::ToIterationResult(report));
}

// The sampler column is as wide as its longest value, "demonstrator" (an imitation baseline).
std::string TableHeader() {
  char line[256];
  std::snprintf(line, sizeof line, "%4s %-12s %-6s %10s %21s %4s %10s %7s %9s %6s %7s", "iter",
                "sample", "anchor", "cost_med", "cost_68%", "unst", "pol_cost", "mult", "eta",
                "kl/eps", "sec");
  return line;
}

std::string TableRow(const mdgps::IterationReport& report) {
  const std::vector<double> costs = report.SampleCosts();
  std::vector<double> policy_costs, kl_ratio, etas, mults;
  for (const auto& c : report.conditions) {
    policy_costs.push_back(c.policy.cost);
    if (!report.trajectory_optimisation) continue;  // an imitation baseline: no C-step (NaN)
    kl_ratio.push_back(c.epsilon > 0 ? c.kl / c.epsilon : std::nan(""));
    etas.push_back(c.eta);
    mults.push_back(c.step_mult);
  }
  double seconds = 0;
  for (double s : report.seconds) seconds += s;
  char range[64];
  std::snprintf(range, sizeof range, "[%.3e,%.3e]", Quantile(costs, kBandLowerQuantile),
                Quantile(costs, kBandUpperQuantile));
  char line[256];
  std::snprintf(line, sizeof line, "%4d %-12s %-6s %10.4e %21s %4d %10.4e %7.3f %9.3e %6.3f %7.2f",
                report.iteration, mdgps::SamplerKindName(report.sampler),
                mdgps::AnchorKindName(report.anchor), Quantile(costs, 0.5), range,
                report.unstable_count, Quantile(policy_costs, 0.5), Mean(mults), Mean(etas),
                Mean(kl_ratio), seconds);
  return line;
}

Status RunTrain(const TrainOptions& options, std::ostream& out) {
  config::Sweep sweep;
  if (const Status s = config::LoadSweep(options.sweep_path, {}, &sweep, options.limits); !s.ok()) {
    return Status::InvalidArgument(s.message());
  }
  config::ExperimentConfig config;
  try {
    const config::SweepExperiment* experiment = sweep.FindExperiment(options.experiment);
    if (experiment == nullptr) {
      std::string message = "gpsfarm train: " + options.sweep_path + ": no experiment '" +
                            options.experiment + "' (experiments:";
      for (const auto& e : sweep.experiments) message += ' ' + e.name;
      return Status::InvalidArgument(message + ")");
    }
    config = experiment->config;
    config::ApplyOverrides(&config, options.sets);
    if (options.iterations > 0) config.set_iterations(options.iterations);
    // Maps (and checks) the options of the experiment's algorithm before anything is written.
    if (config.algorithm() == config::ExperimentConfig::MDGPS) {
      mdgps::FromConfig(config);
    } else {
      imitation::FromConfig(config);
    }
  } catch (const config::SweepError& e) {
    return Status::InvalidArgument(e.what());
  } catch (const std::invalid_argument& e) {
    return Status::InvalidArgument(std::string("gpsfarm train: ") + e.what());
  }

  std::ofstream jsonl;
  if (!options.jsonl_path.empty()) {
    jsonl.open(options.jsonl_path, std::ios::out | std::ios::trunc);
    if (!jsonl) {
      return Status::InvalidArgument("gpsfarm train: --jsonl: cannot write '" + options.jsonl_path +
                                     "'");
    }
  }

  if (!options.quiet) out << TableHeader() << std::endl;
  mdgps::RunStatus status;
  try {
    status =
        imitation::RunExperiment(config, options.seed, [&](const mdgps::IterationReport& report) {
          if (!options.quiet) out << TableRow(report) << std::endl;
          if (jsonl.is_open())
            jsonl << IterationJson(report) << std::endl;  // flushed: as it happens
          return mdgps::IterationAction::kContinue;
        });
  } catch (const std::invalid_argument& e) {
    return Status::InvalidArgument(std::string("gpsfarm train: ") + e.what());
  }
  if (!status.ok) {
    return Status::Error(Status::Code::kNumerical,
                         "gpsfarm train: numerical failure: " + status.ToString());
  }
  return Status::Ok();
}

}  // namespace gps::train
