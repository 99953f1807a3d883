// C-step (thesis paper eqs. 9–12, algorithm 2) held to the reference's TrajOptLQRPython: the
// backward pass for a given η, the forward marginals, traj_distr_kl, estimate_cost and the dual
// search on η. Data: tests/data/reference/c_step.json (dynamics and anchor from the reference's
// own fits of dynamics.json / policy_fit.json).

#include <gtest/gtest.h>

#include <cstdio>
#include <string>
#include <vector>

#include "gps/testing/schema_defaults.h"
#include "gps/traj/c_step.h"
#include "gps/traj/marginals.h"
#include "gps/traj/policy_kl.h"
#include "reference_data.h"

namespace gps::reference {
namespace {

using traj::CStepOptions;
using traj::CStepSolver;
using traj::CStepStatus;

struct Problem {
  Json j = LoadReference("c_step.json");
  int dX = j["dX"], dU = j["dU"], T = j["T"];
  traj::LinearGaussianDynamics dynamics = Dynamics(j["dynamics"]);
  traj::QuadraticCost cost = Cost(j["cost"]);
  traj::LinearGaussianPolicy anchor = Policy(j["anchor"]);
};

// The reference's settings: no covariance jitter (gpsfarm's default adds 1e-10·tr(C)/dU·I to C_t),
// log-space bisection, [1e-8, 1e16], 50 iterations, 10 % tolerance, ν = 0.
CStepOptions ReferenceOptions() {
  CStepOptions o = gps::testing::DefaultCStep();
  o.relative_cov_jitter = 0.0;
  o.dual_search = traj::DualSearchMethod::kLogBisection;
  return o;
}

// Same recursions on identical inputs (Cholesky solves on 4 × 4 Q_uu, sums over T = 10 steps):
// measured ≤ 5e-13 relative. 1e-9 leaves room for other BLAS/compilers.
constexpr double kSameArithmetic = 1e-9;

// Per-step KL of `policy` against `anchor` under `marginals` (reference traj_distr_kl, tot=False).
Eigen::VectorXd KlPerStep(const traj::LinearGaussianPolicy& policy,
                          const traj::LinearGaussianPolicy& anchor,
                          const traj::StateActionMarginals& marginals) {
  const int T = policy.T(), dX = policy.dX(), dU = policy.dU();
  traj::GaussianScratch scratch(dX, dU);
  traj::PolicyPrecision new_precision(T, dU), anchor_precision(T, dU);
  EXPECT_EQ(traj::ComputePolicyPrecision(policy, &new_precision, &scratch), -1);
  EXPECT_EQ(traj::ComputePolicyPrecision(anchor, &anchor_precision, &scratch), -1);
  Eigen::VectorXd per_step(T);
  traj::PolicyKlDivergence(policy, new_precision, anchor, anchor_precision, marginals, &scratch,
                           &per_step);
  return per_step;
}

Eigen::VectorXd StepCosts(const traj::StateActionMarginals& marginals,
                          const traj::QuadraticCost& cost) {
  Eigen::VectorXd out(marginals.T());
  for (int t = 0; t < marginals.T(); ++t) out(t) = traj::ExpectedStepCost(marginals, cost, t);
  return out;
}

TEST(ReferenceCStepTest, BackwardForwardKlAndCostForGivenEta) {
  const Problem p;
  for (const Json& ref : p.j["backward"]) {
    const double eta = ref["eta"];
    SCOPED_TRACE(eta);
    // One dual iteration at this η is one backward pass, forward pass and KL, as the reference's
    // backward() + forward() + traj_distr_kl().
    CStepOptions options = ReferenceOptions();
    options.max_iterations = 1;
    CStepSolver solver(p.T, p.dX, p.dU, options);
    traj::LinearGaussianPolicy policy(p.T, p.dX, p.dU);
    const traj::CStepSummary summary =
        solver.Solve(p.dynamics, p.cost, p.anchor, 1e-3, eta, &policy);
    ASSERT_TRUE(summary.IsSolutionUsable());
    EXPECT_EQ(summary.pd_fixes, 0);
    EXPECT_DOUBLE_EQ(summary.eta, ref["eta_out"].get<double>());
    const traj::LinearGaussianPolicy expected = Policy(ref["policy"]);
    const Eigen::MatrixXd mu = Mat(ref["mu"]);
    const std::vector<Eigen::MatrixXd> sigma = Mats(ref["sigma"]);
    for (int t = 0; t < p.T; ++t) {
      SCOPED_TRACE(t);
      EXPECT_TRUE(MatricesNear(policy.K[t], expected.K[t], kSameArithmetic));
      EXPECT_TRUE(MatricesNear(policy.k[t], expected.k[t], kSameArithmetic));
      EXPECT_TRUE(MatricesNear(policy.cov[t], expected.cov[t], kSameArithmetic));
      EXPECT_TRUE(MatricesNear(solver.marginals().mean[t], mu.row(t).transpose(), kSameArithmetic));
      EXPECT_TRUE(MatricesNear(solver.marginals().cov[t], sigma[t], kSameArithmetic));
    }
    // KL per step (each clipped at 0) and in total; the expected cost per step (estimate_cost).
    const Eigen::VectorXd kl = Vec(ref["kl_per_step"]), step_cost = Vec(ref["cost_per_step"]);
    const Eigen::VectorXd kl_steps = KlPerStep(policy, p.anchor, solver.marginals());
    const Eigen::VectorXd cost_steps = StepCosts(solver.marginals(), p.cost);
    EXPECT_TRUE(MatricesNear(kl_steps, kl, kSameArithmetic));
    EXPECT_NEAR(summary.kl, kl.sum(), kSameArithmetic * kl.sum());
    EXPECT_TRUE(MatricesNear(cost_steps, step_cost, kSameArithmetic));
    EXPECT_NEAR(summary.predicted_cost, step_cost.sum(), kSameArithmetic * step_cost.sum());

    const std::string at = " (eta " + std::to_string(eta) + ")";
    ReportSteps("backward K_t" + at, policy.K, expected.K);
    ReportSteps("backward C_t" + at, policy.cov, expected.cov);
    ReportSteps("forward Sigma_t" + at, solver.marginals().cov, sigma);
    Report("KL per step" + at, kl_steps, kl);
    Report("expected cost per step" + at, cost_steps, step_cost);
  }
}

TEST(ReferenceCStepTest, EstimateCostOfTheAnchor) {
  // estimate_cost of a policy the C-step did not produce (the step-size rule's use).
  const Problem p;
  const traj::StateActionMarginals marginals = traj::PropagateMarginals(p.anchor, p.dynamics);
  const Eigen::VectorXd expected = Vec(p.j["anchor_cost_per_step"]);
  EXPECT_TRUE(MatricesNear(StepCosts(marginals, p.cost), expected, kSameArithmetic));
  EXPECT_NEAR(traj::EstimateCost(p.anchor, p.dynamics, p.cost), expected.sum(),
              kSameArithmetic * expected.sum());
  Report("estimate_cost(anchor) per step", StepCosts(marginals, p.cost), expected);
}

TEST(ReferenceCStepTest, DualSearchMatchesReference) {
  // The whole dual search: the same bisection visits the same η sequence, so the final η, KL and
  // controller (K, k, C) agree to rounding (measured ≤ 3e-13).
  const Problem p;
  CStepSolver solver(p.T, p.dX, p.dU, ReferenceOptions());
  for (const Json& ref : p.j["dual"]) {
    const double epsilon = ref["epsilon"], eta0 = ref["eta0"];
    SCOPED_TRACE(epsilon);
    traj::LinearGaussianPolicy policy(p.T, p.dX, p.dU);
    const traj::CStepSummary summary =
        solver.Solve(p.dynamics, p.cost, p.anchor, epsilon, eta0, &policy);
    EXPECT_EQ(summary.status, CStepStatus::kConverged);
    const double eta = ref["eta"], kl = ref["kl"];
    EXPECT_NEAR(summary.eta, eta, kSameArithmetic * eta);
    EXPECT_NEAR(summary.kl, kl, kSameArithmetic * kl);
    const traj::LinearGaussianPolicy expected = Policy(ref["policy"]);
    for (int t = 0; t < p.T; ++t) {
      SCOPED_TRACE(t);
      EXPECT_TRUE(MatricesNear(policy.K[t], expected.K[t], kSameArithmetic));
      EXPECT_TRUE(MatricesNear(policy.k[t], expected.k[t], kSameArithmetic));
      EXPECT_TRUE(MatricesNear(policy.cov[t], expected.cov[t], kSameArithmetic));
    }
    std::printf(
        "[ measured ] dual eps %-6g eta %.6g (ref %.6g)  KL %.6g (ref %.6g), %d iterations\n",
        epsilon, summary.eta, eta, summary.kl, kl, summary.iterations);
    ReportSteps("dual K_t (eps " + std::to_string(epsilon) + ")", policy.K, expected.K);
    const std::vector<Eigen::MatrixXd> k(policy.k.begin(), policy.k.end()),
        expected_k(expected.k.begin(), expected.k.end());
    ReportSteps("dual k_t (eps " + std::to_string(epsilon) + ")", k, expected_k);
  }
}

}  // namespace
}  // namespace gps::reference
