#include "gps/report/aggregate.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <stdexcept>

#include "gps/base/check.h"
#include "gps/base/random.h"

namespace gps::report {
namespace {

// Copies the non-NaN values into `scratch` and sorts them; returns how many NaN were dropped.
int SortedFinite(const std::vector<double>& values, std::vector<double>* scratch) {
  scratch->clear();
  int dropped = 0;
  for (double v : values) {
    if (std::isnan(v)) {
      ++dropped;
    } else {
      scratch->push_back(v);
    }
  }
  std::sort(scratch->begin(), scratch->end());
  return dropped;
}

Band BandOfSorted(const std::vector<double>& sorted, int dropped) {
  Band band;
  band.count = static_cast<int>(sorted.size());
  band.dropped = dropped;
  if (sorted.empty()) {
    band.median = band.lower = band.upper = std::nan("");
    return band;
  }
  band.median = QuantileOfSorted(sorted, 0.5);
  band.lower = QuantileOfSorted(sorted, kBandLowerQuantile);
  band.upper = QuantileOfSorted(sorted, kBandUpperQuantile);
  return band;
}

// Median (type 7) of the first n entries of `values`, reordering them; no allocation.
double MedianInPlace(std::vector<double>* values, int n) {
  GPS_DEMAND(n >= 1 && n <= static_cast<int>(values->size()));
  const auto begin = values->begin();
  const int mid = (n - 1) / 2;
  std::nth_element(begin, begin + mid, begin + n);
  const double low = (*values)[mid];
  if (n % 2 == 1) return low;
  // Even n: type 7 at p = 0.5 is the mean of the two middle order statistics; the upper one is the
  // smallest value above position mid.
  const double high = *std::min_element(begin + mid + 1, begin + n);
  return low == high ? low : low + 0.5 * (high - low);
}

void Require(bool condition, const std::string& message) {
  if (!condition) throw std::invalid_argument(message);
}

}  // namespace

Band ComputeBand(const std::vector<double>& values, std::vector<double>* scratch) {
  const int dropped = SortedFinite(values, scratch);
  return BandOfSorted(*scratch, dropped);
}

Band ComputeBand(const std::vector<double>& values) {
  std::vector<double> scratch;
  scratch.reserve(values.size());
  return ComputeBand(values, &scratch);
}

bool BootstrapOptions::IsValid(std::string* why) const {
  std::string reason;
  if (resamples < 1) {
    reason = "bootstrap resamples must be >= 1";
  } else if (!(confidence > 0.0 && confidence < 1.0)) {
    reason = "bootstrap confidence must lie in (0, 1)";
  }
  if (why != nullptr) *why = reason;
  return reason.empty();
}

SeedMedianInterval BootstrapSeedMedian(const std::vector<double>& seed_medians,
                                       const BootstrapOptions& options,
                                       const std::string& stream_name) {
  GPS_DEMAND(options.IsValid(nullptr));
  GPS_DEMAND(!seed_medians.empty());
  const int num_seeds = static_cast<int>(seed_medians.size());
  SeedMedianInterval out;
  out.seeds = num_seeds;
  std::vector<double> work(seed_medians);
  for (double v : work) GPS_DEMAND(!std::isnan(v));
  out.median = MedianInPlace(&work, num_seeds);

  RandomStream stream(options.seed, stream_name);
  std::vector<double> replicates(static_cast<std::size_t>(options.resamples));
  for (double& replicate : replicates) {
    for (int i = 0; i < num_seeds; ++i) {
      work[i] = seed_medians[stream.UniformInt(static_cast<std::uint64_t>(num_seeds))];
    }
    replicate = MedianInPlace(&work, num_seeds);
  }
  std::sort(replicates.begin(), replicates.end());
  out.lower = QuantileOfSorted(replicates, 0.5 * (1.0 - options.confidence));
  out.upper = QuantileOfSorted(replicates, 0.5 * (1.0 + options.confidence));
  return out;
}

ExperimentSummary AggregateExperiment(const ExperimentData& data, const AggregateOptions& options) {
  if (options.seed_median_bootstrap) {
    std::string why;
    Require(options.bootstrap.IsValid(&why), why);
  }
  Require(data.pretraining_rollouts >= 0, data.name + ": pretraining_rollouts must be >= 0");

  // iteration -> (seed index -> iteration data); std::map keeps iterations ascending.
  std::map<int, std::vector<const IterationData*>> by_iteration;
  for (const SeedRun& run : data.seeds) {
    std::map<int, bool> seen;
    for (const IterationData& it : run.iterations) {
      const std::string where = data.name + " seed " + std::to_string(run.seed) + " iteration " +
                                std::to_string(it.iteration);
      Require(it.iteration >= 1, where + ": iteration numbers start at 1");
      Require(!seen[it.iteration], where + ": iteration listed twice");
      seen[it.iteration] = true;
      Require(
          it.sample_unstable >= 0 && it.sample_unstable <= static_cast<int>(it.sample_cost.size()),
          where + ": sample_unstable outside [0, number of sample costs]");
      Require(
          it.policy_unstable >= 0 && it.policy_unstable <= static_cast<int>(it.policy_cost.size()),
          where + ": policy_unstable outside [0, number of policy costs]");
      Require(it.test_unstable >= -1 && it.test_unstable <= static_cast<int>(it.test_cost.size()),
              where + ": test_unstable outside [-1, number of test costs]");
      by_iteration[it.iteration].push_back(&it);
    }
  }

  ExperimentSummary summary;
  summary.name = data.name;
  std::vector<double> pooled, scratch, seed_medians;
  double env_samples = static_cast<double>(data.pretraining_rollouts);
  for (const auto& [iteration, runs] : by_iteration) {
    IterationSummary s;
    s.iteration = iteration;
    s.seeds = static_cast<int>(runs.size());

    // Sample costs pooled over all seeds' M·N trajectories (thesis figures' statistic).
    pooled.clear();
    double samples_sum = 0.0;
    for (const IterationData* it : runs) {
      pooled.insert(pooled.end(), it->sample_cost.begin(), it->sample_cost.end());
      s.samples += static_cast<int>(it->sample_cost.size());
      s.sample_unstable += it->sample_unstable;
      samples_sum += static_cast<double>(it->sample_cost.size());
    }
    s.sample_cost = ComputeBand(pooled, &scratch);
    s.sample_unstable_percent = s.samples > 0 ? 100.0 * s.sample_unstable / s.samples : 0.0;
    env_samples += samples_sum / static_cast<double>(runs.size());
    s.env_samples_per_run = env_samples;

    if (options.seed_median_bootstrap) {
      seed_medians.clear();
      for (const IterationData* it : runs) {
        const Band seed_band = ComputeBand(it->sample_cost, &scratch);
        if (seed_band.count > 0) seed_medians.push_back(seed_band.median);
      }
      if (!seed_medians.empty()) {
        s.seed_median =
            BootstrapSeedMedian(seed_medians, options.bootstrap,
                                "bootstrap/" + data.name + "/" + std::to_string(iteration));
      }
    }

    pooled.clear();
    for (const IterationData* it : runs) {
      pooled.insert(pooled.end(), it->policy_cost.begin(), it->policy_cost.end());
      s.policy_unstable += it->policy_unstable;
    }
    s.policy_evaluations = static_cast<int>(pooled.size());
    s.policy_cost = ComputeBand(pooled, &scratch);
    s.policy_unstable_percent =
        s.policy_evaluations > 0 ? 100.0 * s.policy_unstable / s.policy_evaluations : 0.0;

    pooled.clear();
    bool test_unstable_known = true;
    int test_unstable = 0;
    for (const IterationData* it : runs) {
      pooled.insert(pooled.end(), it->test_cost.begin(), it->test_cost.end());
      if (it->test_unstable < 0) {
        test_unstable_known = false;
      } else {
        test_unstable += it->test_unstable;
      }
    }
    s.test_evaluations = static_cast<int>(pooled.size());
    s.test_cost = ComputeBand(pooled, &scratch);
    if (test_unstable_known) {
      s.test_unstable = test_unstable;
      s.test_unstable_percent =
          s.test_evaluations > 0 ? 100.0 * test_unstable / s.test_evaluations : 0.0;
    }
    pooled.clear();
    for (const IterationData* it : runs) {
      if (!std::isnan(it->policy_variance_mean)) pooled.push_back(it->policy_variance_mean);
    }
    s.policy_variance = ComputeBand(pooled, &scratch);
    summary.iterations.push_back(s);
  }

  // Distance against time: per time step, the band over every pooled curve that long.
  std::vector<int> wanted = options.distance_iterations;
  std::sort(wanted.begin(), wanted.end());
  wanted.erase(std::unique(wanted.begin(), wanted.end()), wanted.end());
  for (int iteration : wanted) {
    const auto found = by_iteration.find(iteration);
    if (found == by_iteration.end()) continue;
    std::size_t longest = 0;
    for (const IterationData* it : found->second) {
      for (const auto& curve : it->sample_distance) longest = std::max(longest, curve.size());
    }
    if (longest == 0) continue;
    DistanceSummary d;
    d.iteration = iteration;
    d.per_step.reserve(longest);
    for (std::size_t t = 0; t < longest; ++t) {
      pooled.clear();
      for (const IterationData* it : found->second) {
        for (const auto& curve : it->sample_distance) {
          if (t < curve.size()) pooled.push_back(curve[t]);
        }
      }
      d.per_step.push_back(ComputeBand(pooled, &scratch));
    }
    summary.distances.push_back(std::move(d));
  }
  return summary;
}

std::optional<int> FirstIterationAtLevel(const ExperimentSummary& summary, double level) {
  for (const IterationSummary& s : summary.iterations) {
    if (s.sample_cost.count > 0 && s.sample_cost.median <= level) return s.iteration;
  }
  return std::nullopt;
}

const IterationSummary* FindIteration(const ExperimentSummary& summary, int iteration) {
  for (const IterationSummary& s : summary.iterations) {
    if (s.iteration == iteration) return &s;
  }
  return nullptr;
}

}  // namespace gps::report
