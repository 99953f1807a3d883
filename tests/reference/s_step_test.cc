// S-step pieces (thesis eq. 15 mean term, eq. 5.25) held to the reference's
// AlgorithmMDGPS._update_policy + PolicyOptTf.update: the precision weights after its weight
// normalisation, the observation normalisation, the closed-form diagonal covariance
// var = 1/diag(mean precision), and the precision-weighted loss for given network outputs.
// Data: tests/data/reference/s_step.json (2 conditions × 5 samples × 10 steps = 100 rows).

#include <gtest/gtest.h>

#include <vector>

#include "gps/base/random.h"
#include "gps/mdgps/iteration_steps.h"
#include "gps/policy/global_policy.h"
#include "gps/policy/mlp.h"
#include "gps/testing/schema_defaults.h"
#include "reference_data.h"

namespace gps::reference {
namespace {

using policy::CovarianceMode;
using policy::GlobalPolicy;
using policy::GlobalPolicyOptions;
using policy::PolicyTrainingSet;

struct SStepData {
  Json j = LoadReference("s_step.json");
  int dX = j["dX"], dU = j["dU"], T = j["T"], N = j["N"], M = j["M"];
  int rows = M * N * T;
  // Rows in the reference's order: condition, sample, time.
  int Row(int m, int n, int t) const { return (m * N + n) * T + t; }

  // The training set as gpsfarm's step 7 builds it (mdgps::SStepTrainingSet, which the run
  // calls): target K_t x + k_t, precision C_t⁻¹ from the Cholesky factor of C_t.
  PolicyTrainingSet TrainingSet() const {
    std::vector<traj::LinearGaussianPolicy> policies;
    std::vector<traj::TrajectorySamples> samples(static_cast<std::size_t>(M));
    for (int m = 0; m < M; ++m) {
      policies.push_back(Policy(j["policies"][m]));
      for (int n = 0; n < N; ++n) {
        samples[m].X.push_back(Mat(j["X"][m][n]));
        samples[m].U.push_back(Eigen::MatrixXd::Zero(T, dU));  // not read by the S-step
      }
    }
    std::vector<const traj::LinearGaussianPolicy*> targets;
    std::vector<const traj::TrajectorySamples*> states;
    for (int m = 0; m < M; ++m) {
      targets.push_back(&policies[m]);
      states.push_back(&samples[m]);
    }
    const PolicyTrainingSet data = mdgps::SStepTrainingSet(targets, states);
    EXPECT_EQ(data.rows(), rows);
    return data;
  }
};

// The reference stores Q_uu itself as the precision; gpsfarm inverts C_t = Q_uu⁻¹ back. Round
// trip through a 4 × 4 inverse: rounding × cond(Q_uu) (≤ 1e3 here), measured ≤ 5e-13.
constexpr double kInverseRoundTrip = 1e-10;
constexpr double kSameArithmetic = 1e-9;

TEST(ReferenceSStepTest, TargetsAndPrecisionWeights) {
  // With MD-GPS's constant pol_wt (init_pol_wt 0.01) the reference's weight normalisation (mean 1,
  // at most twice the median, divided by the median) makes every weight exactly 1: the weighted
  // precision is C_t⁻¹, which is what gpsfarm trains with (it has no weights).
  const SStepData d;
  const PolicyTrainingSet data = d.TrainingSet();
  const Eigen::MatrixXd tgt_mu = Mat(d.j["tgt_mu"]).transpose();
  const std::vector<Eigen::MatrixXd> tgt_prc = Mats(d.j["tgt_prc"]);
  EXPECT_TRUE(MatricesNear(data.target_means, tgt_mu, kSameArithmetic));
  double worst = 0.0;
  for (int i = 0; i < d.rows; ++i) {
    EXPECT_TRUE(MatricesNear(data.precision(i), tgt_prc[i], kInverseRoundTrip)) << "row " << i;
    worst = std::max(worst, RelativeDifference(data.precision(i), tgt_prc[i]));
  }
  Report("S-step targets", data.target_means, tgt_mu);
  std::printf("[ measured ] S-step precisions                         max rel %.3e\n", worst);
}

TEST(ReferenceSStepTest, NormalisationAndClosedFormDiagonalCovariance) {
  // Fit() with 0 Adam steps computes (and freezes) the normalisation, then sets Σ_π in closed form:
  // reference scale = 1/max(std, 1e-3), bias = −mean(x·scale); var = 1/diag(mean_i P_i).
  const SStepData d;
  const PolicyTrainingSet data = d.TrainingSet();
  GlobalPolicyOptions options = gps::testing::DefaultGlobalPolicy();
  options.covariance = CovarianceMode::kDiagonal;
  options.iterations = 0;
  options.hidden_sizes = {};
  RandomStream init(1), shuffle(2);
  GlobalPolicy pi(d.dX, d.dU, options, init);
  pi.Fit(data, shuffle);
  const Eigen::VectorXd var = Vec(d.j["var"]);
  EXPECT_TRUE(MatricesNear(pi.normalization_scale(), Vec(d.j["scale"]), kSameArithmetic));
  EXPECT_TRUE(MatricesNear(pi.normalization_bias(), Vec(d.j["bias"]), kSameArithmetic));
  EXPECT_TRUE(MatricesNear(pi.covariance(), Eigen::MatrixXd(var.asDiagonal()), kInverseRoundTrip));
  EXPECT_TRUE(MatricesNear(policy::ClosedFormCovariance(data.precisions, CovarianceMode::kDiagonal),
                           Eigen::MatrixXd(var.asDiagonal()), kInverseRoundTrip));
  Report("normalisation scale", pi.normalization_scale(), Vec(d.j["scale"]));
  Report("normalisation bias", pi.normalization_bias(), Vec(d.j["bias"]));
  Report("closed-form var (diagonal mode)", pi.covariance().diagonal(), var);
}

TEST(ReferenceSStepTest, PrecisionWeightedLossForGivenOutputs) {
  // A linear network μ = W x̃ + b on the reference's normalised inputs; the reference's loss is
  // Caffe's WeightedEuclideanLoss, (1/(2B)) Σ rᵀ P r, here over all rows as one batch (B = R),
  // plus TF's weight_decay · Σ_vars ½‖v‖² (biases included).
  const SStepData d;
  const PolicyTrainingSet data = d.TrainingSet();
  policy::Mlp mlp({d.dX, d.dU});
  const Eigen::MatrixXd W = Mat(d.j["linear_W"]);
  const Eigen::VectorXd b = Vec(d.j["linear_b"]);
  Eigen::Map<Eigen::MatrixXd>(mlp.mutable_parameters().data() + mlp.weight_offset(0), d.dU, d.dX) =
      W;
  mlp.mutable_parameters().segment(mlp.bias_offset(0), d.dU) = b;
  const Eigen::MatrixXd inputs = Mat(d.j["normalized_obs"]).transpose();
  policy::LossWorkspace ws = policy::MakeLossWorkspace(mlp, d.rows);
  Eigen::VectorXd gradient(mlp.num_parameters());
  const double wd = d.j["weight_decay"];
  const double data_loss = d.j["data_loss"], total_loss = d.j["total_loss"];
  const double loss = policy::PrecisionWeightedLoss(mlp, inputs, data.target_means, data.precisions,
                                                    d.rows, wd, ws, gradient);
  EXPECT_NEAR(loss, total_loss, kInverseRoundTrip * total_loss);
  // The same data term through GlobalPolicy (its own normalisation of the raw states).
  GlobalPolicyOptions options = gps::testing::DefaultGlobalPolicy();
  options.covariance = CovarianceMode::kDiagonal;
  options.iterations = 0;
  options.hidden_sizes = {};
  RandomStream init(1), shuffle(2);
  GlobalPolicy pi(d.dX, d.dU, options, init);
  pi.Fit(data, shuffle);
  pi.mutable_network().mutable_parameters() = mlp.parameters();
  policy::PolicyWorkspace pws = pi.MakeWorkspace(d.rows);
  const double pi_data_loss = pi.DataLoss(data, pws);
  EXPECT_NEAR(pi_data_loss, data_loss, kInverseRoundTrip * data_loss);
  std::printf(
      "[ measured ] loss %.15g (ref %.15g) rel %.3e; data term %.15g (ref %.15g) rel %.3e\n", loss,
      total_loss, std::abs(loss / total_loss - 1.0), pi_data_loss, data_loss,
      std::abs(pi_data_loss / data_loss - 1.0));
}

}  // namespace
}  // namespace gps::reference
