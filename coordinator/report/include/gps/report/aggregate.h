#pragma once

// The report's statistics, on plain data (no store, no files): the thesis's median and central
// 68.27 % band over pooled trajectories, unstable percentages, the median over seeds with a
// percentile-bootstrap interval, distance-against-time bands, and "first iteration at which the
// median reaches a cost level" with the environment samples spent until then.
//
// Quantiles: Hyndman & Fan type 7 (gps/base/statistics.h, the one definition); the band is the
// central 68.27 % interval [Q(kBandLowerQuantile), Q(kBandUpperQuantile)], the median Q(0.5).
//
// NaN values are dropped before any statistic (and counted); +inf sorts last and is kept.

#include <cmath>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "gps/base/statistics.h"

namespace gps::report {

using ::gps::kBandLowerQuantile;
using ::gps::kBandUpperQuantile;
using ::gps::QuantileOfSorted;

/// Median and central 68.27 % band of a set of values.
struct Band {
  double median = 0.0;
  double lower = 0.0;  ///< Q(kBandLowerQuantile)
  double upper = 0.0;  ///< Q(kBandUpperQuantile)
  int count = 0;       ///< values used (NaN excluded); 0 means the band is undefined (all NaN)
  int dropped = 0;     ///< NaN values excluded
};

/// The Band of `values`. `scratch` is reused storage (resized, not shrunk) so a caller looping over
/// iterations allocates only when a larger set arrives.
Band ComputeBand(const std::vector<double>& values, std::vector<double>* scratch);
/// Convenience overload with its own scratch.
Band ComputeBand(const std::vector<double>& values);

/// Settings of the percentile bootstrap of the median over seeds.
struct BootstrapOptions {
  int resamples = 2000;      ///< B, bootstrap replicates (>= 1)
  double confidence = 0.95;  ///< two-sided level: interval = [Q((1−c)/2), Q((1+c)/2)] of replicates
  std::uint64_t seed = 0;    ///< base seed; each (experiment, iteration) derives its own stream

  /// True if usable; otherwise `why` (if not null) says what is wrong.
  bool IsValid(std::string* why) const;
};

/// The median over seeds and its bootstrap interval.
struct SeedMedianInterval {
  double median = 0.0;  ///< median of the per-seed medians
  double lower = 0.0;   ///< percentile-bootstrap lower bound
  double upper = 0.0;   ///< percentile-bootstrap upper bound
  int seeds = 0;        ///< per-seed medians used
};

/// Percentile bootstrap (Efron & Tibshirani 1993, ch. 13) of the median of `seed_medians`: B times
/// draw S = seed_medians.size() values with replacement (RandomStream(options.seed, stream_name),
/// UniformInt), take their median (type 7, i.e. the mean of the middle two for even S), and return
/// the type-7 quantiles (1−c)/2 and (1+c)/2 of the B replicate medians. Same arguments → same bits.
/// REQUIRES: options.IsValid(), seed_medians non-empty and free of NaN.
SeedMedianInterval BootstrapSeedMedian(const std::vector<double>& seed_medians,
                                       const BootstrapOptions& options,
                                       const std::string& stream_name);

// ---- Per-experiment input ----------------------------------------------------------------------

/// One MD-GPS iteration of one seed (what the store keeps for the completing attempt), flattened
/// from farm.IterationResult under its names (gps/report_input/from_store.h, gps/farm/iteration.h).
struct IterationData {
  int iteration = 0;                ///< 1-based
  std::vector<double> sample_cost;  ///< M·N trajectory costs of the samples, condition-major
  int sample_unstable = 0;          ///< how many of those trajectories were unstable
  /// Target distance [m] of sampled trajectories against time step t = 0..T−1 (any subset of the
  /// M·N samples; curves may differ in length).
  std::vector<std::vector<double>> sample_distance;
  std::vector<double> policy_cost;  ///< global policy (noise-free), one per training condition
  int policy_unstable = 0;          ///< unstable ones among policy_cost
  std::vector<double> test_cost;    ///< global policy on the held-out conditions
  int test_unstable = -1;           ///< unstable ones among test_cost; −1 = not reported
  /// Mean of the global policy's action variance diag Σ_π after this iteration (thesis eq. 15);
  /// NaN = not reported (a store written before it was kept).
  double policy_variance_mean = std::nan("");
};

/// One seed's run (one completed job).
struct SeedRun {
  std::uint64_t seed = 0;
  std::vector<IterationData> iterations;  ///< any order; iteration numbers unique
};

/// Every seed of one experiment.
struct ExperimentData {
  std::string name;  ///< the sweep's experiment name
  /// Environment rollouts one run spends before iteration 1 (dynamics and global-policy
  /// pre-training, demonstration regression...), counted into the sample-efficiency columns.
  std::int64_t pretraining_rollouts = 0;
  std::vector<SeedRun> seeds;
};

// ---- Per-experiment output ---------------------------------------------------------------------

/// Statistics of one iteration, pooled over the seeds that reached it.
struct IterationSummary {
  int iteration = 0;
  int seeds = 0;     ///< seeds with data for this iteration
  Band sample_cost;  ///< over all M·N·seeds sample costs (the thesis's curves)
  int samples = 0;   ///< sample trajectories counted for the unstable percentage
  int sample_unstable = 0;
  double sample_unstable_percent = 0.0;           ///< 100 · sample_unstable / samples
  std::optional<SeedMedianInterval> seed_median;  ///< only when requested (bootstrap)
  Band policy_cost;  ///< global policy on the training conditions, all seeds pooled
  int policy_evaluations = 0;
  int policy_unstable = 0;
  double policy_unstable_percent = 0.0;  ///< 0 if policy_evaluations == 0
  Band test_cost;                        ///< global policy on held-out conditions, all seeds pooled
  int test_evaluations = 0;
  int test_unstable = -1;  ///< −1 when any seed did not report it
  double test_unstable_percent = 0.0;
  /// Mean diag Σ_π of the global policy: median and band over the seeds that report it (count 0:
  /// none does).
  Band policy_variance;
  /// Environment samples one run has used up to and including this iteration: pretraining_rollouts
  /// plus the sum over iterations <= this one of the mean (over seeds) number of sample costs.
  double env_samples_per_run = 0.0;
};

/// Target distance against time at one iteration: one band per time step over the pooled curves.
struct DistanceSummary {
  int iteration = 0;
  std::vector<Band> per_step;  ///< index t = time step; count = curves long enough for t
};

struct ExperimentSummary {
  std::string name;
  std::vector<IterationSummary> iterations;  ///< ascending iteration, every iteration with data
  std::vector<DistanceSummary> distances;    ///< the requested iterations that have curves
};

struct AggregateOptions {
  bool seed_median_bootstrap = false;  ///< also compute the bootstrap median over seeds
  BootstrapOptions bootstrap;
  /// Iterations (1-based) whose distance curves are summarised; missing ones are skipped.
  std::vector<int> distance_iterations;
};

/// All statistics of one experiment. The bootstrap stream of iteration k is named
/// "bootstrap/<experiment name>/<k>", so a summary does not depend on which other experiments or
/// iterations were aggregated. @throws std::invalid_argument on inconsistent data (an iteration
/// number twice in a seed, unstable counts outside [0, count], iteration < 1, bad options).
ExperimentSummary AggregateExperiment(const ExperimentData& data, const AggregateOptions& options);

/// The first iteration whose pooled median sample cost is <= `level`, or nullopt if none.
std::optional<int> FirstIterationAtLevel(const ExperimentSummary& summary, double level);
/// The summary of `iteration`, or nullptr.
const IterationSummary* FindIteration(const ExperimentSummary& summary, int iteration);

}  // namespace gps::report
