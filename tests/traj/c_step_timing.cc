// Timing of one full C-step (dual search included) at the thesis sizes dX 13, dU 4, T 80.
// Not a test: prints a table. Build target traj_c_step_timing (with GPS_BUILD_BENCHMARKS).

#include <chrono>
#include <cstdio>

#include "gps/testing/schema_defaults.h"
#include "gps/traj/c_step.h"
#include "gps/traj/step_size.h"
#include "traj_test_problems.h"

int main() {
  using namespace gps::traj;
  constexpr int kT = 80, kDx = 13, kDu = 4, kRepeats = 20;
  std::printf("%-14s %4s %8s %10s %8s %12s %14s\n", "search", "seed", "eps", "iterations", "pd_fix",
              "ms/C-step", "ms/iteration");
  for (const DualSearchMethod method :
       {DualSearchMethod::kLogBisection, DualSearchMethod::kQuadraticFit}) {
    for (std::uint64_t seed = 1; seed <= 3; ++seed) {
      gps::RandomStream rng(seed, "c_step/problem");
      const LinearGaussianDynamics dynamics = testing::RandomDynamics(rng, kT, kDx, kDu);
      const QuadraticCost cost = testing::RandomCost(rng, kT, kDx, kDu);
      const LinearGaussianPolicy anchor = testing::RandomPolicy(rng, kT, kDx, kDu, 0.05);
      CStepOptions options = gps::testing::DefaultCStep();
      options.dual_search = method;
      CStepSolver solver(kT, kDx, kDu, options);
      LinearGaussianPolicy policy(kT, kDx, kDu);
      const double epsilon = KlConstraint(1.0, kT, gps::testing::DefaultStepSize());
      CStepSummary summary =
          solver.Solve(dynamics, cost, anchor, epsilon, 1.0, &policy);  // warm-up
      const auto start = std::chrono::steady_clock::now();
      for (int r = 0; r < kRepeats; ++r) {
        summary = solver.Solve(dynamics, cost, anchor, epsilon, 1.0, &policy);
      }
      const double ms =
          std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start)
              .count() /
          kRepeats;
      std::printf("%-14s %4llu %8.2f %10d %8d %12.3f %14.4f   %s\n",
                  method == DualSearchMethod::kLogBisection ? "log_bisection" : "quadratic_fit",
                  static_cast<unsigned long long>(seed), epsilon, summary.iterations,
                  summary.pd_fixes, ms, ms / summary.iterations, CStepStatusName(summary.status));
    }
  }
  return 0;
}
