// The C-step's inner loops (backward pass, forward propagation, precisions, KL, expected cost) do
// not allocate after warm-up (Drake LimitMalloc idea). Eigen allocates through std::malloc and the
// standard operator new ends in malloc too, so this binary interposes malloc/calloc/realloc and
// counts calls while a guard is active (glibc: the real functions are __libc_*).

#include <gtest/gtest.h>

#include <cstddef>

#include "gps/testing/schema_defaults.h"
#include "gps/traj/c_step.h"
#include "gps/traj/lqr.h"
#include "gps/traj/marginals.h"
#include "gps/traj/policy_kl.h"
#include "traj_test_problems.h"

// After Eigen: it replaces the allocation functions Eigen's headers declare.
#include "gps/testing/allocation_counter.h"

namespace gps::traj {
namespace {

using gps::testing::AllocationCounter;

TEST(AllocationTest, CounterSeesEigenAllocations) {  // the probe itself works
  long seen = 0;
  {
    AllocationCounter counter;
    Eigen::MatrixXd m(20, 20);
    m.setZero();
    seen = counter.count();
  }
  EXPECT_GE(seen, 1);
}

TEST(AllocationTest, InnerLoopsDoNotAllocateAfterWarmUp) {
  constexpr int kT = 80, kDx = 13, kDu = 4;
  RandomStream rng(1, "allocation/problem");
  const LinearGaussianDynamics dynamics = testing::RandomDynamics(rng, kT, kDx, kDu);
  const QuadraticCost cost = testing::RandomCost(rng, kT, kDx, kDu);
  const LinearGaussianPolicy anchor = testing::RandomPolicy(rng, kT, kDx, kDu, 0.05);

  LqrWorkspace lqr(kT, kDx, kDu);
  GaussianScratch scratch(kDx, kDu);
  StateActionMarginals marginals(kT, kDx, kDu);
  PolicyPrecision precision(kT, kDu), anchor_precision(kT, kDu);
  LinearGaussianPolicy policy(kT, kDx, kDu);
  Eigen::VectorXd per_step(kT);
  ASSERT_TRUE(LqrBackwardPass(dynamics, cost, 1e-10, &lqr, &policy).success);  // warm-up

  long allocations = 0;
  {
    AllocationCounter counter;
    const bool ok = LqrBackwardPass(dynamics, cost, 1e-10, &lqr, &policy).success &&
                    ComputePolicyPrecision(policy, &precision, &scratch) < 0 &&
                    ComputePolicyPrecision(anchor, &anchor_precision, &scratch) < 0;
    PropagateMarginals(policy, dynamics, &marginals, &scratch);
    const double kl = PolicyKlDivergence(policy, precision, anchor, anchor_precision, marginals,
                                         &scratch, &per_step) +
                      PolicyKlDivergenceConditional(policy, precision, anchor, anchor_precision,
                                                    marginals, &scratch, &per_step);
    const double expected_cost = ExpectedCost(marginals, cost);
    allocations = counter.count();
    ASSERT_TRUE(ok && kl > 0.0 && std::isfinite(expected_cost));
  }
  EXPECT_EQ(allocations, 0);
}

// A whole C-step allocates only for its summary message, however many dual iterations it runs.
TEST(AllocationTest, CStepAllocationsDoNotGrowWithIterations) {
  constexpr int kT = 80, kDx = 13, kDu = 4;
  RandomStream rng(2, "allocation/problem");
  const LinearGaussianDynamics dynamics = testing::RandomDynamics(rng, kT, kDx, kDu);
  const QuadraticCost cost = testing::RandomCost(rng, kT, kDx, kDu);
  const LinearGaussianPolicy anchor = testing::RandomPolicy(rng, kT, kDx, kDu, 0.05);
  CStepSolver solver(kT, kDx, kDu, gps::testing::DefaultCStep());
  LinearGaussianPolicy policy(kT, kDx, kDu);
  solver.Solve(dynamics, cost, anchor, 8.0, 1.0, &policy);  // warm-up

  auto count_solve = [&](double initial_eta, CStepSummary* summary) {
    AllocationCounter counter;
    *summary = solver.Solve(dynamics, cost, anchor, 8.0, initial_eta, &policy);
    return counter.count();
  };
  CStepSummary converged, far_start;
  const long reference = count_solve(1.0, &converged);
  const long one_step = count_solve(converged.eta, &converged);  // warm η: 1 iteration
  const long many_steps = count_solve(1e6, &far_start);          // far start: many iterations
  ASSERT_EQ(converged.iterations, 1);
  ASSERT_GE(far_start.iterations, 5);
  EXPECT_EQ(one_step, many_steps);
  EXPECT_EQ(reference, many_steps);
  EXPECT_LE(many_steps, 2) << "only the summary message may allocate";
}

}  // namespace
}  // namespace gps::traj
