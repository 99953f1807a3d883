#include "gps/traj/c_step.h"

#include <gtest/gtest.h>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <cmath>
#include <limits>
#include <stdexcept>

#include "gps/testing/numdiff.h"
#include "gps/testing/schema_defaults.h"
#include "gps/traj/marginals.h"
#include "gps/traj/step_size.h"
#include "traj_test_problems.h"

namespace gps::traj {
namespace {

using gps::testing::MatricesNear;
using testing::RandomCost;
using testing::RandomDynamics;
using testing::RandomPolicy;

struct Problem {
  LinearGaussianDynamics dynamics;
  QuadraticCost cost;
  LinearGaussianPolicy anchor;
};

// The anchor is a weak random controller; the cost is a random convex quadratic, so the
// cost-optimal controller is far from the anchor and the KL constraint binds for moderate ε.
Problem MakeProblem(std::uint64_t seed, int T, int dX, int dU) {
  RandomStream rng(seed, "c_step/problem");
  Problem p;
  p.dynamics = RandomDynamics(rng, T, dX, dU);
  p.cost = RandomCost(rng, T, dX, dU);
  p.anchor = RandomPolicy(rng, T, dX, dU, 0.05);
  return p;
}

double KlOfReturnedPolicy(const Problem& p, const LinearGaussianPolicy& policy) {
  return PolicyKlDivergence(policy, p.anchor, PropagateMarginals(policy, p.dynamics));
}

class CStepSearchTest : public ::testing::TestWithParam<DualSearchMethod> {
 protected:
  CStepOptions Options() const {
    CStepOptions options = gps::testing::DefaultCStep();
    options.dual_search = GetParam();
    return options;
  }
};

// Thesis sizes (dX 13, dU 4, T 80), ε = kl_step·step_mult·T with kl_step 0.1 (thesis C.3).
TEST_P(CStepSearchTest, SatisfiesTheConstraintWhenItBinds) {
  constexpr int kT = 80, kDx = 13, kDu = 4;
  const Problem p = MakeProblem(1, kT, kDx, kDu);
  const double epsilon = KlConstraint(1.0, kT, gps::testing::DefaultStepSize());
  CStepSolver solver(kT, kDx, kDu, Options());
  LinearGaussianPolicy policy(kT, kDx, kDu);

  // The constraint binds: at the smallest η the KL is far above ε.
  CStepOptions one_shot = Options();
  one_shot.max_iterations = 1;
  CStepSolver probe(kT, kDx, kDu, one_shot);
  ASSERT_GT(probe.Solve(p.dynamics, p.cost, p.anchor, epsilon, one_shot.eta_min, &policy).kl,
            10.0 * epsilon);

  const CStepSummary s = solver.Solve(p.dynamics, p.cost, p.anchor, epsilon, 1.0, &policy);
  EXPECT_EQ(s.status, CStepStatus::kConverged) << s.BriefReport() << " / " << s.message;
  EXPECT_TRUE(s.converged);
  EXPECT_TRUE(s.IsSolutionUsable());
  EXPECT_LE(std::abs(s.kl - epsilon), 0.1 * epsilon);
  EXPECT_EQ(s.epsilon, epsilon);
  // The summary describes the returned policy, recomputed here independently of the solver.
  EXPECT_NEAR(KlOfReturnedPolicy(p, policy), s.kl, 1e-9 * s.kl);
  EXPECT_NEAR(EstimateCost(policy, p.dynamics, p.cost), s.predicted_cost,
              1e-9 * std::abs(s.predicted_cost));
  EXPECT_LT(s.predicted_cost, EstimateCost(p.anchor, p.dynamics, p.cost));
  for (int t = 0; t < kT; ++t) {
    EXPECT_TRUE(policy.cov[t] == policy.cov[t].transpose());
    EXPECT_EQ(Eigen::LLT<Eigen::MatrixXd>(policy.cov[t]).info(), Eigen::Success);
  }
}

// A looser bound can only help: the C-step's solution for ε is feasible for every larger ε, and the
// achieved KLs (within ±10 % of ε) of a doubling sequence do not overlap.
TEST_P(CStepSearchTest, LargerEpsilonNeverGivesHigherPredictedCost) {
  constexpr int kT = 20, kDx = 4, kDu = 2;
  const Problem p = MakeProblem(2, kT, kDx, kDu);
  CStepSolver solver(kT, kDx, kDu, Options());
  LinearGaussianPolicy policy(kT, kDx, kDu);
  double previous_cost = EstimateCost(p.anchor, p.dynamics, p.cost);  // ε = 0: the anchor itself
  double eta = 1.0;
  for (const double epsilon : {0.25, 0.5, 1.0, 2.0, 4.0, 8.0}) {
    const CStepSummary s = solver.Solve(p.dynamics, p.cost, p.anchor, epsilon, eta, &policy);
    ASSERT_EQ(s.status, CStepStatus::kConverged) << "eps " << epsilon << ": " << s.message;
    EXPECT_LE(s.predicted_cost, previous_cost) << "eps " << epsilon;
    previous_cost = s.predicted_cost;
    eta = s.eta;
  }
}

TEST_P(CStepSearchTest, CarriedOverEtaConvergesFaster) {
  constexpr int kT = 30, kDx = 6, kDu = 3;
  const Problem p = MakeProblem(3, kT, kDx, kDu);
  const double epsilon = 3.0;
  CStepSolver solver(kT, kDx, kDu, Options());
  LinearGaussianPolicy policy(kT, kDx, kDu);
  const CStepSummary cold = solver.Solve(p.dynamics, p.cost, p.anchor, epsilon, 1.0, &policy);
  ASSERT_EQ(cold.status, CStepStatus::kConverged);
  ASSERT_GT(cold.iterations, 1);
  // Same problem from the converged η: one evaluation.
  const CStepSummary same = solver.Solve(p.dynamics, p.cost, p.anchor, epsilon, cold.eta, &policy);
  EXPECT_EQ(same.iterations, 1);
  // The next "iteration": a perturbed cost, started cold versus warm.
  Problem next = p;
  RandomStream rng(3, "c_step/perturbation");
  for (int t = 0; t < kT; ++t) next.cost.cv[t] += testing::RandomVector(rng, kDx + kDu, 0.05);
  const CStepSummary next_cold =
      solver.Solve(next.dynamics, next.cost, next.anchor, epsilon, 1.0, &policy);
  const CStepSummary next_warm =
      solver.Solve(next.dynamics, next.cost, next.anchor, epsilon, cold.eta, &policy);
  ASSERT_EQ(next_cold.status, CStepStatus::kConverged);
  ASSERT_EQ(next_warm.status, CStepStatus::kConverged);
  EXPECT_LT(next_warm.iterations, next_cold.iterations);
}

TEST_P(CStepSearchTest, ConstraintInactiveWhenEpsilonIsHuge) {
  constexpr int kT = 10, kDx = 3, kDu = 2;
  const Problem p = MakeProblem(4, kT, kDx, kDu);
  CStepSolver solver(kT, kDx, kDu, Options());
  LinearGaussianPolicy policy(kT, kDx, kDu);
  const CStepSummary s = solver.Solve(p.dynamics, p.cost, p.anchor, 1e9, 1.0, &policy);
  EXPECT_EQ(s.status, CStepStatus::kConstraintInactive) << s.message;
  EXPECT_TRUE(s.converged);
  EXPECT_LT(s.kl, 1e9);
  EXPECT_NEAR(s.eta, solver.options().eta_min, 1e-9 * solver.options().eta_min);
}

INSTANTIATE_TEST_SUITE_P(BothSearches, CStepSearchTest,
                         ::testing::Values(DualSearchMethod::kLogBisection,
                                           DualSearchMethod::kQuadraticFit),
                         [](const ::testing::TestParamInfo<DualSearchMethod>& param_info) {
                           return param_info.param == DualSearchMethod::kLogBisection
                                      ? std::string("LogBisection")
                                      : std::string("QuadraticFit");
                         });

// The constraint in the reference's alternative form (conditional KL under the anchor's marginals).
TEST(CStepTest, AnchorMarginalsFormSatisfiesItsConstraint) {
  constexpr int kT = 20, kDx = 4, kDu = 2;
  const Problem p = MakeProblem(5, kT, kDx, kDu);
  CStepOptions options = gps::testing::DefaultCStep();
  options.kl_form = CStepKlForm::kAnchorMarginals;
  CStepSolver solver(kT, kDx, kDu, options);
  LinearGaussianPolicy policy(kT, kDx, kDu);
  const double epsilon = 2.0;
  const CStepSummary s = solver.Solve(p.dynamics, p.cost, p.anchor, epsilon, 1.0, &policy);
  ASSERT_EQ(s.status, CStepStatus::kConverged) << s.message;
  const double kl =
      PolicyKlDivergenceConditional(policy, p.anchor, PropagateMarginals(p.anchor, p.dynamics));
  EXPECT_NEAR(kl, s.kl, 1e-9 * kl);
  EXPECT_LE(std::abs(kl - epsilon), 0.1 * epsilon);
}

// For η → ∞ the surrogate cost is −log anchor(u|x) alone, whose max-entropy LQR solution is the
// anchor itself: this checks the quadratisation of the anchor term.
TEST(CStepTest, HugeEtaReproducesTheAnchor) {
  constexpr int kT = 15, kDx = 4, kDu = 2;
  const Problem p = MakeProblem(6, kT, kDx, kDu);
  CStepOptions options = gps::testing::DefaultCStep();
  options.max_iterations = 1;
  options.relative_cov_jitter = 0.0;
  CStepSolver solver(kT, kDx, kDu, options);
  LinearGaussianPolicy policy(kT, kDx, kDu);
  const CStepSummary s = solver.Solve(p.dynamics, p.cost, p.anchor, 1.0, 1e12, &policy);
  ASSERT_TRUE(s.IsSolutionUsable());
  for (int t = 0; t < kT; ++t) {
    EXPECT_TRUE(MatricesNear(policy.K[t], p.anchor.K[t], 1e-9)) << "t " << t;
    EXPECT_TRUE(MatricesNear(policy.k[t], p.anchor.k[t], 1e-9)) << "t " << t;
    EXPECT_TRUE(MatricesNear(policy.cov[t], p.anchor.cov[t], 1e-9)) << "t " << t;
  }
  EXPECT_LT(s.kl, 1e-12);
}

// A cost concave in u makes Q_uu = Cm_uu/η + … indefinite for small η: the solver must raise η.
TEST(CStepTest, NonPositiveDefiniteQuuTriggersEtaRepair) {
  constexpr int kT = 20, kDx = 4, kDu = 2;
  Problem p = MakeProblem(7, kT, kDx, kDu);
  for (int t = 0; t < kT; ++t) {
    p.cost.Cm[t].bottomRightCorner(kDu, kDu) = -0.5 * Eigen::MatrixXd::Identity(kDu, kDu);
    p.cost.Cm[t].bottomLeftCorner(kDu, kDx).setZero();
    p.cost.Cm[t].topRightCorner(kDx, kDu).setZero();
  }
  CStepSolver solver(kT, kDx, kDu, gps::testing::DefaultCStep());
  LinearGaussianPolicy policy(kT, kDx, kDu);
  const CStepSummary s = solver.Solve(p.dynamics, p.cost, p.anchor, 2.0, 1e-6, &policy);
  EXPECT_GT(s.pd_fixes, 0);
  ASSERT_TRUE(s.IsSolutionUsable()) << s.message;
  for (int t = 0; t < kT; ++t) {
    EXPECT_GT(Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd>(solver.lqr_workspace().Q_uu[t])
                  .eigenvalues()
                  .minCoeff(),
              0.0);
    EXPECT_EQ(Eigen::LLT<Eigen::MatrixXd>(policy.cov[t]).info(), Eigen::Success);
  }
}

TEST(CStepTest, HopelesslyIndefiniteCostFails) {
  constexpr int kT = 5, kDx = 2, kDu = 1;
  Problem p = MakeProblem(8, kT, kDx, kDu);
  p.cost.Cm[kT - 1](kDx, kDx) = -1e20;  // needs η > 1e20 to be PD
  CStepOptions reference_behaviour = gps::testing::DefaultCStep();
  reference_behaviour.anchor_fallback = false;
  CStepSolver solver(kT, kDx, kDu, reference_behaviour);
  LinearGaussianPolicy policy(kT, kDx, kDu);
  const CStepSummary s = solver.Solve(p.dynamics, p.cost, p.anchor, 1.0, 1.0, &policy);
  EXPECT_EQ(s.status, CStepStatus::kNonPositiveDefinite);
  EXPECT_FALSE(s.IsSolutionUsable());
  EXPECT_FALSE(s.converged);
  EXPECT_GE(s.eta, solver.options().eta_max);
  EXPECT_FALSE(s.message.empty());
}

// The default: the η → ∞ limit of the C-step, the anchor itself, is returned (KL 0, feasible).
TEST(CStepTest, HopelesslyIndefiniteCostFallsBackToTheAnchor) {
  constexpr int kT = 5, kDx = 2, kDu = 1;
  Problem p = MakeProblem(8, kT, kDx, kDu);
  p.cost.Cm[kT - 1](kDx, kDx) = -1e20;
  CStepSolver solver(kT, kDx, kDu, gps::testing::DefaultCStep());
  LinearGaussianPolicy policy(kT, kDx, kDu);
  const CStepSummary s = solver.Solve(p.dynamics, p.cost, p.anchor, 1.0, 1.0, &policy);
  EXPECT_EQ(s.status, CStepStatus::kAnchorFallback);
  EXPECT_TRUE(s.IsSolutionUsable());
  EXPECT_FALSE(s.converged);
  EXPECT_EQ(s.kl, 0.0);
  EXPECT_GE(s.eta, solver.options().eta_max);
  for (int t = 0; t < kT; ++t) {
    EXPECT_EQ(policy.K[t], p.anchor.K[t]);
    EXPECT_EQ(policy.k[t], p.anchor.k[t]);
    EXPECT_EQ(policy.cov[t], p.anchor.cov[t]);
  }
  EXPECT_DOUBLE_EQ(s.predicted_cost, EstimateCost(p.anchor, p.dynamics, p.cost));
}

TEST(CStepTest, NanDynamicsHasItsOwnStatus) {
  constexpr int kT = 8, kDx = 3, kDu = 2;
  Problem p = MakeProblem(9, kT, kDx, kDu);
  p.dynamics.F[3](1, 2) = std::numeric_limits<double>::quiet_NaN();
  CStepSolver solver(kT, kDx, kDu, gps::testing::DefaultCStep());
  LinearGaussianPolicy policy(kT, kDx, kDu);
  const CStepSummary s = solver.Solve(p.dynamics, p.cost, p.anchor, 1.0, 1.0, &policy);
  EXPECT_EQ(s.status, CStepStatus::kNanDynamics);
  EXPECT_FALSE(s.IsSolutionUsable());
  EXPECT_EQ(s.iterations, 0);
  EXPECT_STREQ(CStepStatusName(s.status), "nan_dynamics");
}

TEST(CStepTest, InvalidAnchorIsReported) {
  constexpr int kT = 8, kDx = 3, kDu = 2;
  Problem p = MakeProblem(10, kT, kDx, kDu);
  p.anchor.cov[5] << 1.0, 2.0, 2.0, 1.0;  // indefinite
  CStepSolver solver(kT, kDx, kDu, gps::testing::DefaultCStep());
  LinearGaussianPolicy policy(kT, kDx, kDu);
  const CStepSummary s = solver.Solve(p.dynamics, p.cost, p.anchor, 1.0, 1.0, &policy);
  EXPECT_EQ(s.status, CStepStatus::kInvalidInput);
  EXPECT_NE(s.message.find("t = 5"), std::string::npos) << s.message;
}

TEST(CStepTest, SameInputsGiveSameBits) {
  constexpr int kT = 20, kDx = 4, kDu = 2;
  const Problem p = MakeProblem(11, kT, kDx, kDu);
  CStepSolver a(kT, kDx, kDu, gps::testing::DefaultCStep()),
      b(kT, kDx, kDu, gps::testing::DefaultCStep());
  LinearGaussianPolicy pa(kT, kDx, kDu), pb(kT, kDx, kDu);
  const CStepSummary sa = a.Solve(p.dynamics, p.cost, p.anchor, 2.0, 1.0, &pa);
  const CStepSummary sb = b.Solve(p.dynamics, p.cost, p.anchor, 2.0, 1.0, &pb);
  EXPECT_EQ(sa.eta, sb.eta);
  EXPECT_EQ(sa.kl, sb.kl);
  for (int t = 0; t < kT; ++t) EXPECT_TRUE(pa.K[t] == pb.K[t] && pa.cov[t] == pb.cov[t]);
}

// The schema holds the defaults (mdgps::DefaultOptions); the struct's own zero state is rejected.
TEST(CStepOptionsTest, DefaultConstructedIsInvalid) {
  std::string why;
  EXPECT_FALSE(CStepOptions{}.IsValid(&why));
  EXPECT_NE(why.find("eta_min"), std::string::npos);
  EXPECT_THROW(CStepSolver(5, 2, 1, CStepOptions{}), std::invalid_argument);
}

TEST(CStepOptionsTest, DefaultsAreValidAndBadOptionsThrow) {
  std::string why;
  EXPECT_TRUE(gps::testing::DefaultCStep().IsValid(&why));
  CStepOptions bad = gps::testing::DefaultCStep();
  bad.eta_min = 10.0;
  bad.eta_max = 1.0;
  EXPECT_FALSE(bad.IsValid(&why));
  EXPECT_NE(why.find("eta_min"), std::string::npos);
  EXPECT_THROW(CStepSolver(5, 2, 1, bad), std::invalid_argument);
  bad = gps::testing::DefaultCStep();
  bad.kl_tolerance = 0.0;
  EXPECT_FALSE(bad.IsValid(nullptr));
  bad = gps::testing::DefaultCStep();
  bad.bisection_step_cap = 1.0;
  EXPECT_FALSE(bad.IsValid(nullptr));
  bad = gps::testing::DefaultCStep();
  bad.max_iterations = 0;
  EXPECT_FALSE(bad.IsValid(nullptr));
}

}  // namespace
}  // namespace gps::traj
