#include "gps/mdgps/cost.h"

#include <gtest/gtest.h>

#include "gps/base/random.h"
#include "gps/testing/numdiff.h"

namespace gps::mdgps {
namespace {

constexpr int kDX = 13;
constexpr int kDU = 4;

Eigen::VectorXd RandomVector(RandomStream* stream, int n, double scale) {
  Eigen::VectorXd v(n);
  for (int i = 0; i < n; ++i) v(i) = scale * stream->Normal();
  return v;
}

TEST(PositionCostTest, ValueIsMeanSquaredAxisError) {
  const PositionCost cost = PositionCost::ToTarget(3, kDX, kDU, Eigen::Vector3d(1.0, 0.0, -1.0));
  Eigen::VectorXd x = Eigen::VectorXd::Zero(kDX);
  x.head<3>() << 2.0, 3.0, 1.0;  // error (1, 3, 2): squared norm 14
  EXPECT_DOUBLE_EQ(cost.Evaluate(1, x), 14.0 / 3.0);
}

TEST(PositionCostTest, DemonstrationCostUsesNominalPositionPerStep) {
  Eigen::MatrixXd nominal = Eigen::MatrixXd::Zero(2, kDX);
  nominal.row(0).head<3>() << 1.0, 1.0, 1.0;
  nominal.row(1).head<3>() << -1.0, 0.0, 2.0;
  nominal(1, 5) = 7.0;  // velocity entries do not matter
  const PositionCost cost = PositionCost::ToDemonstration(nominal, kDU);
  Eigen::VectorXd x = Eigen::VectorXd::Zero(kDX);
  EXPECT_DOUBLE_EQ(cost.Evaluate(0, x), 1.0);
  EXPECT_DOUBLE_EQ(cost.Evaluate(1, x), 5.0 / 3.0);
}

TEST(PositionCostTest, DerivativesMatchFiniteDifferences) {
  RandomStream stream(7, "cost-test");
  Eigen::MatrixXd reference(4, 3);
  for (int t = 0; t < 4; ++t) reference.row(t) = RandomVector(&stream, 3, 1.0).transpose();
  const PositionCost cost(reference, kDX, kDU);
  CostDerivatives d = cost.MakeDerivatives();
  for (int t = 0; t < 4; ++t) {
    const Eigen::VectorXd x = RandomVector(&stream, kDX, 2.0);
    const Eigen::VectorXd u = RandomVector(&stream, kDU, 5.0);
    cost.Derivatives(t, x, u, &d);
    EXPECT_DOUBLE_EQ(d.l, cost.Evaluate(t, x));
    // ℓ as a function of y = [x; u].
    const auto value = [&](const Eigen::VectorXd& y) { return cost.Evaluate(t, y.head(kDX)); };
    const auto gradient = [&](const Eigen::VectorXd& y) {
      CostDerivatives dy = cost.MakeDerivatives();
      cost.Derivatives(t, y.head(kDX), y.tail(kDU), &dy);
      Eigen::VectorXd g(kDX + kDU);
      g << dy.lx, dy.lu;
      return g;
    };
    Eigen::VectorXd y(kDX + kDU);
    y << x, u;
    const Eigen::VectorXd g_num = testing::NumericalGradient(value, y);
    const Eigen::MatrixXd H_num = testing::NumericalJacobian(gradient, y);
    Eigen::VectorXd g(kDX + kDU);
    g << d.lx, d.lu;
    Eigen::MatrixXd H(kDX + kDU, kDX + kDU);
    H << d.lxx, d.lux.transpose(), d.lux, d.luu;
    EXPECT_TRUE(testing::MatricesNear(g, g_num, 1e-8));
    EXPECT_TRUE(testing::MatricesNear(H, H_num, 1e-8));
  }
}

TEST(ExpandCostTest, ReproducesQuadraticCostExactlyAnywhere) {
  // ℓ is quadratic, so the averaged expansion around any samples equals ℓ at every point y.
  constexpr int T = 5;
  constexpr int N = 3;
  RandomStream stream(11, "expand-test");
  const PositionCost cost = PositionCost::ToTarget(T, kDX, kDU, Eigen::Vector3d(0.3, -0.2, 0.5));
  traj::TrajectorySamples samples(N, T, kDX, kDU);
  for (int n = 0; n < N; ++n) {
    for (int t = 0; t < T; ++t) {
      samples.X[n].row(t) = RandomVector(&stream, kDX, 2.0).transpose();
      samples.U[n].row(t) = RandomVector(&stream, kDU, 3.0).transpose();
    }
  }
  traj::QuadraticCost expansion;
  Eigen::MatrixXd per_step;
  ExpandCost(cost, samples, &expansion, &per_step);
  ASSERT_EQ(expansion.T(), T);
  for (int t = 0; t < T; ++t) {
    for (int n = 0; n < N; ++n) {
      EXPECT_DOUBLE_EQ(per_step(n, t), cost.Evaluate(t, samples.X[n].row(t).transpose()));
    }
    EXPECT_TRUE(testing::MatricesNear(expansion.Cm[t], expansion.Cm[t].transpose(), 0.0));
    for (int trial = 0; trial < 4; ++trial) {
      const Eigen::VectorXd y = RandomVector(&stream, kDX + kDU, 4.0);
      const double quadratic =
          expansion.cc[t] + expansion.cv[t].dot(y) + 0.5 * y.dot(expansion.Cm[t] * y);
      EXPECT_NEAR(quadratic, cost.Evaluate(t, y.head(kDX)), 1e-12 * (1.0 + std::abs(quadratic)));
    }
  }
}

}  // namespace
}  // namespace gps::mdgps
