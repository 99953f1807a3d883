// Policy linearisation (thesis section 5.2 step 3) held to the reference's PolicyPriorGMM.fit:
// pol_K, pol_k and pol_S including the added network covariance, on the reference's GMM
// parameters. Data: tests/data/reference/policy_fit.json.

#include <gtest/gtest.h>

#include <vector>

#include "gps/base/random.h"
#include "gps/dynamics/policy_fit.h"
#include "reference_data.h"

namespace gps::reference {
namespace {

using dynamics::PolicyFitOptions;
using dynamics::PolicyFitter;
using dynamics::PolicyPriorGmm;

struct PolicyFitRun {
  Json j = LoadReference("policy_fit.json");
  int dX = j["dX"], dU = j["dU"], T = j["T"], N = j["N"];
  traj::LinearGaussianPolicy fit;

  explicit PolicyFitRun(double state_regularization) {
    traj::TrajectorySamples samples;
    for (int n = 0; n < N; ++n) {
      samples.X.push_back(Mat(j["X"][n]));
      samples.U.push_back(Mat(j["pol_mu"][n]));  // the network's mean at the sampled states
    }
    dynamics::GmmPriorOptions options;
    options.max_clusters = j["max_clusters"];
    options.min_samples_per_cluster = j["min_samples_per_cluster"];
    PolicyPriorGmm prior(dX, dU, options, dynamics::PolicySampleMode::kReplace,
                         RandomStream(j["gmm_seed"].get<std::uint64_t>()));
    // Buffer update with the recorded network outputs (looked up by trajectory), then the
    // reference's GMM parameters in place of gpsfarm's own EM fit.
    prior.Update(samples.X, [&](const Eigen::Ref<const Eigen::MatrixXd>& states,
                                Eigen::Ref<Eigen::MatrixXd> means) {
      for (int n = 0; n < N; ++n) {
        if (samples.X[n] == states) means = samples.U[n];
      }
    });
    const Json& g = j["gmm"];
    prior.mutable_gmm().SetParameters(Vec(g["log_weights"]), Mat(g["means"]).transpose(),
                                      Mats(g["covariances"]), g["num_points"]);
    PolicyFitOptions fit_options;
    fit_options.state_regularization = state_regularization;
    PolicyFitter fitter(T, dX, dU, fit_options);
    fit = traj::LinearGaussianPolicy(T, dX, dU);
    const Eigen::MatrixXd network_cov = Vec(j["network_var"]).asDiagonal();
    EXPECT_EQ(fitter.Fit(samples, network_cov, &prior, &fit).covariance_repairs, 0);
  }
};

// Same arithmetic on identical inputs; Σ_xx of 13 states from N = 5 points is carried by the
// prior, which amplifies rounding a little. Measured ≤ 5e-13 at t ≥ 1.
constexpr double kSameArithmetic = 1e-9;

TEST(ReferencePolicyFitTest, LinearisationMatchesReference) {
  // gpsfarm's state_regularization·I at every t is set to 0; the reference adds 1e-8 to every
  // entry of Σ_xx (1e-8·11ᵀ) at t = 0 only, which no gpsfarm option reproduces, so t = 0 gets
  // its own bound below.
  const PolicyFitRun run(0.0);
  const std::vector<Eigen::MatrixXd> K = Mats(run.j["pol_K"]), S = Mats(run.j["pol_S"]);
  const std::vector<Eigen::VectorXd> k = Vecs(run.j["pol_k"]);
  // t = 0: a rank-one 1e-8 term on a Σ_xx whose smallest eigenvalue is ~1e-5 here (x_0 spread
  // 0.05 plus the prior): measured 6e-4 relative in K̄_0, 4e-6 in S̄_0; bound 1e-2.
  constexpr double kRankOneRegularisation = 1e-2;
  for (int t = 0; t < run.T; ++t) {
    SCOPED_TRACE(t);
    const double tolerance = t == 0 ? kRankOneRegularisation : kSameArithmetic;
    EXPECT_TRUE(MatricesNear(run.fit.K[t], K[t], tolerance));
    EXPECT_TRUE(MatricesNear(run.fit.k[t], k[t], tolerance));
    EXPECT_TRUE(MatricesNear(run.fit.cov[t], S[t], tolerance));
  }
  Report("pol_K t=0 (ref 1e-8 11^T)", run.fit.K[0], K[0]);
  Report("pol_S t=0 (ref 1e-8 11^T)", run.fit.cov[0], S[0]);
  std::vector<Eigen::MatrixXd> fK(run.fit.K.begin() + 1, run.fit.K.end()),
      rK(K.begin() + 1, K.end());
  std::vector<Eigen::MatrixXd> fS(run.fit.cov.begin() + 1, run.fit.cov.end()),
      rS(S.begin() + 1, S.end());
  std::vector<Eigen::MatrixXd> fk(run.fit.k.begin() + 1, run.fit.k.end()),
      rk(k.begin() + 1, k.end());
  ReportSteps("pol_K t>=1", fK, rK);
  ReportSteps("pol_k t>=1", fk, rk);
  ReportSteps("pol_S t>=1", fS, rS);
}

}  // namespace
}  // namespace gps::reference
