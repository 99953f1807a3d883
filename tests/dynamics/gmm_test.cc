#include "gps/dynamics/gmm.h"

#include <cmath>
#include <iostream>
#include <limits>
#include <memory>
#include <numbers>
#include <vector>

#include <gtest/gtest.h>
#include <Eigen/Cholesky>

#include "gps/base/random.h"
#include "gps/testing/numdiff.h"
#include "gps/testing/schema_defaults.h"
#include "test_systems.h"

namespace gps::dynamics {
namespace {

using testing::IsSpd;

constexpr double kInf = std::numeric_limits<double>::infinity();

// Points (D × Σ counts) from Gaussians with the given means (columns) and isotropic std.
Eigen::MatrixXd SampleMixture(const Eigen::MatrixXd& means, const std::vector<int>& counts,
                              double stddev, RandomStream* rng) {
  int total = 0;
  for (int c : counts) total += c;
  Eigen::MatrixXd points(means.rows(), total);
  int col = 0;
  for (int j = 0; j < static_cast<int>(counts.size()); ++j) {
    for (int i = 0; i < counts[j]; ++i, ++col) {
      Eigen::VectorXd z(means.rows());
      rng->FillNormal(z);
      points.col(col) = means.col(j) + stddev * z;
    }
  }
  return points;
}

// log Σ_k π_k N(y | μ_k, Σ_k) written out independently of the class (dense determinant/inverse
// are fine in a test).
double NaiveLogDensity(const Gmm& gmm, const Eigen::VectorXd& y) {
  const int D = gmm.dim();
  double total = 0.0;
  for (int k = 0; k < gmm.num_clusters(); ++k) {
    const Eigen::MatrixXd& S = gmm.covariances()[k];
    const Eigen::VectorXd d = y - gmm.means().col(k);
    const double quad = d.dot(S.inverse() * d);
    total += std::exp(gmm.log_weights()(k)) * std::exp(-0.5 * quad) /
             std::sqrt(std::pow(2.0 * std::numbers::pi, D) * S.determinant());
  }
  return std::log(total);
}

void ExpectFiniteSpdModel(const Gmm& gmm) {
  ASSERT_TRUE(gmm.means().allFinite());
  for (int k = 0; k < gmm.num_clusters(); ++k) {
    EXPECT_TRUE(IsSpd(gmm.covariances()[k])) << "cluster " << k;
    EXPECT_FALSE(std::isnan(gmm.log_weights()(k))) << "cluster " << k;
  }
  EXPECT_NEAR(gmm.log_weights().array().exp().sum(), 1.0, 1e-12);
}

// The objective may only go down by round-off: |ΔJ| ≤ 1e-10 |J|.
void ExpectNonDecreasing(const std::vector<double>& J) {
  ASSERT_GE(J.size(), 2u);
  for (size_t i = 1; i < J.size(); ++i) {
    EXPECT_GE(J[i], J[i - 1] - 1e-10 * std::abs(J[i - 1])) << "iteration " << i;
  }
}

TEST(LogSumExpTest, KnownValuesAndInfinities) {
  Eigen::VectorXd v(3);
  v << std::log(1.0), std::log(2.0), std::log(3.0);
  EXPECT_NEAR(LogSumExp(v), std::log(6.0), 1e-15);
  v << 1000.0, 1000.0, -kInf;  // no overflow, −∞ entries ignored
  EXPECT_NEAR(LogSumExp(v), 1000.0 + std::log(2.0), 1e-12);
  v.setConstant(-kInf);  // all −∞ gives −∞, not NaN
  EXPECT_EQ(LogSumExp(v), -kInf);
  EXPECT_EQ(LogSumExp(Eigen::VectorXd(0)), -kInf);
}

TEST(GmmTest, OptionsValidation) {
  GmmOptions options = gps::testing::DefaultGmm();
  std::string why;
  EXPECT_TRUE(options.IsValid(&why));
  options.em_reboot_mass = 0.0;
  EXPECT_FALSE(options.IsValid(&why));
  EXPECT_FALSE(why.empty());
  EXPECT_THROW(Gmm(options, RandomStream(1, "gmm")), std::invalid_argument);
}

// Three well-separated components in R^3 (6σ apart), 300 points each. Each fitted mean is a
// sample mean of ≈ 300 points of std 1 per coordinate: standard error 1/√300 = 0.058, so 0.3 is
// a 5σ bound; the weights are 300/900 up to the soft assignment of a few boundary points.
TEST(GmmTest, RecoversKnownThreeComponentMixture) {
  Eigen::MatrixXd true_means(3, 3);
  true_means << 0.0, 6.0, 0.0, 0.0, 0.0, 6.0, 0.0, 0.0, 6.0;
  for (std::uint64_t seed : {1u, 2u, 3u}) {
    RandomStream data_rng(seed, "mixture data");
    const Eigen::MatrixXd points = SampleMixture(true_means, {300, 300, 300}, 1.0, &data_rng);
    Gmm gmm(gps::testing::DefaultGmm(), RandomStream(seed, "gmm"));
    const EmSummary summary = gmm.Update(points, 3);
    EXPECT_TRUE(summary.reinitialised);
    ExpectNonDecreasing(summary.objective);
    ExpectFiniteSpdModel(gmm);
    std::vector<bool> used(3, false);
    for (int j = 0; j < 3; ++j) {
      int best = -1;
      double best_distance = kInf;
      for (int k = 0; k < 3; ++k) {
        const double d = (gmm.means().col(k) - true_means.col(j)).norm();
        if (d < best_distance) best_distance = d, best = k;
      }
      EXPECT_LT(best_distance, 0.3) << "seed " << seed << " component " << j;
      EXPECT_FALSE(used[best]) << "two components matched one cluster";
      used[best] = true;
      EXPECT_NEAR(std::exp(gmm.log_weights()(best)), 1.0 / 3.0, 0.02);
      // Unit covariance: entry std ≈ √(2/300) = 0.08; 0.4 is 5σ.
      EXPECT_TRUE(gps::testing::MatricesNear(gmm.covariances()[best],
                                             Eigen::MatrixXd::Identity(3, 3), 0.4));
    }
  }
}

// The objective is non-decreasing for several data sets and seeds, including a badly
// over-clustered one (K = 40 on 400 points in R^30: clusters shrink, some die and reboot).
TEST(GmmTest, EmObjectiveNeverDecreases) {
  struct Case {
    int D, N, K;
  };
  for (const Case& c : {Case{2, 200, 4}, Case{5, 300, 8}, Case{30, 400, 40}, Case{13, 60, 12}}) {
    for (std::uint64_t seed : {11u, 12u, 13u}) {
      RandomStream rng(seed, "monotone data");
      // A few anisotropic blobs so that EM has real work to do.
      Eigen::MatrixXd means = 3.0 * testing::NormalMatrix(&rng, c.D, 5);
      const Eigen::MatrixXd base = SampleMixture(means, std::vector<int>(5, c.N / 5), 1.0, &rng);
      const Eigen::MatrixXd stretch =
          Eigen::MatrixXd::Identity(c.D, c.D) + 0.5 * testing::NormalMatrix(&rng, c.D, c.D);
      const Eigen::MatrixXd points = stretch * base;
      GmmOptions options = gps::testing::DefaultGmm();
      options.em_tolerance = 0.0;  // run all iterations to expose any decrease
      options.em_max_iterations = 60;
      Gmm gmm(options, RandomStream(seed, "gmm"));
      const EmSummary summary = gmm.Update(points, c.K);
      SCOPED_TRACE(::testing::Message() << "D " << c.D << " K " << c.K << " seed " << seed);
      // Either all 60 iterations ran or EM reached a fixed point (few points per cluster in high
      // dimension: hard responsibilities that no longer change).
      EXPECT_EQ(summary.objective.size(), static_cast<size_t>(summary.iterations) + 1);
      if (summary.iterations < 60) {
        EXPECT_LE(summary.objective.back() - summary.objective[summary.iterations - 1], 0.0);
      }
      ExpectNonDecreasing(summary.objective);
      EXPECT_GE(summary.objective.back(), summary.objective.front());
      EXPECT_EQ(summary.cholesky_repairs, 0);
      ExpectFiniteSpdModel(gmm);
    }
  }
}

// The reported log-likelihood equals Σ_n log p(y_n) computed independently.
TEST(GmmTest, LogLikelihoodMatchesIndependentDensity) {
  RandomStream rng(5, "ll data");
  Eigen::MatrixXd means(2, 2);
  means << 0.0, 4.0, 0.0, 1.0;
  const Eigen::MatrixXd points = SampleMixture(means, {40, 60}, 0.7, &rng);
  Gmm gmm(gps::testing::DefaultGmm(), RandomStream(5, "gmm"));
  const EmSummary summary = gmm.Update(points, 2);
  double naive = 0.0;
  for (Eigen::Index n = 0; n < points.cols(); ++n) naive += NaiveLogDensity(gmm, points.col(n));
  EXPECT_NEAR(summary.log_likelihood, naive, 1e-9 * std::abs(naive));
  GmmInferenceWorkspace ws;
  Eigen::VectorXd log_density(points.cols());
  gmm.LogDensity(points, &ws, log_density);
  EXPECT_NEAR(log_density.sum(), naive, 1e-9 * std::abs(naive));
  // The penalty is tiny (prior mass 1e-4 of a cluster): J and LL agree to a small fraction.
  EXPECT_NEAR(summary.objective.back(), summary.log_likelihood, 1e-2 * std::abs(naive));
}

// Warm start: same K and data → no re-initialisation, EM continues from where it stopped (its
// start objective is the previous final one); a different K re-initialises.
TEST(GmmTest, WarmStartContinuesFromPreviousParameters) {
  RandomStream rng(7, "warm data");
  Eigen::MatrixXd means(2, 3);
  means << 0.0, 5.0, 0.0, 0.0, 0.0, 5.0;
  const Eigen::MatrixXd points = SampleMixture(means, {100, 100, 100}, 1.0, &rng);
  GmmOptions options = gps::testing::DefaultGmm();
  options.em_max_iterations = 3;  // stop early so that the second call has work left
  options.em_tolerance = 0.0;
  Gmm gmm(options, RandomStream(7, "gmm"));
  const EmSummary first = gmm.Update(points, 3);
  const Eigen::MatrixXd means_after_first = gmm.means();
  const EmSummary second = gmm.Update(points, 3);
  EXPECT_TRUE(first.reinitialised);
  EXPECT_FALSE(second.reinitialised);
  EXPECT_NEAR(second.objective.front(), first.objective.back(),
              1e-12 * std::abs(first.objective.back()));
  ExpectNonDecreasing(second.objective);
  EXPECT_GT(second.objective.back(), first.objective.back());
  EXPECT_FALSE(gps::testing::MatricesNear(gmm.means(), means_after_first, 0.0));

  GmmOptions no_warm = options;
  no_warm.warm_start = false;
  Gmm cold(no_warm, RandomStream(7, "gmm"));
  cold.Update(points, 3);
  EXPECT_TRUE(cold.Update(points, 3).reinitialised);
  EXPECT_TRUE(gmm.Update(points, 4).reinitialised);
  EXPECT_EQ(gmm.num_clusters(), 4);
}

// Empty clusters at initialisation (12 points, K = 10 random labels), a lone outlier, identical
// points: no NaN anywhere, every covariance SPD, and a cluster without points sits at the data
// mean (the reference's reboot target).
TEST(GmmTest, EmptyAndSmallClustersRebootWithoutNan) {
  RandomStream rng(9, "small data");
  Eigen::MatrixXd points = testing::NormalMatrix(&rng, 3, 12);
  points.col(11) << 100.0, -100.0, 50.0;  // lone outlier
  for (std::uint64_t seed = 1; seed <= 5; ++seed) {
    Gmm gmm(gps::testing::DefaultGmm(), RandomStream(seed, "gmm"));
    const EmSummary summary = gmm.Update(points, 10);
    ExpectNonDecreasing(summary.objective);
    ExpectFiniteSpdModel(gmm);
    GmmInferenceWorkspace ws;
    NiwPrior prior;
    gmm.Inference(points, &ws, &prior);
    EXPECT_TRUE(prior.mu0.allFinite() && prior.Phi.allFinite());
    EXPECT_TRUE(IsSpd(prior.Phi));
  }
  // All points identical: zero scatter, covariances are the jitter alone.
  const Eigen::MatrixXd same = Eigen::MatrixXd::Constant(4, 30, 2.5);
  Gmm gmm(gps::testing::DefaultGmm(), RandomStream(3, "gmm"));
  gmm.Update(same, 3);
  ExpectFiniteSpdModel(gmm);
  for (int k = 0; k < 3; ++k) {
    EXPECT_TRUE(gps::testing::MatricesNear(gmm.means().col(k), same.col(0), 1e-12));
  }
}

TEST(GmmTest, DeadClusterConvergesToDataMoments) {
  // One tight blob fitted with K = 2: a cluster either shares the blob or loses its points and is
  // pulled to the data moments (the reboot target); either way its mean is at the blob.
  RandomStream rng(4, "blob");
  const Eigen::MatrixXd points = 0.01 * testing::NormalMatrix(&rng, 2, 50);
  Gmm gmm(gps::testing::DefaultGmm(), RandomStream(4, "gmm"));
  gmm.Update(points, 2);
  ExpectFiniteSpdModel(gmm);
  const Eigen::VectorXd data_mean = points.rowwise().mean();
  for (int k = 0; k < 2; ++k) {
    // Either a live cluster on the blob or a rebooted one at the data mean: both near data_mean.
    EXPECT_LT((gmm.means().col(k) - data_mean).norm(), 0.02);
  }
}

TEST(GmmTest, SameSeedSameBits) {
  RandomStream rng(21, "bits");
  const Eigen::MatrixXd points = testing::NormalMatrix(&rng, 6, 200);
  Gmm a(gps::testing::DefaultGmm(), RandomStream(99, "gmm"));
  Gmm b(gps::testing::DefaultGmm(), RandomStream(99, "gmm"));
  a.Update(points, 5);
  b.Update(points, 5);
  EXPECT_TRUE((a.means().array() == b.means().array()).all());
  for (int k = 0; k < 5; ++k) {
    EXPECT_TRUE((a.covariances()[k].array() == b.covariances()[k].array()).all());
  }
  Gmm c(gps::testing::DefaultGmm(), RandomStream(100, "gmm"));
  c.Update(points, 5);
  EXPECT_FALSE((a.means().array() == c.means().array()).all());
}

// Every compute level this CPU runs: the same bits twice, the baseline's fit up to round-off,
// and not the baseline's bits (the level reaches the kernels). D = 30 exercises the E-step's
// pruning (prefix solves) as well as the full solves.
TEST(GmmTest, EachComputeLevelRepeatsItsBitsAndAgreesWithTheBaseline) {
  RandomStream rng(23, "levels");
  const int D = 30, N = 600, K = 6;
  const Eigen::MatrixXd means = 3.0 * testing::NormalMatrix(&rng, D, K);
  const Eigen::MatrixXd points = SampleMixture(means, std::vector<int>(K, N / K), 1.0, &rng);
  auto fit = [&](ComputeLevel level) {
    GmmOptions options = gps::testing::DefaultGmm();
    options.compute_level = level;
    auto gmm = std::make_unique<Gmm>(options, RandomStream(7, "gmm"));
    gmm->Update(points, K);
    return gmm;
  };
  const auto baseline = fit(ComputeLevel::kBaseline);
  for (const ComputeLevel level : {ComputeLevel::kX86_64_v3, ComputeLevel::kX86_64_v4}) {
    if (const Status runs = CheckComputeLevel(level); !runs.ok()) {
      std::cout << "[ SKIPPED  ] " << ComputeLevelName(level) << ": " << runs.message() << "\n";
      continue;
    }
    SCOPED_TRACE(ComputeLevelName(level));
    const auto a = fit(level), b = fit(level);
    bool same_as_baseline = (a->means().array() == baseline->means().array()).all();
    EXPECT_TRUE((a->means().array() == b->means().array()).all());
    for (int k = 0; k < K; ++k) {
      EXPECT_TRUE((a->covariances()[k].array() == b->covariances()[k].array()).all());
      same_as_baseline = same_as_baseline &&
                         (a->covariances()[k].array() == baseline->covariances()[k].array()).all();
      EXPECT_LT((a->covariances()[k] - baseline->covariances()[k]).norm(),
                1e-9 * baseline->covariances()[k].norm());
    }
    EXPECT_LT((a->means() - baseline->means()).norm(), 1e-9 * baseline->means().norm());
    EXPECT_FALSE(same_as_baseline);
  }
}

// Inference: cluster weights averaged over the query points, then the mixture moments.
TEST(GmmTest, InferenceMatchesIndependentMixtureMoments) {
  RandomStream rng(31, "inference");
  Eigen::MatrixXd means(2, 2);
  means << 0.0, 8.0, 0.0, 0.0;
  const Eigen::MatrixXd points = SampleMixture(means, {150, 150}, 1.0, &rng);
  Gmm gmm(gps::testing::DefaultGmm(), RandomStream(31, "gmm"));
  gmm.Update(points, 2);
  GmmInferenceWorkspace ws;
  NiwPrior prior;

  // Query set: three points near component 0 and one near component 1 → weights ≈ (3/4, 1/4).
  Eigen::MatrixXd query(2, 4);
  query << 0.1, -0.2, 0.3, 8.1, 0.0, 0.2, -0.1, 0.0;
  gmm.Inference(query, &ws, &prior);
  Eigen::VectorXd w = Eigen::VectorXd::Zero(2);
  for (int m = 0; m < 4; ++m) {
    Eigen::VectorXd r(2);
    for (int k = 0; k < 2; ++k) {
      const Eigen::MatrixXd& S = gmm.covariances()[k];
      const Eigen::VectorXd d = query.col(m) - gmm.means().col(k);
      r(k) = std::exp(gmm.log_weights()(k) - 0.5 * d.dot(S.inverse() * d)) /
             std::sqrt(S.determinant());
    }
    w += r / r.sum() / 4.0;
  }
  EXPECT_NEAR(std::max(w(0), w(1)), 0.75, 1e-6);
  Eigen::VectorXd mu0 = gmm.means() * w;
  Eigen::MatrixXd Phi = Eigen::MatrixXd::Zero(2, 2);
  for (int k = 0; k < 2; ++k) {
    const Eigen::VectorXd d = gmm.means().col(k) - mu0;
    Phi += w(k) * (gmm.covariances()[k] + d * d.transpose());
  }
  EXPECT_TRUE(gps::testing::MatricesNear(prior.mu0, mu0, 1e-10));
  EXPECT_TRUE(gps::testing::MatricesNear(prior.Phi, Phi, 1e-10));
  EXPECT_TRUE(IsSpd(prior.Phi));
  EXPECT_EQ(prior.m, 1.0);
  EXPECT_NEAR(prior.n0, (300.0 - 2.0 - 2.0) / 300.0, 1e-15);
}

}  // namespace
}  // namespace gps::dynamics

namespace gps::dynamics {
namespace {

// Dense textbook EM for the penalised objective documented in gmm.h, with every responsibility
// kept (nothing pruned or zeroed), started from given parameters as a warm-started Gmm::Update
// is: E-step, then `iterations` × (M-step, E-step). Returns the final parameters and J.
struct ReferenceGmm {
  Eigen::MatrixXd mu;
  std::vector<Eigen::MatrixXd> sigma;
  Eigen::VectorXd pi;
  double objective = 0.0;
};

ReferenceGmm DenseReferenceEm(const Eigen::MatrixXd& Y, ReferenceGmm g, int iterations,
                              const GmmOptions& options) {
  const int D = static_cast<int>(Y.rows()), N = static_cast<int>(Y.cols());
  const int K = static_cast<int>(g.mu.cols());
  const double mean_size = static_cast<double>(N) / K;
  const double a = options.em_reboot_mass * mean_size;
  const Eigen::VectorXd m0 = Y.rowwise().mean();
  const Eigen::MatrixXd centered = Y.colwise() - m0;
  const Eigen::MatrixXd Psi = a * centered * centered.transpose() / N +
                              options.em_jitter * mean_size * Eigen::MatrixXd::Identity(D, D);
  Eigen::MatrixXd R(N, K);
  auto e_step = [&] {  // fills R, returns J
    Eigen::MatrixXd logp(N, K);
    double penalty = 0.0;
    for (int k = 0; k < K; ++k) {
      const Eigen::MatrixXd inv = g.sigma[k].inverse();
      const double log_det = std::log(g.sigma[k].determinant());
      for (int n = 0; n < N; ++n) {
        const Eigen::VectorXd d = Y.col(n) - g.mu.col(k);
        logp(n, k) = std::log(g.pi(k)) -
                     0.5 * (D * std::log(2.0 * std::numbers::pi) + log_det + d.dot(inv * d));
      }
      const Eigen::VectorXd dm = g.mu.col(k) - m0;
      penalty += -0.5 * a * log_det - 0.5 * (Psi * inv).trace() - 0.5 * a * dm.dot(inv * dm);
    }
    double ll = 0.0;
    for (int n = 0; n < N; ++n) {
      const double lse = LogSumExp(logp.row(n).transpose());
      ll += lse;
      R.row(n) = (logp.row(n).array() - lse).exp();
    }
    return ll + penalty;
  };
  g.objective = e_step();
  for (int it = 0; it < iterations; ++it) {
    for (int k = 0; k < K; ++k) {
      const double Nk = R.col(k).sum();
      g.mu.col(k) = (Y * R.col(k) + a * m0) / (Nk + a);
      Eigen::MatrixXd S = Psi;
      for (int n = 0; n < N; ++n) {
        const Eigen::VectorXd d = Y.col(n) - g.mu.col(k);
        S += R(n, k) * d * d.transpose();
      }
      const Eigen::VectorXd dm = g.mu.col(k) - m0;
      g.sigma[k] = (S + a * dm * dm.transpose()) / (Nk + a);
      g.pi(k) = Nk / N;
    }
    g.objective = e_step();
  }
  return g;
}

// The fast EM (pruned E-step for D ≥ 12, negligible responsibilities zeroed, column-blocked
// solves) computes what the dense formulas compute, up to round-off. A GMM fitted to one data set
// is warm-started on a second; the dense reference runs as many EM iterations from the same
// parameters. Transitions [x_t; u_t; x_{t+1}] of a random linear system (D = 30, as the dynamics
// prior sees them): the bound prunes most pairs. Overlapping blobs in R^6: every pair evaluated.
TEST(GmmTest, MatchesDenseReferenceEm) {
  RandomStream rng(41, "reference data");
  const testing::LinearSystem sys = testing::MakeSystem(13, 4, 0.01, &rng);
  auto transitions = [&](int trajectories, int T) {
    const traj::TrajectorySamples s = testing::Simulate(sys, trajectories, T, &rng);
    Eigen::MatrixXd points(30, trajectories * (T - 1));
    for (int i = 0; i < trajectories; ++i) {
      for (int t = 0; t + 1 < T; ++t) {
        points.col(i * (T - 1) + t) << s.X[i].row(t).transpose(), s.U[i].row(t).transpose(),
            s.X[i].row(t + 1).transpose();
      }
    }
    return points;
  };
  const Eigen::MatrixXd blob_means = 2.5 * testing::NormalMatrix(&rng, 6, 4);
  struct Case {
    Eigen::MatrixXd first, second;
    int K;
  };
  const std::vector<Case> cases = {{transitions(8, 40), transitions(8, 40), 15},
                                   {SampleMixture(blob_means, {50, 50, 50, 50}, 1.0, &rng),
                                    SampleMixture(blob_means, {50, 50, 50, 50}, 1.0, &rng), 4}};
  for (const Case& c : cases) {
    const int D = static_cast<int>(c.first.rows());
    SCOPED_TRACE(::testing::Message() << "D " << D);
    GmmOptions options = gps::testing::DefaultGmm();
    Gmm gmm(options, RandomStream(42, "gmm"));
    gmm.Update(c.first, c.K);
    ReferenceGmm start{gmm.means(), gmm.covariances(), gmm.log_weights().array().exp(), 0.0};
    const EmSummary summary = gmm.Update(c.second, c.K);
    ASSERT_FALSE(summary.reinitialised);
    ASSERT_GE(summary.iterations, 2);
    const ReferenceGmm ref = DenseReferenceEm(c.second, start, summary.iterations, options);
    if (D >= 12) {
      EXPECT_LT(summary.evaluated_fraction, 0.5);
    } else {
      EXPECT_EQ(summary.evaluated_fraction, 1.0);
    }
    EXPECT_NEAR(summary.objective.back(), ref.objective, 1e-9 * std::abs(ref.objective));
    EXPECT_TRUE(gps::testing::MatricesNear(gmm.means(), ref.mu, 1e-9 * ref.mu.norm()));
    for (int k = 0; k < c.K; ++k) {
      EXPECT_TRUE(gps::testing::MatricesNear(gmm.covariances()[k], ref.sigma[k],
                                             1e-9 * ref.sigma[k].norm()))
          << "cluster " << k;
      EXPECT_NEAR(std::exp(gmm.log_weights()(k)), ref.pi(k), 1e-12) << "cluster " << k;
    }
  }
}

}  // namespace
}  // namespace gps::dynamics
