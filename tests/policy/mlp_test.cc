#include "gps/policy/mlp.h"

#include <cmath>
#include <vector>

#include <gtest/gtest.h>
#include <Eigen/Core>

#include "coordinates.h"
#include "gps/base/random.h"
#include "gps/testing/numdiff.h"

namespace gps::policy {
namespace {

using gps::testing::MatricesNear;
using gps::testing::NumericalGradient;
using gps::testing::NumericalJacobian;

Eigen::MatrixXd RandomMatrix(int rows, int cols, double stddev, RandomStream& stream) {
  Eigen::MatrixXd m(rows, cols);
  stream.FillNormal(m);
  return stddev * m;
}

double Elu(double z) { return z > 0.0 ? z : std::expm1(z); }

// A deliberately naive per-sample, per-unit evaluation of the documented parameter layout.
Eigen::VectorXd NaiveForward(const Mlp& mlp, const Eigen::VectorXd& x) {
  const std::vector<int>& sizes = mlp.layer_sizes();
  const Eigen::VectorXd& theta = mlp.parameters();
  Eigen::VectorXd a = x;
  for (int l = 0; l < mlp.num_layers(); ++l) {
    Eigen::VectorXd z(sizes[l + 1]);
    for (int i = 0; i < sizes[l + 1]; ++i) {
      double sum = theta(mlp.bias_offset(l) + i);
      for (int j = 0; j < sizes[l]; ++j) {
        sum += theta(mlp.weight_offset(l) + j * sizes[l + 1] + i) * a(j);  // column-major W
      }
      z(i) = (l + 1 < mlp.num_layers()) ? Elu(sum) : sum;
    }
    a = z;
  }
  return a;
}

TEST(Mlp, ParameterCountAndLayoutOfDefaultNetwork) {
  const Mlp mlp(Mlp::DefaultLayerSizes());
  EXPECT_EQ(mlp.input_size(), 13);
  EXPECT_EQ(mlp.output_size(), 4);
  EXPECT_EQ(mlp.num_layers(), 3);
  EXPECT_EQ(mlp.num_parameters(), (13 + 1) * 200 + (200 + 1) * 100 + (100 + 1) * 4);
  EXPECT_EQ(mlp.weight_offset(0), 0);
  EXPECT_EQ(mlp.bias_offset(0), 13 * 200);
  EXPECT_EQ(mlp.weight_offset(1), 14 * 200);
  EXPECT_EQ(mlp.bias_offset(2) + 4, mlp.num_parameters());
}

TEST(Mlp, BatchedForwardEqualsNaivePerSampleEvaluation) {
  RandomStream stream(1, "mlp/forward");
  Mlp mlp({5, 7, 6, 3});
  mlp.Initialize(MlpInit::kHeElu, stream);
  // Non-zero biases so that the bias layout is exercised too.
  mlp.mutable_parameters() += RandomMatrix(mlp.num_parameters(), 1, 0.3, stream);
  const Eigen::MatrixXd inputs = RandomMatrix(5, 9, 2.0, stream);  // both ELU branches
  MlpWorkspace ws = mlp.MakeWorkspace(12);
  mlp.Forward(inputs, ws);
  ASSERT_EQ(ws.batch(), 9);
  for (int j = 0; j < 9; ++j) {
    EXPECT_TRUE(MatricesNear(ws.output().col(j), NaiveForward(mlp, inputs.col(j)), 1e-12));
  }
}

TEST(Mlp, BatchOfOneEqualsColumnOfLargerBatch) {
  RandomStream stream(2, "mlp/batch");
  Mlp mlp(Mlp::DefaultLayerSizes());
  mlp.Initialize(MlpInit::kHeElu, stream);
  const Eigen::MatrixXd inputs = RandomMatrix(13, 25, 1.0, stream);
  MlpWorkspace big = mlp.MakeWorkspace(25), one = mlp.MakeWorkspace(1);
  mlp.Forward(inputs, big);
  const Eigen::MatrixXd batched = big.output();
  for (int j = 0; j < 25; j += 6) {
    mlp.Forward(inputs.col(j), one);
    EXPECT_TRUE(MatricesNear(one.output(), batched.col(j), 1e-12));
  }
}

// Gradient of the linear functional ℓ = Σ G ⊙ output, which makes dℓ/dOutput = G.
void ExpectGradientsMatchFiniteDifferences(const std::vector<int>& sizes, int batch, int stride,
                                           double tolerance) {
  RandomStream stream(3, "mlp/gradient");
  Mlp mlp(sizes);
  mlp.Initialize(MlpInit::kHeElu, stream);
  mlp.mutable_parameters() += RandomMatrix(mlp.num_parameters(), 1, 0.05, stream);
  const Eigen::MatrixXd inputs = RandomMatrix(sizes.front(), batch, 1.5, stream);
  const Eigen::MatrixXd G = RandomMatrix(sizes.back(), batch, 1.0, stream);
  MlpWorkspace ws = mlp.MakeWorkspace(batch);

  mlp.Forward(inputs, ws);
  Eigen::VectorXd gradient(mlp.num_parameters());
  Eigen::MatrixXd input_gradient(sizes.front(), batch);
  mlp.Backward(G, ws, gradient, input_gradient);

  Mlp probe = mlp;
  MlpWorkspace probe_ws = probe.MakeWorkspace(batch);
  const std::vector<int> checked = CheckedCoordinates(mlp, stride);
  const Eigen::VectorXd numerical_gradient = NumericalGradient(
      [&](const Eigen::VectorXd& subset) {
        Scatter(subset, checked, probe.mutable_parameters());
        probe.Forward(inputs, probe_ws);
        return (G.array() * probe_ws.output().array()).sum();
      },
      Gather(mlp.parameters(), checked));
  EXPECT_TRUE(MatricesNear(Gather(gradient, checked), numerical_gradient, tolerance));

  const Eigen::Map<const Eigen::VectorXd> flat_inputs(inputs.data(), inputs.size());
  const Eigen::VectorXd numerical_input_gradient = NumericalGradient(
      [&](const Eigen::VectorXd& x) {
        mlp.Forward(Eigen::Map<const Eigen::MatrixXd>(x.data(), sizes.front(), batch), ws);
        return (G.array() * ws.output().array()).sum();
      },
      flat_inputs);
  EXPECT_TRUE(
      MatricesNear(Eigen::Map<const Eigen::VectorXd>(input_gradient.data(), input_gradient.size()),
                   numerical_input_gradient, tolerance));
}

TEST(Mlp, GradientsMatchFiniteDifferencesSmall) {
  ExpectGradientsMatchFiniteDifferences({3, 5, 4, 2}, 4, 1, 1e-8);
}

TEST(Mlp, GradientsMatchFiniteDifferencesNoHiddenLayer) {
  ExpectGradientsMatchFiniteDifferences({3, 2}, 3, 1, 1e-8);
}

TEST(Mlp, GradientsMatchFiniteDifferencesDefaultSize) {
  // Central differences with h ≈ 6e-6 have truncation error ~h²·|f'''| and rounding error
  // ~eps·|f|/h ≈ 1e-10·|f|; |f| is O(10) here, so 1e-7 leaves a wide margin.
  ExpectGradientsMatchFiniteDifferences(Mlp::DefaultLayerSizes(), 3, 7, 1e-7);
}

TEST(Mlp, InitializationIsSeededAndFollowsTheScheme) {
  Mlp a(Mlp::DefaultLayerSizes()), b(Mlp::DefaultLayerSizes()), c(Mlp::DefaultLayerSizes());
  RandomStream sa(5, "init"), sb(5, "init"), sc(6, "init");
  a.Initialize(MlpInit::kHeElu, sa);
  b.Initialize(MlpInit::kHeElu, sb);
  c.Initialize(MlpInit::kHeElu, sc);
  EXPECT_EQ(a.parameters(), b.parameters());
  EXPECT_NE(a.parameters(), c.parameters());

  // Sample standard deviation of each weight matrix vs the scheme; n ≥ 400 weights per layer, so
  // the relative standard error of the std is ≤ 1/√(2·400) ≈ 3.5%; allow 15% (> 4 standard errors).
  const std::vector<int>& sizes = a.layer_sizes();
  for (MlpInit scheme : {MlpInit::kHeElu, MlpInit::kReferenceNormal}) {
    RandomStream stream(7, "init");
    a.Initialize(scheme, stream);
    for (int l = 0; l < a.num_layers(); ++l) {
      const int n = sizes[l] * sizes[l + 1];
      const auto W = a.parameters().segment(a.weight_offset(l), n);
      const double stddev = std::sqrt(W.squaredNorm() / n);
      const double expected = scheme == MlpInit::kReferenceNormal
                                  ? 0.01
                                  : std::sqrt((l + 1 < a.num_layers() ? 2.0 : 1.0) / sizes[l]);
      EXPECT_NEAR(stddev / expected, 1.0, 0.15) << "layer " << l;
      EXPECT_TRUE(a.parameters().segment(a.bias_offset(l), sizes[l + 1]).isZero(0.0));
    }
  }
}

}  // namespace
}  // namespace gps::policy
