#include "gps/report/aggregate.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <stdexcept>
#include <vector>

#include "gps/base/random.h"

namespace gps::report {
namespace {

// Type-7 quantile written independently of the library: the linear interpolant through the points
// (k / (n-1), x_(k)), found by scanning for the segment that contains p.
double ReferenceQuantile(std::vector<double> values, double p) {
  std::sort(values.begin(), values.end());
  const int n = static_cast<int>(values.size());
  if (n == 1) return values[0];
  for (int k = 0; k + 1 < n; ++k) {
    const double p0 = static_cast<double>(k) / (n - 1);
    const double p1 = static_cast<double>(k + 1) / (n - 1);
    if (p >= p0 && p <= p1) {
      return values[k] + (p - p0) / (p1 - p0) * (values[k + 1] - values[k]);
    }
  }
  return values[n - 1];
}

TEST(QuantileTest, HandComputedSmallCases) {
  // n = 4: h = 3p.
  const std::vector<double> four = {1.0, 2.0, 3.0, 4.0};
  EXPECT_DOUBLE_EQ(QuantileOfSorted(four, 0.5), 2.5);
  EXPECT_DOUBLE_EQ(QuantileOfSorted(four, kBandLowerQuantile), 1.0 + 3 * 0.158655);  // 1.475965
  EXPECT_DOUBLE_EQ(QuantileOfSorted(four, kBandUpperQuantile), 3.0 + (3 * 0.841345 - 2));
  EXPECT_DOUBLE_EQ(QuantileOfSorted(four, 0.0), 1.0);
  EXPECT_DOUBLE_EQ(QuantileOfSorted(four, 1.0), 4.0);
  // n = 1: every quantile is the value.
  EXPECT_DOUBLE_EQ(QuantileOfSorted({7.0}, kBandLowerQuantile), 7.0);
  // n = 5: the median is the middle value; h = 4 · 0.158655 = 0.63462 → 10 + 0.63462 · 10.
  const std::vector<double> five = {10, 20, 30, 40, 50};
  EXPECT_DOUBLE_EQ(QuantileOfSorted(five, 0.5), 30.0);
  EXPECT_NEAR(QuantileOfSorted(five, kBandLowerQuantile), 16.3462, 1e-12);
  EXPECT_NEAR(QuantileOfSorted(five, kBandUpperQuantile), 43.6538, 1e-12);
  // Ties with +inf do not produce NaN.
  const std::vector<double> inf = {1.0, INFINITY, INFINITY};
  EXPECT_EQ(QuantileOfSorted(inf, 0.9), INFINITY);
  EXPECT_DOUBLE_EQ(QuantileOfSorted(inf, 0.0), 1.0);
}

TEST(BandTest, UnsortedInputWithNanIsDroppedAndCounted) {
  const Band band = ComputeBand({4.0, std::nan(""), 1.0, 3.0, 2.0});
  EXPECT_EQ(band.count, 4);
  EXPECT_EQ(band.dropped, 1);
  EXPECT_DOUBLE_EQ(band.median, 2.5);
  EXPECT_DOUBLE_EQ(band.lower, 1.475965);
  EXPECT_DOUBLE_EQ(band.upper, 3.524035);
  const Band none = ComputeBand({std::nan(""), std::nan("")});
  EXPECT_EQ(none.count, 0);
  EXPECT_EQ(none.dropped, 2);
  EXPECT_TRUE(std::isnan(none.median));
}

TEST(BandTest, MatchesSortBasedReferenceOnRandomData) {
  RandomStream stream(11, "band-reference");
  std::vector<double> scratch;
  for (int trial = 0; trial < 300; ++trial) {
    const int n = 1 + static_cast<int>(stream.UniformInt(60));
    std::vector<double> values(n);
    for (double& v : values) v = std::exp(2.0 * stream.Normal());  // log-normal, like costs
    // Some ties, as identical costs happen.
    if (n > 3) values[1] = values[2];
    const Band band = ComputeBand(values, &scratch);
    ASSERT_EQ(band.count, n);
    EXPECT_NEAR(band.median, ReferenceQuantile(values, 0.5), 1e-12 * band.median) << "n=" << n;
    EXPECT_NEAR(band.lower, ReferenceQuantile(values, kBandLowerQuantile), 1e-12 * band.median);
    EXPECT_NEAR(band.upper, ReferenceQuantile(values, kBandUpperQuantile), 1e-12 * band.median);
    EXPECT_LE(band.lower, band.median);
    EXPECT_LE(band.median, band.upper);
    // Order-statistic property of the median: at least half the values on each side.
    const auto below =
        std::count_if(values.begin(), values.end(), [&](double v) { return v <= band.median; });
    const auto above =
        std::count_if(values.begin(), values.end(), [&](double v) { return v >= band.median; });
    EXPECT_GE(2 * below, n);
    EXPECT_GE(2 * above, n);
  }
}

TEST(BandTest, CentralIntervalOfLargeNormalSampleIsPlusMinusOneSigma) {
  // 200000 standard normals: Q(0.158655) ≈ −1, Q(0.841345) ≈ +1. The quantile's standard error is
  // sqrt(p(1−p)/n)/φ(1) ≈ 0.0034; tolerance 0.015 (> 4 SE).
  RandomStream stream(3, "normal-band");
  std::vector<double> values(200000);
  for (double& v : values) v = stream.Normal();
  const Band band = ComputeBand(values);
  EXPECT_NEAR(band.lower, -1.0, 0.015);
  EXPECT_NEAR(band.upper, 1.0, 0.015);
  EXPECT_NEAR(band.median, 0.0, 0.01);
}

IterationData Iteration(int iteration, std::vector<double> costs, int unstable) {
  IterationData it;
  it.iteration = iteration;
  it.sample_cost = std::move(costs);
  it.sample_unstable = unstable;
  return it;
}

TEST(AggregateTest, PoolsAllSeedsTrajectoriesHandComputed) {
  // Two seeds, M·N = 4 samples each; iteration 1 of seed 0 is listed after iteration 2 (any order).
  ExperimentData data;
  data.name = "X";
  data.pretraining_rollouts = 60;
  SeedRun a{0, {Iteration(2, {5, 6, 7, 8}, 0), Iteration(1, {1, 2, 3, 4}, 1)}};
  SeedRun b{1, {Iteration(1, {5, 6, 7, 8}, 3), Iteration(2, {1, 1, 1, 1}, 0)}};
  a.iterations[1].policy_cost = {10, 20};
  b.iterations[0].policy_cost = {30, 40};
  a.iterations[1].policy_unstable = 1;
  a.iterations[1].test_cost = {1, 2, 3};
  a.iterations[1].test_unstable = 0;  // seed b does not report it
  data.seeds = {a, b};
  const ExperimentSummary s = AggregateExperiment(data, {});
  ASSERT_EQ(s.iterations.size(), 2u);
  const IterationSummary& first = s.iterations[0];
  EXPECT_EQ(first.iteration, 1);
  EXPECT_EQ(first.seeds, 2);
  EXPECT_EQ(first.samples, 8);
  // Pooled {1..8}: h = 7p. Median 4.5; lower 1 + 7·0.158655 = 2.110585; upper 1 + 7·0.841345.
  EXPECT_DOUBLE_EQ(first.sample_cost.median, 4.5);
  EXPECT_DOUBLE_EQ(first.sample_cost.lower, 2.110585);
  EXPECT_DOUBLE_EQ(first.sample_cost.upper, 6.889415);
  EXPECT_EQ(first.sample_unstable, 4);
  EXPECT_DOUBLE_EQ(first.sample_unstable_percent, 50.0);
  // Policy {10, 20, 30, 40}: median 25, 1 of 4 unstable.
  EXPECT_EQ(first.policy_evaluations, 4);
  EXPECT_DOUBLE_EQ(first.policy_cost.median, 25.0);
  EXPECT_DOUBLE_EQ(first.policy_unstable_percent, 25.0);
  EXPECT_EQ(first.test_evaluations, 3);
  EXPECT_DOUBLE_EQ(first.test_cost.median, 2.0);
  EXPECT_EQ(first.test_unstable, -1);  // one seed did not report it
  EXPECT_DOUBLE_EQ(first.env_samples_per_run, 64.0);
  EXPECT_FALSE(first.seed_median.has_value());

  const IterationSummary& second = s.iterations[1];
  // Pooled {1,1,1,1,5,6,7,8}: median (1+5)/2 = 3; lower at h = 1.110585 → 1; upper at h = 5.889415.
  EXPECT_DOUBLE_EQ(second.sample_cost.median, 3.0);
  EXPECT_DOUBLE_EQ(second.sample_cost.lower, 1.0);
  EXPECT_DOUBLE_EQ(second.sample_cost.upper, 6.0 + 0.889415);
  EXPECT_DOUBLE_EQ(second.sample_unstable_percent, 0.0);
  EXPECT_EQ(second.policy_evaluations, 0);
  EXPECT_EQ(second.policy_cost.count, 0);
  EXPECT_DOUBLE_EQ(second.env_samples_per_run, 68.0);

  EXPECT_EQ(FirstIterationAtLevel(s, 4.5), std::optional<int>(1));
  EXPECT_EQ(FirstIterationAtLevel(s, 4.0), std::optional<int>(2));
  EXPECT_EQ(FirstIterationAtLevel(s, 2.9), std::nullopt);
  ASSERT_NE(FindIteration(s, 2), nullptr);
  EXPECT_EQ(FindIteration(s, 3), nullptr);
}

TEST(AggregateTest, PooledBandEqualsDirectComputationOnRandomRuns) {
  RandomStream stream(5, "aggregate-random");
  ExperimentData data;
  data.name = "R";
  const int seeds = 5, iterations = 6, samples = 20;
  for (int k = 0; k < seeds; ++k) {
    SeedRun run;
    run.seed = static_cast<std::uint64_t>(k);
    for (int i = 1; i <= iterations; ++i) {
      std::vector<double> costs(samples);
      for (double& c : costs) c = std::exp(stream.Normal() - 0.3 * i);
      run.iterations.push_back(
          Iteration(i, costs, static_cast<int>(stream.UniformInt(samples + 1))));
    }
    data.seeds.push_back(run);
  }
  const ExperimentSummary s = AggregateExperiment(data, {});
  ASSERT_EQ(s.iterations.size(), static_cast<std::size_t>(iterations));
  for (int i = 1; i <= iterations; ++i) {
    std::vector<double> pooled;
    int unstable = 0;
    for (const SeedRun& run : data.seeds) {
      const IterationData& it = run.iterations[i - 1];
      pooled.insert(pooled.end(), it.sample_cost.begin(), it.sample_cost.end());
      unstable += it.sample_unstable;
    }
    const IterationSummary& got = s.iterations[i - 1];
    EXPECT_EQ(got.samples, seeds * samples);
    EXPECT_DOUBLE_EQ(got.sample_cost.median, ReferenceQuantile(pooled, 0.5));
    EXPECT_DOUBLE_EQ(got.sample_cost.lower, ReferenceQuantile(pooled, 0.158655));
    EXPECT_DOUBLE_EQ(got.sample_cost.upper, ReferenceQuantile(pooled, 0.841345));
    EXPECT_DOUBLE_EQ(got.sample_unstable_percent, 100.0 * unstable / (seeds * samples));
    EXPECT_DOUBLE_EQ(got.env_samples_per_run, static_cast<double>(i * samples));
  }
}

TEST(AggregateTest, DistanceBandsPerTimeStepOverCurvesOfAnyLength) {
  ExperimentData data;
  data.name = "D";
  IterationData it1 = Iteration(1, {1, 2}, 0);
  it1.sample_distance = {{4.0, 2.0, 1.0}, {6.0, 3.0}};
  IterationData it1b = Iteration(1, {1, 2}, 0);
  it1b.sample_distance = {{5.0, 4.0, 3.0}};
  IterationData it2 = Iteration(2, {1, 2}, 0);
  it2.sample_distance = {{9.0}};
  data.seeds = {{0, {it1, it2}}, {1, {it1b}}};
  AggregateOptions options;
  options.distance_iterations = {2, 1, 1, 7};  // unsorted, repeated, and one without data
  const ExperimentSummary s = AggregateExperiment(data, options);
  ASSERT_EQ(s.distances.size(), 2u);
  const DistanceSummary& d = s.distances[0];
  EXPECT_EQ(d.iteration, 1);
  ASSERT_EQ(d.per_step.size(), 3u);
  EXPECT_EQ(d.per_step[0].count, 3);
  EXPECT_DOUBLE_EQ(d.per_step[0].median, 5.0);  // {4, 5, 6}
  EXPECT_DOUBLE_EQ(d.per_step[0].lower, 4.0 + 2 * 0.158655);
  EXPECT_DOUBLE_EQ(d.per_step[1].median, 3.0);  // {2, 3, 4}
  EXPECT_EQ(d.per_step[2].count, 2);            // only two curves are that long
  EXPECT_DOUBLE_EQ(d.per_step[2].median, 2.0);  // {1, 3}
  EXPECT_EQ(s.distances[1].iteration, 2);
  EXPECT_DOUBLE_EQ(s.distances[1].per_step[0].median, 9.0);
}

TEST(AggregateTest, RejectsInconsistentData) {
  ExperimentData data;
  data.name = "bad";
  data.seeds = {{0, {Iteration(1, {1, 2}, 0), Iteration(1, {1, 2}, 0)}}};
  EXPECT_THROW(AggregateExperiment(data, {}), std::invalid_argument);
  data.seeds = {{0, {Iteration(1, {1, 2}, 3)}}};
  EXPECT_THROW(AggregateExperiment(data, {}), std::invalid_argument);
  data.seeds = {{0, {Iteration(0, {1, 2}, 0)}}};
  EXPECT_THROW(AggregateExperiment(data, {}), std::invalid_argument);
  data.seeds = {{0, {Iteration(1, {1, 2}, 0)}}};
  AggregateOptions options;
  options.seed_median_bootstrap = true;
  options.bootstrap.resamples = 0;
  EXPECT_THROW(AggregateExperiment(data, options), std::invalid_argument);
}

TEST(BootstrapTest, SeedMedianIsMedianOfPerSeedMedians) {
  ExperimentData data;
  data.name = "S";
  // Per-seed medians 2, 10, 4 → median 4 (the pooled median of all nine costs is 5).
  data.seeds = {{0, {Iteration(1, {1, 2, 3}, 0)}},
                {1, {Iteration(1, {9, 10, 11}, 0)}},
                {2, {Iteration(1, {4, 5, 4}, 0)}}};
  AggregateOptions options;
  options.seed_median_bootstrap = true;
  const ExperimentSummary s = AggregateExperiment(data, options);
  ASSERT_TRUE(s.iterations[0].seed_median.has_value());
  const SeedMedianInterval& m = *s.iterations[0].seed_median;
  EXPECT_EQ(m.seeds, 3);
  EXPECT_DOUBLE_EQ(m.median, 4.0);
  EXPECT_DOUBLE_EQ(s.iterations[0].sample_cost.median, 4.0);
  // Replicate medians are medians of three values drawn from {2, 4, 10}: the interval lies within
  // the range, and with 2000 replicates it spans both extremes (P(replicate = 2) = 7/27).
  EXPECT_DOUBLE_EQ(m.lower, 2.0);
  EXPECT_DOUBLE_EQ(m.upper, 10.0);
  // Even number of seeds: the median is the mean of the middle two.
  const SeedMedianInterval even = BootstrapSeedMedian({1.0, 3.0, 8.0, 2.0}, {}, "even");
  EXPECT_DOUBLE_EQ(even.median, 2.5);
  const SeedMedianInterval single = BootstrapSeedMedian({7.0}, {}, "one");
  EXPECT_DOUBLE_EQ(single.lower, 7.0);
  EXPECT_DOUBLE_EQ(single.upper, 7.0);
}

TEST(BootstrapTest, DeterministicPerSeedAndStream) {
  RandomStream stream(1, "values");
  std::vector<double> values(9);
  for (double& v : values) v = stream.Normal();
  BootstrapOptions options;
  options.resamples = 500;
  options.confidence = 0.6827;
  const SeedMedianInterval a = BootstrapSeedMedian(values, options, "bootstrap/X/1");
  const SeedMedianInterval b = BootstrapSeedMedian(values, options, "bootstrap/X/1");
  EXPECT_EQ(std::memcmp(&a.lower, &b.lower, sizeof(double)), 0);
  EXPECT_EQ(std::memcmp(&a.upper, &b.upper, sizeof(double)), 0);
  // Another seed or stream draws other resamples; over a few streams some bound must move.
  bool differs = false;
  for (int k = 1; k <= 5 && !differs; ++k) {
    BootstrapOptions other = options;
    other.seed = static_cast<std::uint64_t>(k);
    const SeedMedianInterval c = BootstrapSeedMedian(values, other, "bootstrap/X/1");
    const SeedMedianInterval d =
        BootstrapSeedMedian(values, options, "bootstrap/X/" + std::to_string(k + 1));
    differs = c.lower != a.lower || c.upper != a.upper || d.lower != a.lower || d.upper != a.upper;
  }
  EXPECT_TRUE(differs);
}

// Coverage of the population median by the percentile interval, Monte Carlo over `replications`
// synthetic experiments, each with `seeds` log-normal seed medians (population median 1).
double Coverage(int seeds, int replications, double confidence, int resamples) {
  RandomStream data_stream(2024, "coverage-data");
  BootstrapOptions options;
  options.resamples = resamples;
  options.confidence = confidence;
  std::vector<double> values(seeds);
  int covered = 0;
  for (int r = 0; r < replications; ++r) {
    for (double& v : values) v = std::exp(data_stream.Normal());
    options.seed = static_cast<std::uint64_t>(r);
    const SeedMedianInterval m = BootstrapSeedMedian(values, options, "coverage");
    if (m.lower <= 1.0 && 1.0 <= m.upper) ++covered;
  }
  return static_cast<double>(covered) / replications;
}

TEST(BootstrapTest, FiveSeedsCoverAtTheExactRateOfTheMinMaxInterval) {
  // With S = 5 and c = 0.95 the replicate median equals the sample minimum with probability
  // P(Bin(5, 1/5) >= 3) = 0.0579 > 0.025, so the interval is [min, max] of the five seed medians,
  // which covers the population median with probability 1 − 2·0.5^5 = 0.9375.
  // 2000 replications: standard error sqrt(0.9375·0.0625/2000) = 0.0054; tolerance 0.02.
  const double coverage = Coverage(5, 2000, 0.95, 1000);
  std::printf("coverage S=5 c=0.95: %.4f\n", coverage);
  EXPECT_NEAR(coverage, 0.9375, 0.02);
}

TEST(BootstrapTest, TwentyFiveSeedsCoverRoughlyAtTheNominalRate) {
  // Percentile intervals of a median are known to be close to nominal but not exact for small S;
  // 800 replications of B = 500: standard error ≈ 0.008 at 0.95 and ≈ 0.016 at 0.6827. Tolerances
  // 0.035 and 0.06 allow ≈ 2 SE of Monte-Carlo noise plus the method's small-sample bias.
  const double coverage95 = Coverage(25, 800, 0.95, 500);
  const double coverage68 = Coverage(25, 800, 0.6827, 500);
  std::printf("coverage S=25: c=0.95 %.4f, c=0.6827 %.4f\n", coverage95, coverage68);
  EXPECT_NEAR(coverage95, 0.95, 0.035);
  EXPECT_NEAR(coverage68, 0.6827, 0.06);
}

}  // namespace
}  // namespace gps::report
