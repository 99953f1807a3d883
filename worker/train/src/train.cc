#include "gps/train/train.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <ostream>
#include <stdexcept>

#include "gps/config/experiment.h"
#include "gps/config/sweep.h"
#include "json_writer.h"

namespace gps::train {
namespace {

const char* ShortSampler(mdgps::SamplerKind kind) {
  return kind == mdgps::SamplerKind::kSubPolicy ? "sub" : "global";
}
const char* ShortAnchor(mdgps::AnchorKind kind) {
  return kind == mdgps::AnchorKind::kPreviousSubPolicy ? "sub" : "global";
}

// Linear-interpolated quantile of a copy (q in [0, 1]).
double Quantile(std::vector<double> values, double q) {
  if (values.empty()) return std::nan("");
  std::sort(values.begin(), values.end());
  const double position = q * static_cast<double>(values.size() - 1);
  const auto lo = static_cast<std::size_t>(std::floor(position));
  const auto hi = std::min(lo + 1, values.size() - 1);
  return values[lo] + (position - static_cast<double>(lo)) * (values[hi] - values[lo]);
}

template <typename Field>
std::vector<double> PerCondition(const mdgps::IterationReport& report, Field field) {
  std::vector<double> values;
  for (const auto& c : report.conditions) values.push_back(field(c));
  return values;
}

double Mean(const std::vector<double>& v) {
  double sum = 0;
  for (double x : v) sum += x;
  return v.empty() ? std::nan("") : sum / static_cast<double>(v.size());
}

}  // namespace

std::string IterationJson(const mdgps::IterationReport& report) {
  JsonWriter json;
  json.BeginObject();
  json.Key("iteration").Int(report.iteration);
  json.Key("sampler").String(ShortSampler(report.sampler));
  json.Key("anchor").String(ShortAnchor(report.anchor));
  json.Key("demonstration_cost").Bool(report.demonstration_cost);
  json.Key("sample_cost").Numbers(report.SampleCosts());
  json.Key("sample_unstable").Int(report.unstable_count);
  json.Key("sample_distance").BeginArray();
  for (const auto& c : report.conditions)
    for (Eigen::Index n = 0; n < c.sample_distances.rows(); ++n)
      json.Numbers(Eigen::VectorXd(c.sample_distances.row(n).transpose()));
  json.EndArray();

  int policy_unstable = 0;
  json.Key("policy_cost").BeginArray();
  for (const auto& c : report.conditions) {
    json.Number(c.policy.cost);
    policy_unstable += c.policy.unstable ? 1 : 0;
  }
  json.EndArray();
  json.Key("policy_unstable").Int(policy_unstable);
  json.Key("policy_distance").BeginArray();
  for (const auto& c : report.conditions) json.Numbers(c.policy.distance);
  json.EndArray();

  int test_unstable = 0;
  json.Key("test_cost").BeginArray();
  for (const auto& e : report.test) {
    json.Number(e.cost);
    test_unstable += e.unstable ? 1 : 0;
  }
  json.EndArray();
  json.Key("test_unstable").Int(test_unstable);
  json.Key("test_distance").BeginArray();
  for (const auto& e : report.test) json.Numbers(e.distance);
  json.EndArray();

  using C = mdgps::ConditionReport;
  json.Key("step_mult").Numbers(PerCondition(report, [](const C& c) { return c.step_mult; }));
  json.Key("epsilon").Numbers(PerCondition(report, [](const C& c) { return c.epsilon; }));
  json.Key("eta").Numbers(PerCondition(report, [](const C& c) { return c.eta; }));
  json.Key("kl").Numbers(PerCondition(report, [](const C& c) { return c.kl; }));
  json.Key("predicted_improvement")
      .Numbers(PerCondition(report, [](const C& c) { return c.predicted_improvement; }));
  json.Key("actual_improvement")
      .Numbers(PerCondition(report, [](const C& c) { return c.actual_improvement; }));
  json.Key("predicted_cost")
      .Numbers(PerCondition(report, [](const C& c) { return c.predicted_cost; }));
  json.Key("dual_converged").BeginArray();
  for (const auto& c : report.conditions) json.Bool(c.dual_converged);
  json.EndArray();
  json.Key("dual_iterations").BeginArray();
  for (const auto& c : report.conditions) json.Int(c.dual_iterations);
  json.EndArray();
  json.Key("pd_fixes").BeginArray();
  for (const auto& c : report.conditions) json.Int(c.pd_fixes);
  json.EndArray();
  json.Key("dynamics_repairs").BeginArray();
  for (const auto& c : report.conditions) json.Int(c.dynamics_repairs);
  json.EndArray();
  json.Key("c_step_status").BeginArray();
  for (const auto& c : report.conditions) json.String(c.c_step_status);
  json.EndArray();

  json.Key("s_step").Bool(report.s_step);
  json.Key("catch_up_s_step").Bool(report.catch_up_s_step);
  json.Key("policy_variance").BeginArray();
  for (Eigen::Index j = 0; j < report.policy_variance.size(); ++j) json.Number(report.policy_variance(j));
  json.EndArray();
  json.Key("s_step_loss_before").Number(report.s_step ? report.s_step_loss_before : std::nan(""));
  json.Key("s_step_loss_after").Number(report.s_step ? report.s_step_loss_after : std::nan(""));
  json.Key("seconds").BeginObject();
  for (int p = 0; p < mdgps::kNumPhases; ++p) {
    json.Key(mdgps::PhaseName(static_cast<mdgps::Phase>(p))).Number(report.seconds[p]);
  }
  json.EndObject();
  json.EndObject();
  return json.str();
}

std::string TableHeader() {
  char line[256];
  std::snprintf(line, sizeof line, "%4s %-6s %-6s %10s %21s %4s %10s %7s %9s %6s %7s", "iter",
                "sample", "anchor", "cost_med", "cost_68%", "unst", "pol_cost", "mult", "eta",
                "kl/eps", "sec");
  return line;
}

std::string TableRow(const mdgps::IterationReport& report) {
  const std::vector<double> costs = report.SampleCosts();
  std::vector<double> policy_costs, kl_ratio, etas, mults;
  for (const auto& c : report.conditions) {
    policy_costs.push_back(c.policy.cost);
    kl_ratio.push_back(c.epsilon > 0 ? c.kl / c.epsilon : std::nan(""));
    etas.push_back(c.eta);
    mults.push_back(c.step_mult);
  }
  double seconds = 0;
  for (double s : report.seconds) seconds += s;
  char range[64];
  std::snprintf(range, sizeof range, "[%.3e,%.3e]", Quantile(costs, 0.158655),
                Quantile(costs, 0.841345));
  char line[256];
  std::snprintf(line, sizeof line, "%4d %-6s %-6s %10.4e %21s %4d %10.4e %7.3f %9.3e %6.3f %7.2f",
                report.iteration, ShortSampler(report.sampler), ShortAnchor(report.anchor),
                Quantile(costs, 0.5), range, report.unstable_count, Quantile(policy_costs, 0.5),
                Mean(mults), Mean(etas), Mean(kl_ratio), seconds);
  return line;
}

int RunTrain(const TrainOptions& options, std::ostream& out, std::ostream& err) {
  config::Sweep sweep;
  if (const Status s = config::LoadSweep(options.sweep_path, {}, &sweep); !s.ok()) {
    err << s.message();
    if (s.message().empty() || s.message().back() != '\n') err << '\n';
    return kExitUsage;
  }
  mdgps::MdgpsOptions run_options;
  try {
    const config::SweepExperiment* experiment = sweep.FindExperiment(options.experiment);
    if (experiment == nullptr) {
      err << "gpsfarm train: " << options.sweep_path << ": no experiment '" << options.experiment
          << "' (experiments:";
      for (const auto& e : sweep.experiments) err << ' ' << e.name;
      err << ")\n";
      return kExitUsage;
    }
    config::ExperimentConfig config = experiment->config;
    config::ApplyOverrides(&config, options.sets);
    run_options = mdgps::FromConfig(config);
    if (options.iterations > 0) run_options.iterations = options.iterations;
  } catch (const config::SweepError& e) {
    err << e.what();
    if (std::string(e.what()).back() != '\n') err << '\n';
    return kExitUsage;
  } catch (const std::invalid_argument& e) {
    err << "gpsfarm train: " << e.what() << '\n';
    return kExitUsage;
  }

  std::ofstream jsonl;
  if (!options.jsonl_path.empty()) {
    jsonl.open(options.jsonl_path, std::ios::out | std::ios::trunc);
    if (!jsonl) {
      err << "gpsfarm train: --jsonl: cannot write '" << options.jsonl_path << "'\n";
      return kExitUsage;
    }
  }

  std::unique_ptr<mdgps::MdgpsRun> run;
  try {
    run = std::make_unique<mdgps::MdgpsRun>(run_options, options.seed);
  } catch (const std::invalid_argument& e) {
    err << "gpsfarm train: " << e.what() << '\n';
    return kExitUsage;
  }
  if (!options.quiet) out << TableHeader() << std::endl;
  const mdgps::RunStatus status = run->Run([&](const mdgps::IterationReport& report) {
    if (!options.quiet) out << TableRow(report) << std::endl;
    if (jsonl.is_open()) jsonl << IterationJson(report) << std::endl;  // flushed: as it happens
    return mdgps::IterationAction::kContinue;
  });
  if (!status.ok) {
    err << "gpsfarm train: numerical failure: " << status.ToString() << '\n';
    return kExitNumerical;
  }
  return kExitOk;
}

}  // namespace gps::train
