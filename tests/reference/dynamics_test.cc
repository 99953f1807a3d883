// Dynamics fit with its GMM prior (thesis eqs. 5.1–5.2) held to the reference implementation:
// GMM inference, the per-step NIW fit and conditioning, the initial-state fit, and EM from the
// same initial hard assignment. Data: tests/data/reference/dynamics.json.

#include <gtest/gtest.h>

#include <cmath>
#include <string>
#include <vector>

#include "gps/base/random.h"
#include "gps/dynamics/dynamics_fit.h"
#include "gps/dynamics/gmm.h"
#include "gps/dynamics/gmm_prior.h"
#include "gps/testing/schema_defaults.h"
#include "reference_data.h"

namespace gps::reference {
namespace {

using dynamics::DynamicsFitOptions;
using dynamics::DynamicsFitter;
using dynamics::DynamicsPriorGmm;
using dynamics::Gmm;
using dynamics::GmmOptions;
using dynamics::GmmPriorOptions;
using dynamics::NiwPrior;

// Same arithmetic on identical inputs (Cholesky solves, sums in a different order): agreement to
// rounding, amplified by the conditioning of Σ_xu,xu (N = 5 points, so the prior carries most of
// the 17-dimensional block). Measured ≤ 1e-12; 1e-9 leaves room for other BLAS/compilers.
constexpr double kSameArithmetic = 1e-9;

struct Data {
  Json j = LoadReference("dynamics.json");
  int dX = j["dX"], dU = j["dU"], T = j["T"], N = j["N"];

  traj::TrajectorySamples Trajectories(int first, int count) const {
    traj::TrajectorySamples s;
    for (int n = first; n < first + count; ++n) {
      s.X.push_back(Mat(j["buffer_X"][n]));
      s.U.push_back(Mat(j["buffer_U"][n]));
    }
    return s;
  }
  traj::TrajectorySamples Buffer() const {
    return Trajectories(0, static_cast<int>(j["buffer_X"].size()));
  }
  traj::TrajectorySamples Current() const { return Trajectories(j["current_first"], N); }

  GmmPriorOptions PriorOptions() const {
    GmmPriorOptions o = gps::testing::DefaultGmmPrior();
    o.max_trajectories = static_cast<int>(j["buffer_X"].size());
    o.max_clusters = j["max_clusters"];
    o.min_samples_per_cluster = j["min_samples_per_cluster"];
    o.strength = 1.0;
    return o;
  }
};

void SetReferenceParameters(const Json& g, Gmm* gmm) {
  gmm->SetParameters(Vec(g["log_weights"]), Mat(g["means"]).transpose(), Mats(g["covariances"]),
                     g["num_points"]);
}

// [x_t; u_t; x_{t+1}] of the samples, one column per sample.
Eigen::MatrixXd Transitions(const traj::TrajectorySamples& s, int t) {
  const int dX = s.dX(), dU = s.dU();
  Eigen::MatrixXd points(2 * dX + dU, s.N());
  for (int n = 0; n < s.N(); ++n) {
    points.col(n) << s.X[n].row(t).transpose(), s.U[n].row(t).transpose(),
        s.X[n].row(t + 1).transpose();
  }
  return points;
}

TEST(ReferenceDynamicsTest, HarnessReproducesTheInitialAssignment) {
  // The harness gave the reference GMM the assignment gpsfarm's Gmm draws from this stream, so
  // that the EM runs below start from the same point.
  const Data d;
  RandomStream rng(d.j["gmm_seed"].get<std::uint64_t>());
  const int K = static_cast<int>(d.j["gmm"]["log_weights"].size());
  for (const Json& k : d.j["initial_assignment"]) {
    ASSERT_EQ(static_cast<int>(rng.UniformInt(static_cast<std::uint64_t>(K))), k.get<int>());
  }
}

TEST(ReferenceDynamicsTest, InferenceMatchesReference) {
  // Reference GMM.inference: responsibilities averaged over the step's points, mixture moments,
  // m = 1, n0 = (N_g − 2 − D)/N_g.
  const Data d;
  Gmm gmm(gps::testing::DefaultGmm(), RandomStream(1));
  SetReferenceParameters(d.j["gmm"], &gmm);
  const traj::TrajectorySamples current = d.Current();
  dynamics::GmmInferenceWorkspace ws;
  NiwPrior prior;
  for (int t = 0; t + 1 < d.T; ++t) {
    SCOPED_TRACE(t);
    const Json& ref = d.j["inference"][t];
    gmm.Inference(Transitions(current, t), &ws, &prior);
    const Eigen::VectorXd weights = Vec(ref["log_cluster_weights"]).array().exp();
    EXPECT_TRUE(MatricesNear(ws.weights, weights, kSameArithmetic));
    EXPECT_TRUE(MatricesNear(prior.mu0, Vec(ref["mu0"]), kSameArithmetic));
    if (ref.contains("Phi")) {
      EXPECT_TRUE(MatricesNear(prior.Phi, Mat(ref["Phi"]), kSameArithmetic));
    }
    EXPECT_DOUBLE_EQ(prior.m, ref["m"].get<double>());
    EXPECT_NEAR(prior.n0, ref["n0"].get<double>(), 1e-12);
    if (t == 0) {
      Report("inference weights t=0", ws.weights, weights);
      Report("inference Phi t=0", prior.Phi, Mat(ref["Phi"]));
    }
  }
}

// The per-step fit as DynamicsFitter::Fit runs it, with the reference's GMM parameters.
struct FitResult {
  traj::LinearGaussianDynamics dynamics;
  Gmm em_fit{gps::testing::DefaultGmm(), RandomStream(1)};
};

FitResult FitWithReferencePrior(const Data& d, double regularization) {
  DynamicsPriorGmm prior(d.dX, d.dU, d.PriorOptions(),
                         RandomStream(d.j["gmm_seed"].get<std::uint64_t>()));
  prior.Update(d.Buffer());  // fills the buffer (x_0 moments) and runs gpsfarm's own EM
  FitResult r;
  r.em_fit = prior.gmm();
  SetReferenceParameters(d.j["gmm"], &prior.mutable_gmm());
  DynamicsFitOptions options = gps::testing::DefaultDynamicsFit();
  options.regularization = regularization;
  options.initial_state_variance = d.j["initial_state_var"];
  // The reference's x0 covariance (Φ0 undivided by N + n0); gpsfarm's default is the NIW form.
  options.initial_state_form = dynamics::InitialStatePriorForm::kReference;
  DynamicsFitter fitter(d.T, d.dX, d.dU, options);
  r.dynamics = traj::LinearGaussianDynamics(d.T, d.dX, d.dU);
  const dynamics::FitSummary summary = fitter.Fit(d.Current(), &prior, &r.dynamics);
  EXPECT_EQ(summary.covariance_repairs, 0);
  return r;
}

TEST(ReferenceDynamicsTest, PerStepFitMatchesReference) {
  // Reference gauss_fit_joint_prior and its conditioning, at regularization 0 (the reference as
  // it is) and at gpsfarm's default 1e-6. There gpsfarm adds 1e-6·I to the xu block and the
  // reference 1e-6·11ᵀ (a deliberate difference: with N = 5 the block's smallest eigenvalues come
  // from the prior and are not far above 1e-6, so the two forms differ by 2 % in F_t and Σ_t), so
  // the 1e-6 record is the reference run with reg·I (tests/data/reference/README.md).
  const Data d;
  for (const double regularization : {0.0, 1e-6}) {
    SCOPED_TRACE(regularization);
    const std::string prefix = regularization == 0.0 ? "" : "reg1e6_eye_";
    const FitResult r = FitWithReferencePrior(d, regularization);
    const std::vector<Eigen::MatrixXd> F = Mats(d.j[prefix + "Fm"]),
                                       cov = Mats(d.j[prefix + "dyn_covar"]);
    const std::vector<Eigen::VectorXd> f = Vecs(d.j[prefix + "fv"]);
    for (int t = 0; t + 1 < d.T; ++t) {
      SCOPED_TRACE(t);
      EXPECT_TRUE(MatricesNear(r.dynamics.F[t], F[t], kSameArithmetic));
      EXPECT_TRUE(MatricesNear(r.dynamics.f[t], f[t], kSameArithmetic));
      EXPECT_TRUE(MatricesNear(r.dynamics.cov[t], cov[t], kSameArithmetic));
    }
    const std::string at = regularization == 0.0 ? " (reg 0)" : " (reg 1e-6 I)";
    ReportSteps("F_t" + at, r.dynamics.F, F);
    ReportSteps("dyn cov_t" + at, r.dynamics.cov, cov);
    std::vector<Eigen::MatrixXd> fa(r.dynamics.f.begin(), r.dynamics.f.end()),
        fe(f.begin(), f.end());
    ReportSteps("f_t" + at, fa, fe);
  }
}

TEST(ReferenceDynamicsTest, InitialStateMatchesReference) {
  // x0mu = mean, x0sigma = diag(max(var, 1e-6)) + Φ0 + outer term / (N + n0) (reference Algorithm._update_dynamics).
  const Data d;
  const FitResult r = FitWithReferencePrior(d, 0.0);
  EXPECT_TRUE(MatricesNear(r.dynamics.x0_mean, Vec(d.j["x0mu"]), kSameArithmetic));
  EXPECT_TRUE(MatricesNear(r.dynamics.x0_cov, Mat(d.j["x0sigma"]), kSameArithmetic));
  Report("x0 mean", r.dynamics.x0_mean, Vec(d.j["x0mu"]));
  Report("x0 cov", r.dynamics.x0_cov, Mat(d.j["x0sigma"]));
}

// Clusters of the two fits matched by nearest mean (EM may permute them).
std::vector<int> MatchClusters(const Eigen::MatrixXd& means, const Eigen::MatrixXd& reference) {
  std::vector<int> match(static_cast<std::size_t>(reference.cols()));
  for (Eigen::Index k = 0; k < reference.cols(); ++k) {
    (means.colwise() - reference.col(k)).colwise().squaredNorm().minCoeff(&match[k]);
  }
  return match;
}

double TotalLogLikelihood(const Gmm& gmm, const Eigen::MatrixXd& points) {
  dynamics::GmmInferenceWorkspace ws;
  Eigen::VectorXd log_density(points.cols());
  gmm.LogDensity(points, &ws, log_density);
  return log_density.sum();
}

TEST(ReferenceDynamicsTest, EmFromTheSameAssignment) {
  // Both EMs start from the same hard assignment of three well-separated blobs. They differ by
  // design (gmm.h): gpsfarm's M-step is penalised, its initial covariances are the clusters'
  // scatter/|cluster| (the reference's scatter/K), small clusters reboot smoothly, and the stopping
  // rules differ. Measured: the reference ends in a local optimum (masses 1/3, 0.17, 0.50: two
  // blobs shared by two clusters) — its 1/K-scaled start (here ~13× too wide) blurs the
  // assignment — while gpsfarm finds the three blobs. So (a) gpsfarm's fit explains the data
  // better, and (b) from gpsfarm's starting covariances the reference's own EM loop reaches the
  // same partition, whose parameters differ from gpsfarm's by exactly the penalty's M-step terms.
  const Data d;
  const Json& em = d.j["em"];
  const Eigen::MatrixXd points = Mat(em["points"]).transpose();
  const int K = em["K"];
  Gmm gmm(gps::testing::DefaultGmm(), RandomStream(em["seed"].get<std::uint64_t>()));
  const dynamics::EmSummary summary = gmm.Update(points, K);
  EXPECT_TRUE(summary.converged);

  Gmm reference(gps::testing::DefaultGmm(), RandomStream(1));
  SetReferenceParameters(em["gmm"], &reference);
  const double ll = TotalLogLikelihood(gmm, points);
  const double reference_ll = TotalLogLikelihood(reference, points);
  std::printf("[ measured ] EM log-likelihood: gpsfarm %.6f, reference %.6f\n", ll, reference_ll);
  EXPECT_GE(ll, reference_ll);

  const Json& same_start = em["gmm_cluster_scaled_init"];
  const Eigen::MatrixXd means = Mat(same_start["means"]).transpose();
  const std::vector<Eigen::MatrixXd> covariances = Mats(same_start["covariances"]);
  const Eigen::VectorXd weights = Vec(same_start["log_weights"]).array().exp();
  const std::vector<int> match = MatchClusters(gmm.means(), means);
  // gpsfarm's M-step at the reference's (crisp, N_k = |blob|) fixed point: with a = f·N/K,
  // m₀, C the data mean and biased covariance, Ψ = a·C + ε·(N/K)·I,
  //   μ_k = (N_k μ_ref + a m₀)/(N_k + a),
  //   Σ_k = (N_k (Σ_ref − 1e-6·I) + a (μ_k − m₀)(μ_k − m₀)ᵀ + Ψ)/(N_k + a).
  // The a·(C + (μ_k − m₀)(μ_k − m₀)ᵀ)/N_k term is 4–11 % of these tight blobs' Σ_k (C is
  // ~200× Σ_k), not the relative 1e-4 that gmm.h once claimed. Once it is accounted for the fits
  // agree to the EM stopping tolerance: measured 7e-6 relative; bound 1e-4.
  const GmmOptions options = gps::testing::DefaultGmm();
  const double N = static_cast<double>(points.cols());
  const double a = options.em_reboot_mass * N / K;
  const Eigen::VectorXd m0 = points.rowwise().mean();
  const Eigen::MatrixXd centred = points.colwise() - m0;
  const Eigen::MatrixXd C = centred * centred.transpose() / N;
  const Eigen::Index D = points.rows();
  constexpr double kStoppingTolerance = 1e-4;
  double mean_diff = 0.0, cov_diff = 0.0, raw_cov_diff = 0.0, weight_diff = 0.0;
  for (int k = 0; k < K; ++k) {
    SCOPED_TRACE(k);
    const int j = match[static_cast<std::size_t>(k)];
    const double Nk = weights(k) * N;
    const Eigen::VectorXd mu = (Nk * means.col(k) + a * m0) / (Nk + a);
    const Eigen::MatrixXd identity = Eigen::MatrixXd::Identity(D, D);
    const Eigen::MatrixXd sigma =
        (Nk * (covariances[k] - 1e-6 * identity) + a * (mu - m0) * (mu - m0).transpose() + a * C +
         options.em_jitter * (N / K) * identity) /
        (Nk + a);
    EXPECT_TRUE(MatricesNear(gmm.means().col(j), mu, kStoppingTolerance));
    EXPECT_TRUE(MatricesNear(gmm.covariances()[j], sigma, kStoppingTolerance));
    EXPECT_NEAR(std::exp(gmm.log_weights()(j)), weights(k), kStoppingTolerance);
    mean_diff = std::max(mean_diff, RelativeDifference(gmm.means().col(j), mu));
    cov_diff = std::max(cov_diff, RelativeDifference(gmm.covariances()[j], sigma));
    raw_cov_diff = std::max(raw_cov_diff, RelativeDifference(gmm.covariances()[j], covariances[k]));
    weight_diff = std::max(weight_diff, std::abs(std::exp(gmm.log_weights()(j)) - weights(k)));
  }
  std::printf(
      "[ measured ] EM covariances vs reference fixed point: rel %.3e raw, %.3e after "
      "the penalty terms\n",
      raw_cov_diff, cov_diff);
  std::printf(
      "[ measured ] EM fixed point: means rel %.3e, covariances rel %.3e, masses abs %.3e\n",
      mean_diff, cov_diff, weight_diff);
}

}  // namespace
}  // namespace gps::reference
