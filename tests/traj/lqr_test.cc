#include "gps/traj/lqr.h"

#include <gtest/gtest.h>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/LU>

#include "gps/testing/numdiff.h"
#include "traj_test_problems.h"

namespace gps::traj {
namespace {

using gps::testing::MatricesNear;
using testing::RandomCost;
using testing::RandomDynamics;
using testing::RandomMatrix;
using testing::RandomSpd;
using testing::RandomVector;

// The finite-horizon LQ problem as one dense QP in the stacked actions u = [u_0; …; u_{T−1}]:
// every y_t = [x_t; u_t] = E_t x0 + G_t u + g_t, so J(u) = Σ_t ½ y_tᵀ H_t y_t + h_tᵀ y_t is
// ½ uᵀ A u + (B x0 + b)ᵀ u + …, solved here without any Riccati recursion.
struct DenseLq {
  Eigen::MatrixXd A, B;      // A: (T dU)², B: (T dU) × dX
  Eigen::VectorXd b;         // T dU
  Eigen::MatrixXd value_xx;  // ∂²J*/∂x0²
  Eigen::VectorXd value_x;   // ∂J*/∂x0 at x0 = 0
};

DenseLq SolveDense(const LinearGaussianDynamics& dynamics, const QuadraticCost& cost) {
  const int T = dynamics.T(), dX = dynamics.dX(), dU = dynamics.dU(), n = dX + dU;
  Eigen::MatrixXd Phi = Eigen::MatrixXd::Identity(dX, dX);    // ∂x_t/∂x0
  Eigen::MatrixXd Gamma = Eigen::MatrixXd::Zero(dX, T * dU);  // ∂x_t/∂u
  Eigen::VectorXd phi = Eigen::VectorXd::Zero(dX);            // offset of x_t
  DenseLq out;
  out.A = Eigen::MatrixXd::Zero(T * dU, T * dU);
  out.B = Eigen::MatrixXd::Zero(T * dU, dX);
  out.b = Eigen::VectorXd::Zero(T * dU);
  Eigen::MatrixXd Exx = Eigen::MatrixXd::Zero(dX, dX);
  Eigen::VectorXd ex = Eigen::VectorXd::Zero(dX);
  for (int t = 0; t < T; ++t) {
    Eigen::MatrixXd E = Eigen::MatrixXd::Zero(n, dX), G = Eigen::MatrixXd::Zero(n, T * dU);
    Eigen::VectorXd g = Eigen::VectorXd::Zero(n);
    E.topRows(dX) = Phi;
    G.topRows(dX) = Gamma;
    G.block(dX, t * dU, dU, dU).setIdentity();
    g.head(dX) = phi;
    const Eigen::MatrixXd& H = cost.Cm[t];
    out.A += G.transpose() * H * G;
    out.B += G.transpose() * H * E;
    out.b += G.transpose() * (H * g + cost.cv[t]);
    Exx += E.transpose() * H * E;
    ex += E.transpose() * (H * g + cost.cv[t]);
    if (t + 1 < T) {
      Phi = dynamics.F[t] * E;
      Gamma = dynamics.F[t] * G;
      phi = dynamics.F[t] * g + dynamics.f[t];
    }
  }
  const Eigen::LDLT<Eigen::MatrixXd> A_ldlt(out.A);
  out.value_xx = Exx - out.B.transpose() * A_ldlt.solve(out.B);
  out.value_x = ex - out.B.transpose() * A_ldlt.solve(out.b);
  return out;
}

struct LqProblem {
  LinearGaussianDynamics dynamics;
  QuadraticCost cost;
};

LqProblem MakeProblem(std::uint64_t seed, int T, int dX, int dU) {
  RandomStream rng(seed, "lqr/problem");
  return {RandomDynamics(rng, T, dX, dU), RandomCost(rng, T, dX, dU)};
}

TEST(LqrBackwardPassTest, MatchesDenseQpSolution) {
  constexpr int kT = 12, kDx = 4, kDu = 2;
  const LqProblem p = MakeProblem(1, kT, kDx, kDu);
  LqrWorkspace ws(kT, kDx, kDu);
  LinearGaussianPolicy policy(kT, kDx, kDu);
  const LqrBackwardResult result = LqrBackwardPass(p.dynamics, p.cost, 0.0, &ws, &policy);
  ASSERT_TRUE(result.success);

  const DenseLq dense = SolveDense(p.dynamics, p.cost);
  const Eigen::LDLT<Eigen::MatrixXd> A_ldlt(dense.A);
  // u*(x0) = −A⁻¹(B x0 + b): its first block is K_0 x0 + k_0.
  const Eigen::MatrixXd dense_gain = -A_ldlt.solve(dense.B);
  const Eigen::VectorXd dense_offset = -A_ldlt.solve(dense.b);
  EXPECT_TRUE(MatricesNear(policy.K[0], dense_gain.topRows(kDu), 1e-9));
  EXPECT_TRUE(MatricesNear(policy.k[0], dense_offset.head(kDu), 1e-9));
  EXPECT_TRUE(MatricesNear(ws.V_xx[0], dense.value_xx, 1e-8 * dense.value_xx.norm()));
  EXPECT_TRUE(MatricesNear(ws.V_x[0], dense.value_x, 1e-8 * dense.value_x.norm()));

  // The whole optimal action sequence from some x0 equals the rollout of the feedback policy.
  RandomStream rng(1, "lqr/x0");
  const Eigen::VectorXd x0 = RandomVector(rng, kDx, 1.0);
  const Eigen::VectorXd u_star = dense_gain * x0 + dense_offset;
  Eigen::VectorXd x = x0;
  for (int t = 0; t < kT; ++t) {
    const Eigen::VectorXd u = policy.K[t] * x + policy.k[t];
    EXPECT_TRUE(MatricesNear(u, u_star.segment(t * kDu, kDu), 1e-8)) << "t " << t;
    Eigen::VectorXd y(kDx + kDu);
    y << x, u;
    if (t + 1 < kT) x = p.dynamics.F[t] * y + p.dynamics.f[t];
  }

  // C_0 = Q_uu,0⁻¹, and Q_uu,0 is the Schur complement of the dense Hessian on u_0.
  const int rest = (kT - 1) * kDu;
  const Eigen::MatrixXd schur =
      dense.A.topLeftCorner(kDu, kDu) -
      dense.A.topRightCorner(kDu, rest) *
          dense.A.bottomRightCorner(rest, rest).ldlt().solve(dense.A.bottomLeftCorner(rest, kDu));
  EXPECT_TRUE(MatricesNear(ws.Q_uu[0], schur, 1e-9 * schur.norm()));
  EXPECT_TRUE(MatricesNear(policy.cov[0], schur.inverse(), 1e-9 * schur.inverse().norm()));
}

TEST(LqrBackwardPassTest, ValueAndActionHessiansAreSymmetricPositiveDefinite) {
  constexpr int kT = 80, kDx = 13, kDu = 4;
  const LqProblem p = MakeProblem(2, kT, kDx, kDu);
  LqrWorkspace ws(kT, kDx, kDu);
  LinearGaussianPolicy policy(kT, kDx, kDu);
  ASSERT_TRUE(LqrBackwardPass(p.dynamics, p.cost, 1e-10, &ws, &policy).success);
  for (int t = 0; t < kT; ++t) {
    EXPECT_TRUE(ws.V_xx[t] == ws.V_xx[t].transpose()) << "t " << t;
    EXPECT_TRUE(ws.Q_uu[t] == ws.Q_uu[t].transpose()) << "t " << t;
    EXPECT_TRUE(policy.cov[t] == policy.cov[t].transpose()) << "t " << t;
    EXPECT_GT(Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd>(ws.V_xx[t]).eigenvalues().minCoeff(),
              0.0);
    EXPECT_GT(Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd>(ws.Q_uu[t]).eigenvalues().minCoeff(),
              0.0);
    EXPECT_EQ(Eigen::LLT<Eigen::MatrixXd>(policy.cov[t]).info(), Eigen::Success);
  }
}

// A long time-invariant horizon: K_0 approaches the infinite-horizon gain of the discrete algebraic
// Riccati equation, solved here by fixed-point iteration to convergence.
TEST(LqrBackwardPassTest, LongHorizonGainMatchesDare) {
  constexpr int kT = 400, kDx = 4, kDu = 2;
  RandomStream rng(3, "lqr/dare");
  const Eigen::MatrixXd A = 1.02 * Eigen::MatrixXd::Identity(kDx, kDx) +
                            RandomMatrix(rng, kDx, kDx, 0.1);  // slightly unstable open loop
  const Eigen::MatrixXd B = RandomMatrix(rng, kDx, kDu, 0.5);
  const Eigen::MatrixXd Q = RandomSpd(rng, kDx, 0.5, 1.0);
  const Eigen::MatrixXd R = RandomSpd(rng, kDu, 0.1, 0.5);

  Eigen::MatrixXd P = Q;
  for (int i = 0; i < 100000; ++i) {
    const Eigen::MatrixXd S = R + B.transpose() * P * B;
    const Eigen::MatrixXd next =
        Q + A.transpose() * P * A - A.transpose() * P * B * S.ldlt().solve(B.transpose() * P * A);
    const double change = (next - P).norm();
    P = 0.5 * (next + next.transpose());
    if (change < 1e-14 * P.norm()) break;
  }
  const Eigen::MatrixXd S = R + B.transpose() * P * B;
  const Eigen::MatrixXd residual =
      Q + A.transpose() * P * A - A.transpose() * P * B * S.ldlt().solve(B.transpose() * P * A) - P;
  ASSERT_LT(residual.norm(), 1e-10 * P.norm());  // the test's own DARE solution is a fixed point
  const Eigen::MatrixXd K_dare = -S.ldlt().solve(B.transpose() * P * A);

  LinearGaussianDynamics dynamics(kT, kDx, kDu);
  QuadraticCost cost(kT, kDx, kDu);
  for (int t = 0; t < kT; ++t) {
    if (t + 1 < kT) dynamics.F[t] << A, B;
    cost.Cm[t].topLeftCorner(kDx, kDx) = Q;
    cost.Cm[t].bottomRightCorner(kDu, kDu) = R;
  }
  LqrWorkspace ws(kT, kDx, kDu);
  LinearGaussianPolicy policy(kT, kDx, kDu);
  ASSERT_TRUE(LqrBackwardPass(dynamics, cost, 0.0, &ws, &policy).success);
  EXPECT_TRUE(MatricesNear(policy.K[0], K_dare, 1e-8));
  EXPECT_TRUE(MatricesNear(ws.V_xx[0], P, 1e-8 * P.norm()));
  EXPECT_TRUE(MatricesNear(policy.k[0], Eigen::VectorXd::Zero(kDu), 1e-12));
}

TEST(LqrBackwardPassTest, ReportsTheIndefiniteStep) {
  constexpr int kT = 5, kDx = 2, kDu = 1;
  LqProblem p = MakeProblem(4, kT, kDx, kDu);
  p.cost.Cm[kT - 1](kDx, kDx) = -5.0;  // concave in u at the last step: Q_uu,T−1 < 0
  LqrWorkspace ws(kT, kDx, kDu);
  LinearGaussianPolicy policy(kT, kDx, kDu);
  const LqrBackwardResult result = LqrBackwardPass(p.dynamics, p.cost, 0.0, &ws, &policy);
  EXPECT_FALSE(result.success);
  EXPECT_EQ(result.failed_step, kT - 1);
}

}  // namespace
}  // namespace gps::traj
