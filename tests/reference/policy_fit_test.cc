// Policy linearisation (thesis section 5.2 step 3) held to the reference's PolicyPriorGMM.fit:
// pol_K, pol_k and pol_S including the added network covariance, on the reference's GMM
// parameters. Data: tests/data/reference/policy_fit.json.

#include <gtest/gtest.h>

#include <string>
#include <vector>

#include "gps/base/random.h"
#include "gps/dynamics/policy_fit.h"
#include "gps/testing/schema_defaults.h"
#include "reference_data.h"

namespace gps::reference {
namespace {

using dynamics::PolicyFitOptions;
using dynamics::PolicyFitter;
using dynamics::PolicyPriorGmm;

struct PolicyFitRun {
  Json j = LoadReference("policy_fit.json");
  int dX = j["dX"], dU = j["dU"], T = j["T"], N = j["N"];
  PolicyFitOptions fit_options = gps::testing::DefaultPolicyFit();
  traj::LinearGaussianPolicy fit;

  explicit PolicyFitRun(double state_regularization) {
    traj::TrajectorySamples samples;
    for (int n = 0; n < N; ++n) {
      samples.X.push_back(Mat(j["X"][n]));
      samples.U.push_back(Mat(j["pol_mu"][n]));  // the network's mean at the sampled states
    }
    dynamics::GmmPriorOptions options = gps::testing::DefaultGmmPrior();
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

// The fit's K̄_t, k̄_t, S̄_t against the reference record `prefix`pol_{K,k,S} at the steps in
// [first, last).
void ExpectFitMatches(const PolicyFitRun& run, const std::string& prefix, int first, int last,
                      const std::string& label) {
  const std::vector<Eigen::MatrixXd> K = Mats(run.j[prefix + "pol_K"]),
                                     S = Mats(run.j[prefix + "pol_S"]);
  const std::vector<Eigen::VectorXd> k = Vecs(run.j[prefix + "pol_k"]);
  for (int t = first; t < last; ++t) {
    SCOPED_TRACE(t);
    EXPECT_TRUE(MatricesNear(run.fit.K[t], K[t], kSameArithmetic));
    EXPECT_TRUE(MatricesNear(run.fit.k[t], k[t], kSameArithmetic));
    EXPECT_TRUE(MatricesNear(run.fit.cov[t], S[t], kSameArithmetic));
  }
  std::vector<Eigen::MatrixXd> fK(run.fit.K.begin() + first, run.fit.K.begin() + last),
      rK(K.begin() + first, K.begin() + last);
  std::vector<Eigen::MatrixXd> fS(run.fit.cov.begin() + first, run.fit.cov.begin() + last),
      rS(S.begin() + first, S.begin() + last);
  std::vector<Eigen::MatrixXd> fk(run.fit.k.begin() + first, run.fit.k.begin() + last),
      rk(k.begin() + first, k.begin() + last);
  ReportSteps("pol_K " + label, fK, rK);
  ReportSteps("pol_k " + label, fk, rk);
  ReportSteps("pol_S " + label, fS, rS);
}

TEST(ReferencePolicyFitTest, LinearisationMatchesReference) {
  // The reference adds 1e-8 to every entry of Σ_xx (1e-8·11ᵀ) at t = 0 only; gpsfarm adds
  // state_regularization·I at every t. So t ≥ 1 is compared with state_regularization 0 against
  // the reference as it is, and t = 0 with gpsfarm's default 1e-8 against the reference run with
  // 1e-8·I at t = 0 (tests/data/reference/README.md). The two t = 0 forms differ by 6e-4
  // relative in K̄_0 (Σ_xx's smallest eigenvalue is ~1e-5 here).
  const PolicyFitRun plain(0.0);
  ExpectFitMatches(plain, "", 1, plain.T, "t>=1 (no regularisation)");
  const PolicyFitRun regularised(gps::testing::DefaultPolicyFit().state_regularization);
  EXPECT_EQ(regularised.fit_options.state_regularization, 1e-8);
  ExpectFitMatches(regularised, "eye_", 0, 1, "t=0 (1e-8 I)");
}

}  // namespace
}  // namespace gps::reference
