#include "gps/policy/global_policy.h"

#include <cmath>
#include <stdexcept>
#include <string>

#include <gtest/gtest.h>
#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <Eigen/LU>

#include "coordinates.h"
#include "gps/base/random.h"
#include "gps/testing/numdiff.h"
#include "gps/testing/schema_defaults.h"

namespace gps::policy {
namespace {

using gps::testing::MatricesNear;
using gps::testing::NumericalGradient;

constexpr int kDX = 13;
constexpr int kDU = 4;

Eigen::MatrixXd RandomMatrix(int rows, int cols, double stddev, RandomStream& stream) {
  Eigen::MatrixXd m(rows, cols);
  stream.FillNormal(m);
  return stddev * m;
}

// A random SPD matrix with eigenvalues spread over about two decades.
Eigen::MatrixXd RandomSpd(int n, RandomStream& stream) {
  const Eigen::MatrixXd G = RandomMatrix(n, n, 1.0, stream);
  return G * G.transpose() / n + 0.05 * Eigen::MatrixXd::Identity(n, n);
}

// A pooled training set shaped like the S-step's: `conditions`·`samples`·T rows, one precision per
// (condition, t) shared by the samples, states with very different scales and offsets per
// dimension plus one constant dimension (to exercise the std floor), targets u = K x + k.
struct LinearProblem {
  PolicyTrainingSet data;
  Eigen::MatrixXd K;
  Eigen::VectorXd k;
  Eigen::VectorXd state_mean, state_std;
};

LinearProblem MakeLinearProblem(int conditions, int samples, int T, bool identity_precision,
                                RandomStream& stream) {
  LinearProblem p;
  p.state_mean = RandomMatrix(kDX, 1, 3.0, stream);
  p.state_std = Eigen::VectorXd(kDX);
  for (int j = 0; j < kDX; ++j) p.state_std(j) = std::pow(10.0, stream.Uniform(-1.0, 1.0));
  p.state_std(kDX - 1) = 0.0;  // constant state component
  p.K = RandomMatrix(kDU, kDX, 1.0 / std::sqrt(kDX), stream) *
        p.state_std.cwiseMax(1.0).cwiseInverse().asDiagonal();
  p.k = RandomMatrix(kDU, 1, 1.0, stream);
  const int rows = conditions * samples * T;
  p.data = PolicyTrainingSet(kDX, kDU, rows);
  int row = 0;
  for (int m = 0; m < conditions; ++m) {
    for (int t = 0; t < T; ++t) {
      const Eigen::MatrixXd P =
          identity_precision ? Eigen::MatrixXd::Identity(kDU, kDU) : RandomSpd(kDU, stream);
      for (int n = 0; n < samples; ++n, ++row) {
        const Eigen::VectorXd z = RandomMatrix(kDX, 1, 1.0, stream);
        p.data.states.col(row) = p.state_mean + p.state_std.cwiseProduct(z);
        p.data.target_means.col(row) = p.K * p.data.states.col(row) + p.k;
        p.data.precision(row) = P;
      }
    }
  }
  return p;
}

GlobalPolicy MakePolicy(const GlobalPolicyOptions& options, std::uint64_t seed = 1) {
  RandomStream init(seed, "policy/init");
  return GlobalPolicy(kDX, kDU, options, init);
}

// ---------------------------------------------------------------------------------------------
// Loss and gradients

void ExpectLossGradientsMatchFiniteDifferences(const std::vector<int>& sizes, int batch, int stride,
                                               double tolerance) {
  RandomStream stream(11, "loss/gradient");
  Mlp mlp(sizes);
  mlp.Initialize(MlpInit::kHeElu, stream);
  mlp.mutable_parameters() += RandomMatrix(mlp.num_parameters(), 1, 0.05, stream);
  const int dU = sizes.back();
  const Eigen::MatrixXd inputs = RandomMatrix(sizes.front(), batch, 1.0, stream);
  const Eigen::MatrixXd targets = RandomMatrix(dU, batch, 1.0, stream);
  Eigen::MatrixXd precisions(dU, dU * batch);
  for (int j = 0; j < batch; ++j) precisions.middleCols(j * dU, dU) = RandomSpd(dU, stream);
  const double normalizer = 25.0, weight_decay = 5e-3;

  LossWorkspace ws = MakeLossWorkspace(mlp, batch);
  Eigen::VectorXd gradient(mlp.num_parameters());
  const double loss = PrecisionWeightedLoss(mlp, inputs, targets, precisions, normalizer,
                                            weight_decay, ws, gradient);
  Eigen::MatrixXd input_gradient(sizes.front(), batch);
  Eigen::VectorXd unused(mlp.num_parameters());
  mlp.Backward(ws.output_gradient.leftCols(batch), ws.mlp, unused, input_gradient);

  // Known value of the loss, computed directly.
  MlpWorkspace direct = mlp.MakeWorkspace(batch);
  mlp.Forward(inputs, direct);
  double expected = 0.5 * weight_decay * mlp.parameters().squaredNorm();
  for (int j = 0; j < batch; ++j) {
    const Eigen::VectorXd r = targets.col(j) - direct.output().col(j);
    expected += r.dot(precisions.middleCols(j * dU, dU) * r) / (2.0 * normalizer);
  }
  EXPECT_NEAR(loss, expected, 1e-12 * std::abs(expected));

  // The probes evaluate the loss by the direct formula (forward pass only), which the line above
  // showed equal to PrecisionWeightedLoss's value.
  Mlp probe = mlp;
  MlpWorkspace probe_ws = probe.MakeWorkspace(batch);
  auto direct_loss = [&](const Mlp& net, const Eigen::Ref<const Eigen::MatrixXd>& x) {
    net.Forward(x, probe_ws);
    double value = 0.5 * weight_decay * net.parameters().squaredNorm();
    for (int j = 0; j < batch; ++j) {
      const Eigen::VectorXd r = targets.col(j) - probe_ws.output().col(j);
      value += r.dot(precisions.middleCols(j * dU, dU) * r) / (2.0 * normalizer);
    }
    return value;
  };
  const std::vector<int> checked = CheckedCoordinates(mlp, stride);
  const Eigen::VectorXd numerical = NumericalGradient(
      [&](const Eigen::VectorXd& subset) {
        Scatter(subset, checked, probe.mutable_parameters());
        return direct_loss(probe, inputs);
      },
      Gather(mlp.parameters(), checked));
  EXPECT_TRUE(MatricesNear(Gather(gradient, checked), numerical, tolerance));

  const Eigen::Map<const Eigen::VectorXd> flat_inputs(inputs.data(), inputs.size());
  const Eigen::VectorXd numerical_input = NumericalGradient(
      [&](const Eigen::VectorXd& x) {
        return direct_loss(mlp, Eigen::Map<const Eigen::MatrixXd>(x.data(), sizes.front(), batch));
      },
      flat_inputs);
  EXPECT_TRUE(
      MatricesNear(Eigen::Map<const Eigen::VectorXd>(input_gradient.data(), input_gradient.size()),
                   numerical_input, tolerance));
}

TEST(PrecisionWeightedLoss, ValueAndGradientsSmallNetwork) {
  ExpectLossGradientsMatchFiniteDifferences({3, 6, 5, 2}, 5, 1, 1e-9);
}

TEST(PrecisionWeightedLoss, ValueAndGradientsDefaultNetwork) {
  ExpectLossGradientsMatchFiniteDifferences({kDX, 200, 100, kDU}, 3, 7, 1e-8);
}

// ---------------------------------------------------------------------------------------------
// Closed-form covariance (thesis eq. 5.25)

TEST(ClosedFormCovariance, EqualsThesisEquation525AndDiagonalVariant) {
  RandomStream stream(12, "covariance");
  const int rows = 37;
  Eigen::MatrixXd precisions(kDU, kDU * rows);
  Eigen::MatrixXd sum = Eigen::MatrixXd::Zero(kDU, kDU);
  for (int i = 0; i < rows; ++i) {
    precisions.middleCols(i * kDU, kDU) = RandomSpd(kDU, stream);
    sum += precisions.middleCols(i * kDU, kDU);
  }
  // Σ_π = [(1/(NT)) Σ C⁻¹]⁻¹, written out directly.
  const Eigen::MatrixXd expected_full = (sum / rows).inverse();
  const Eigen::MatrixXd full = ClosedFormCovariance(precisions, CovarianceMode::kFull);
  EXPECT_TRUE(MatricesNear(full, expected_full, 1e-12 * expected_full.norm()));
  EXPECT_EQ(full, full.transpose());
  EXPECT_EQ(Eigen::LLT<Eigen::MatrixXd>(full).info(), Eigen::Success);

  const Eigen::MatrixXd diagonal = ClosedFormCovariance(precisions, CovarianceMode::kDiagonal);
  Eigen::MatrixXd expected_diagonal = Eigen::MatrixXd::Zero(kDU, kDU);
  for (int j = 0; j < kDU; ++j) expected_diagonal(j, j) = 1.0 / (sum(j, j) / rows);
  EXPECT_TRUE(MatricesNear(diagonal, expected_diagonal, 1e-14));
}

TEST(GlobalPolicy, FitSetsClosedFormCovarianceAndCholesky) {
  RandomStream stream(13, "problem");
  const LinearProblem p = MakeLinearProblem(2, 3, 10, false, stream);
  for (CovarianceMode mode : {CovarianceMode::kFull, CovarianceMode::kDiagonal}) {
    GlobalPolicyOptions options = gps::testing::DefaultGlobalPolicy();
    options.iterations = 5;
    options.covariance = mode;
    GlobalPolicy policy = MakePolicy(options);
    EXPECT_TRUE(MatricesNear(policy.covariance(), 0.1 * Eigen::MatrixXd::Identity(kDU, kDU), 0));
    RandomStream shuffle(1, "shuffle");
    policy.Fit(p.data, shuffle);
    const Eigen::MatrixXd expected = ClosedFormCovariance(p.data.precisions, mode);
    EXPECT_TRUE(MatricesNear(policy.covariance(), expected, 0.0));
    const Eigen::MatrixXd& L = policy.covariance_cholesky();
    EXPECT_TRUE(L.triangularView<Eigen::StrictlyUpper>().toDenseMatrix().isZero(0.0));
    EXPECT_TRUE(MatricesNear(L * L.transpose(), expected, 1e-12));
  }
}

TEST(GlobalPolicy, ConstantCovarianceIsNeverRefittedAndFrozenHoldsWhenAsked) {
  RandomStream stream(13, "problem");
  const LinearProblem p = MakeLinearProblem(2, 3, 10, false, stream);
  const LinearProblem q = MakeLinearProblem(2, 3, 10, false, stream);  // other precisions
  GlobalPolicyOptions options = gps::testing::DefaultGlobalPolicy();
  options.iterations = 5;
  options.covariance = CovarianceMode::kConstant;
  options.constant_variance = 0.02;
  GlobalPolicy constant = MakePolicy(options);
  const Eigen::MatrixXd fixed = 0.02 * Eigen::MatrixXd::Identity(kDU, kDU);
  EXPECT_TRUE(MatricesNear(constant.covariance(), fixed, 0.0));  // not initial_variance
  RandomStream shuffle(1, "shuffle");
  constant.Fit(p.data, shuffle);
  constant.Fit(q.data, shuffle, /*refit_covariance=*/true);
  EXPECT_TRUE(MatricesNear(constant.covariance(), fixed, 0.0));

  // kFrozen: the diagonal closed form while refitting, the previous value when told to hold.
  options.covariance = CovarianceMode::kFrozen;
  GlobalPolicy frozen = MakePolicy(options);
  frozen.Fit(p.data, shuffle);
  const Eigen::MatrixXd diagonal_p =
      ClosedFormCovariance(p.data.precisions, CovarianceMode::kDiagonal);
  EXPECT_TRUE(MatricesNear(frozen.covariance(), diagonal_p, 0.0));
  frozen.Fit(q.data, shuffle, /*refit_covariance=*/false);
  EXPECT_TRUE(MatricesNear(frozen.covariance(), diagonal_p, 0.0));
  frozen.Fit(q.data, shuffle, /*refit_covariance=*/true);
  const Eigen::MatrixXd diagonal_q =
      ClosedFormCovariance(q.data.precisions, CovarianceMode::kDiagonal);
  EXPECT_FALSE(MatricesNear(diagonal_p, diagonal_q, 1e-9));  // the hold above was observable
  EXPECT_TRUE(MatricesNear(frozen.covariance(), diagonal_q, 0.0));
}

// ---------------------------------------------------------------------------------------------
// Training

double RelativeRmsError(const GlobalPolicy& policy, const PolicyTrainingSet& data) {
  PolicyWorkspace ws = policy.MakeWorkspace(64);
  Eigen::MatrixXd means(kDU, data.rows());
  policy.Means(data.states, means, ws);
  const Eigen::VectorXd centre = data.target_means.rowwise().mean();
  return std::sqrt((means - data.target_means).squaredNorm() /
                   (data.target_means.colwise() - centre).squaredNorm());
}

class LinearTargetTest : public ::testing::TestWithParam<bool> {};

TEST_P(LinearTargetTest, TrainingRecoversLinearMapAndLowersLoss) {
  const bool identity_precision = GetParam();
  RandomStream stream(14, "linear");
  // The S-step's size: 4 conditions · 5 samples · 80 steps.
  const LinearProblem train = MakeLinearProblem(4, 5, 80, identity_precision, stream);
  RandomStream held_out_stream(15, "linear");
  LinearProblem held_out = MakeLinearProblem(1, 5, 80, identity_precision, held_out_stream);
  // Same map and state distribution as the training set, fresh states.
  for (int i = 0; i < held_out.data.rows(); ++i) {
    const Eigen::VectorXd z = RandomMatrix(kDX, 1, 1.0, held_out_stream);
    held_out.data.states.col(i) = train.state_mean + train.state_std.cwiseProduct(z);
    held_out.data.target_means.col(i) = train.K * held_out.data.states.col(i) + train.k;
  }

  GlobalPolicy policy = MakePolicy(gps::testing::DefaultGlobalPolicy());
  const double initial_error = RelativeRmsError(policy, train.data);
  RandomStream shuffle(2, "shuffle");
  const SStepSummary first = policy.Fit(train.data, shuffle);
  EXPECT_LT(first.data_loss_after, 0.01 * first.data_loss_before);
  EXPECT_LT(first.loss_after, first.loss_before);
  const SStepSummary second = policy.Fit(train.data, shuffle);
  EXPECT_EQ(second.loss_before, first.loss_after);  // warm start: same network, same data
  // Adam with a fixed step (1e-3) and batch 25 does not converge to the minimiser: it hovers
  // around it, so the loss at the end of later S-steps is not monotone. Measured over 5 S-steps
  // and several seeds, the final iterate's relative RMS error lies between 3% and 10% (with or
  // without weight decay, so it is optimiser noise, not bias), against ≈ 475% before training.
  // Threshold 15%: every measured value passes, a network that learned nothing fails by 30×.
  const double train_error = RelativeRmsError(policy, train.data);
  const double held_out_error = RelativeRmsError(policy, held_out.data);
  EXPECT_LT(train_error, 0.15);
  EXPECT_LT(held_out_error, 0.15);
  EXPECT_GT(initial_error, 1.0);
  std::printf("relative RMS error: initial %.3f, train %.4f, held-out %.4f\n", initial_error,
              train_error, held_out_error);
}

INSTANTIATE_TEST_SUITE_P(Precisions, LinearTargetTest, ::testing::Values(true, false),
                         [](const ::testing::TestParamInfo<bool>& param_info) {
                           return param_info.param ? "Identity" : "RandomSpd";
                         });

TEST(GlobalPolicy, NormalizationComputedAtFirstFitThenFrozen) {
  RandomStream stream(16, "normalization");
  LinearProblem p = MakeLinearProblem(2, 5, 20, true, stream);
  GlobalPolicyOptions options = gps::testing::DefaultGlobalPolicy();
  options.iterations = 10;
  GlobalPolicy policy = MakePolicy(options);
  EXPECT_FALSE(policy.normalization_frozen());
  EXPECT_EQ(policy.normalization_scale(), Eigen::VectorXd::Ones(kDX));
  EXPECT_EQ(policy.normalization_bias(), Eigen::VectorXd::Zero(kDX));

  RandomStream shuffle(3, "shuffle");
  EXPECT_TRUE(policy.Fit(p.data, shuffle).normalization_computed);
  ASSERT_TRUE(policy.normalization_frozen());
  // Population statistics; the constant last component hits the 1e-3 floor.
  const Eigen::VectorXd mean = p.data.states.rowwise().mean();
  const Eigen::VectorXd stddev =
      ((p.data.states.colwise() - mean).array().square().rowwise().mean()).sqrt();
  for (int j = 0; j < kDX; ++j) {
    const double expected_scale = 1.0 / std::max(stddev(j), 1e-3);
    EXPECT_NEAR(policy.normalization_scale()(j), expected_scale, 1e-12 * expected_scale);
    EXPECT_NEAR(policy.normalization_bias()(j), -mean(j) * expected_scale,
                1e-12 * std::max(1.0, std::abs(mean(j) * expected_scale)));
  }
  EXPECT_DOUBLE_EQ(policy.normalization_scale()(kDX - 1), 1e3);

  const Eigen::VectorXd scale = policy.normalization_scale(), bias = policy.normalization_bias();
  p.data.states = (3.0 * p.data.states).array() + 7.0;  // shifted and rescaled data
  EXPECT_FALSE(policy.Fit(p.data, shuffle).normalization_computed);
  EXPECT_EQ(policy.normalization_scale(), scale);
  EXPECT_EQ(policy.normalization_bias(), bias);
}

TEST(GlobalPolicy, SameSeedsGiveSameBitsDifferentSeedsDiffer) {
  RandomStream stream(17, "determinism");
  const LinearProblem p = MakeLinearProblem(2, 5, 20, false, stream);
  GlobalPolicyOptions options = gps::testing::DefaultGlobalPolicy();
  options.iterations = 100;
  auto train = [&](std::uint64_t init_seed, std::uint64_t shuffle_seed) {
    GlobalPolicy policy = MakePolicy(options, init_seed);
    RandomStream shuffle(shuffle_seed, "shuffle");
    policy.Fit(p.data, shuffle);
    policy.Fit(p.data, shuffle);
    return policy;
  };
  const GlobalPolicy a = train(1, 1), b = train(1, 1), c = train(2, 1), d = train(1, 2);
  EXPECT_EQ(a.network().parameters(), b.network().parameters());
  EXPECT_EQ(a.covariance(), b.covariance());
  EXPECT_NE(a.network().parameters(), c.network().parameters());  // different initialisation
  EXPECT_NE(a.network().parameters(), d.network().parameters());  // different minibatches
}

TEST(GlobalPolicy, ShuffleModesAgreeOnFirstEpochThenDiffer) {
  // R = 100 = 4·B: the first permutation and its 4 minibatches are the same in both modes; the
  // 5th minibatch is the reshuffled one only in kEveryEpoch.
  RandomStream stream(18, "shuffle-modes");
  const LinearProblem p = MakeLinearProblem(1, 5, 20, false, stream);
  auto train = [&](ShuffleMode mode, int iterations) {
    GlobalPolicyOptions options = gps::testing::DefaultGlobalPolicy();
    options.shuffle = mode;
    options.iterations = iterations;
    GlobalPolicy policy = MakePolicy(options);
    RandomStream shuffle(4, "shuffle");
    policy.Fit(p.data, shuffle);
    return Eigen::VectorXd(policy.network().parameters());
  };
  EXPECT_EQ(train(ShuffleMode::kOncePerFit, 4), train(ShuffleMode::kEveryEpoch, 4));
  EXPECT_NE(train(ShuffleMode::kOncePerFit, 5), train(ShuffleMode::kEveryEpoch, 5));
}

TEST(GlobalPolicy, TrainsWhenFewerRowsThanBatch) {
  RandomStream stream(19, "tiny");
  const LinearProblem p = MakeLinearProblem(1, 1, 7, true, stream);  // R = 7 < B = 25
  for (ShuffleMode mode : {ShuffleMode::kOncePerFit, ShuffleMode::kEveryEpoch}) {
    GlobalPolicyOptions options = gps::testing::DefaultGlobalPolicy();
    options.shuffle = mode;
    options.iterations = 200;
    GlobalPolicy policy = MakePolicy(options);
    RandomStream shuffle(5, "shuffle");
    const SStepSummary summary = policy.Fit(p.data, shuffle);
    EXPECT_LT(summary.data_loss_after, 0.1 * summary.data_loss_before);
  }
}

// ---------------------------------------------------------------------------------------------
// Evaluation

TEST(GlobalPolicy, ChunkedMeansEqualSingleStateActions) {
  RandomStream stream(20, "means");
  const LinearProblem p = MakeLinearProblem(1, 3, 9, true, stream);  // 27 states
  GlobalPolicyOptions options = gps::testing::DefaultGlobalPolicy();
  options.iterations = 20;
  GlobalPolicy policy = MakePolicy(options);
  RandomStream shuffle(6, "shuffle");
  policy.Fit(p.data, shuffle);

  PolicyWorkspace chunked = policy.MakeWorkspace(8), single = policy.MakeWorkspace(1);
  Eigen::MatrixXd means(kDU, p.data.rows());
  policy.Means(p.data.states, means, chunked);
  const Eigen::VectorXd zero = Eigen::VectorXd::Zero(kDU);
  Eigen::VectorXd u(kDU);
  for (int i = 0; i < p.data.rows(); ++i) {
    policy.Act(p.data.states.col(i), zero, u, single);
    EXPECT_TRUE(MatricesNear(u, means.col(i), 1e-13));
  }
}

TEST(GlobalPolicy, ActSamplesHaveTheClosedFormCovariance) {
  RandomStream stream(21, "act");
  const LinearProblem p = MakeLinearProblem(1, 2, 10, false, stream);
  GlobalPolicyOptions options = gps::testing::DefaultGlobalPolicy();
  options.iterations = 5;
  GlobalPolicy policy = MakePolicy(options);
  RandomStream shuffle(7, "shuffle");
  policy.Fit(p.data, shuffle);
  PolicyWorkspace ws = policy.MakeWorkspace(1);
  const Eigen::VectorXd x = p.data.states.col(0);
  Eigen::VectorXd mean(kDU), u(kDU), xi(kDU);
  policy.Act(x, Eigen::VectorXd::Zero(kDU), mean, ws);
  // n = 40000 samples: each covariance entry has standard error ≤ √2·σ_max²/√n ≈ 0.7% of σ_max²;
  // allow 4% of the largest variance.
  const int n = 40000;
  Eigen::MatrixXd scatter = Eigen::MatrixXd::Zero(kDU, kDU);
  RandomStream noise(8, "noise");
  for (int s = 0; s < n; ++s) {
    noise.FillNormal(xi);
    policy.Act(x, xi, u, ws);
    scatter += (u - mean) * (u - mean).transpose();
  }
  const Eigen::MatrixXd& sigma = policy.covariance();
  EXPECT_TRUE(MatricesNear(scatter / n, sigma, 0.04 * sigma.diagonal().maxCoeff()));
}

// ---------------------------------------------------------------------------------------------
// Checkpoints, options

TEST(GlobalPolicy, SerializeRestoreRoundTripIsBitExactAndContinuesIdentically) {
  RandomStream stream(22, "serialize");
  const LinearProblem p = MakeLinearProblem(2, 2, 10, false, stream);
  GlobalPolicyOptions options = gps::testing::DefaultGlobalPolicy();
  options.iterations = 50;
  GlobalPolicy original = MakePolicy(options, 1);
  RandomStream shuffle(9, "shuffle");
  original.Fit(p.data, shuffle);
  const std::string text = original.Serialize();

  GlobalPolicy restored = MakePolicy(options, 99);  // different weights before Restore
  std::string why;
  ASSERT_TRUE(restored.Restore(text, &why)) << why;
  EXPECT_EQ(restored.network().parameters(), original.network().parameters());
  EXPECT_EQ(restored.normalization_scale(), original.normalization_scale());
  EXPECT_EQ(restored.normalization_bias(), original.normalization_bias());
  EXPECT_TRUE(restored.normalization_frozen());
  EXPECT_EQ(restored.covariance(), original.covariance());
  EXPECT_EQ(restored.covariance_cholesky(), original.covariance_cholesky());
  EXPECT_EQ(restored.adam_steps(), original.adam_steps());
  EXPECT_EQ(restored.Serialize(), text);

  // Same Adam state → the next S-step is bit-identical too.
  RandomStream s1(10, "shuffle"), s2(10, "shuffle");
  original.Fit(p.data, s1);
  restored.Fit(p.data, s2);
  EXPECT_EQ(restored.network().parameters(), original.network().parameters());
}

TEST(GlobalPolicy, RestoreRejectsMismatchedOrBrokenText) {
  GlobalPolicyOptions options = gps::testing::DefaultGlobalPolicy();
  options.iterations = 1;
  GlobalPolicy policy = MakePolicy(options);
  const std::string text = policy.Serialize();
  const Eigen::VectorXd before = policy.network().parameters();

  GlobalPolicyOptions other_options = options;
  other_options.hidden_sizes = {20};
  GlobalPolicy other = MakePolicy(other_options);
  std::string why;
  EXPECT_FALSE(other.Restore(text, &why));
  EXPECT_NE(why.find("layer"), std::string::npos) << why;

  EXPECT_FALSE(policy.Restore(text.substr(0, text.size() / 2), &why));
  EXPECT_FALSE(policy.Restore("hello 1", &why));
  std::string bad = text;
  bad.replace(bad.find("parameters"), 10, "parameterz");
  EXPECT_FALSE(policy.Restore(bad, &why));
  EXPECT_EQ(policy.network().parameters(), before);
}

TEST(GlobalPolicyOptions, ValidationAndConstructorThrows) {
  GlobalPolicyOptions options = gps::testing::DefaultGlobalPolicy();
  std::string why;
  EXPECT_TRUE(options.IsValid(&why));
  EXPECT_EQ(options.hidden_sizes, (std::vector<int>{200, 100}));
  EXPECT_EQ(options.batch_size, 25);
  EXPECT_EQ(options.iterations, 1000);
  EXPECT_DOUBLE_EQ(options.weight_decay, 5e-3);
  EXPECT_DOUBLE_EQ(options.learning_rate, 1e-3);
  EXPECT_EQ(options.covariance, CovarianceMode::kFrozen);

  auto invalid = [&](auto mutate) {
    GlobalPolicyOptions o = gps::testing::DefaultGlobalPolicy();
    mutate(o);
    std::string reason;
    const bool valid = o.IsValid(&reason);
    EXPECT_FALSE(reason.empty());
    RandomStream init(1, "init");
    EXPECT_THROW(GlobalPolicy(kDX, kDU, o, init), std::invalid_argument);
    return !valid;
  };
  EXPECT_TRUE(invalid([](GlobalPolicyOptions& o) { o.batch_size = 0; }));
  EXPECT_TRUE(invalid([](GlobalPolicyOptions& o) { o.learning_rate = 0.0; }));
  EXPECT_TRUE(invalid([](GlobalPolicyOptions& o) { o.beta2 = 1.0; }));
  EXPECT_TRUE(invalid([](GlobalPolicyOptions& o) { o.weight_decay = -1.0; }));
  EXPECT_TRUE(invalid([](GlobalPolicyOptions& o) { o.hidden_sizes = {10, 0}; }));
  EXPECT_TRUE(invalid([](GlobalPolicyOptions& o) { o.observation_std_floor = 0.0; }));
  EXPECT_TRUE(invalid([](GlobalPolicyOptions& o) { o.iterations = -1; }));
  // The schema holds the defaults (mdgps::DefaultOptions); the struct's own zero state is rejected.
  EXPECT_TRUE(invalid([](GlobalPolicyOptions& o) { o = GlobalPolicyOptions{}; }));
  RandomStream init(1, "init");
  EXPECT_THROW(GlobalPolicy(0, kDU, options, init), std::invalid_argument);
}

}  // namespace
}  // namespace gps::policy
