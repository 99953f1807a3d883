// Timing of the dynamics library at the thesis sizes (dX = 13, dU = 4, T = 80, N = 5, M = 4
// conditions, buffers of 10 trajectories): GMM refits, dynamics fits and policy fits.
// Prints a table of CPU time (this process, so other load on the machine inflates it less than
// wall time); not run by ctest.

#include <cstdio>
#include <ctime>
#include <vector>

#include "gps/dynamics/dynamics_fit.h"
#include "gps/dynamics/policy_fit.h"
#include "gps/testing/schema_defaults.h"
#include "test_systems.h"

namespace {

// Process CPU time in milliseconds.
double CpuMs() {
  timespec ts;
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return 1e3 * static_cast<double>(ts.tv_sec) + 1e-6 * static_cast<double>(ts.tv_nsec);
}

}  // namespace

int main() {
  using namespace gps;
  using namespace gps::dynamics;
  namespace dtest = gps::dynamics::testing;
  const int dX = 13, dU = 4, T = 80, N = 5, M = 4, iterations = 5;
  RandomStream system_rng(1, "bench system");
  const auto sys = dtest::MakeSystem(dX, dU, 0.01, &system_rng);
  RandomStream rng(1, "bench samples");
  const Eigen::MatrixXd K_policy = 0.3 * dtest::NormalMatrix(&rng, dU, dX);
  const PolicyMeanFunction policy = [&](const Eigen::Ref<const Eigen::MatrixXd>& x,
                                        Eigen::Ref<Eigen::MatrixXd> u) {
    u = x * K_policy.transpose();
  };
  const Eigen::MatrixXd network_cov = 0.1 * Eigen::MatrixXd::Identity(dU, dU);

  std::vector<DynamicsPriorGmm> dyn_priors;
  std::vector<PolicyPriorGmm> pol_priors;
  for (int m = 0; m < M; ++m) {
    dyn_priors.emplace_back(dX, dU, gps::testing::DefaultGmmPrior(),
                            RandomStream(m, "dynamics prior"));
    pol_priors.emplace_back(dX, dU, gps::testing::DefaultGmmPrior(), PolicySampleMode::kAdd,
                            RandomStream(m, "policy prior"));
    dyn_priors[m].Update(dtest::Simulate(sys, 10, T, &rng));  // pre-training: buffer full
    pol_priors[m].Update(dtest::Simulate(sys, 10, T, &rng).X, policy);
  }
  DynamicsFitter dyn_fitter(T, dX, dU, gps::testing::DefaultDynamicsFit());
  PolicyFitter pol_fitter(T, dX, dU, gps::testing::DefaultPolicyFit());
  traj::LinearGaussianDynamics dyn(T, dX, dU);
  traj::LinearGaussianPolicy pol(T, dX, dU);

  double dyn_gmm = 0, dyn_fit = 0, pol_gmm = 0, pol_fit = 0;
  int dyn_em_iterations = 0, pol_em_iterations = 0;
  double dyn_evaluated = 0, pol_evaluated = 0;  // share of full Mahalanobis evaluations
  for (int it = 0; it < iterations; ++it) {
    for (int m = 0; m < M; ++m) {
      const traj::TrajectorySamples samples = dtest::Simulate(sys, N, T, &rng);
      const double t0 = CpuMs();
      const EmSummary dyn_summary = dyn_priors[m].Update(samples);
      dyn_em_iterations += dyn_summary.iterations;
      dyn_evaluated += dyn_summary.evaluated_fraction;
      const double t1 = CpuMs();
      dyn_fitter.Fit(samples, &dyn_priors[m], &dyn);
      const double t2 = CpuMs();
      traj::TrajectorySamples means = samples;
      for (int n = 0; n < N; ++n) policy(samples.X[n], means.U[n]);
      const double t3 = CpuMs();
      const EmSummary pol_summary = pol_priors[m].Update(samples.X, policy);
      pol_em_iterations += pol_summary.iterations;
      pol_evaluated += pol_summary.evaluated_fraction;
      const double t4 = CpuMs();
      pol_fitter.Fit(means, network_cov, &pol_priors[m], &pol);
      const double t5 = CpuMs();
      dyn_gmm += t1 - t0;
      dyn_fit += t2 - t1;
      pol_gmm += t4 - t3;
      pol_fit += t5 - t4;
    }
  }
  const double per = 1.0 / (iterations * M);
  std::printf(
      "sizes: dX %d dU %d T %d N %d, buffer 10, dynamics GMM K %d (D %d, %d points),\n"
      "       policy GMM K %d (D %d, %d points)\n",
      dX, dU, T, N, dyn_priors[0].gmm().num_clusters(), 2 * dX + dU,
      dyn_priors[0].gmm().num_points(), pol_priors[0].gmm().num_clusters(), dX + dU,
      pol_priors[0].gmm().num_points());
  std::printf("%-36s %12s\n", "step (per condition)", "CPU [ms]");
  std::printf("%-36s %12.2f  (EM iterations %.1f, pairs evaluated %.3f)\n",
              "dynamics prior GMM refit", dyn_gmm * per, dyn_em_iterations * per,
              dyn_evaluated * per);
  std::printf("%-36s %12.2f\n", "dynamics fit (T-1 steps, prior)", dyn_fit * per);
  std::printf("%-36s %12.2f  (EM iterations %.1f, pairs evaluated %.3f)\n",
              "policy prior GMM refit", pol_gmm * per, pol_em_iterations * per,
              pol_evaluated * per);
  std::printf("%-36s %12.2f\n", "policy fit (T steps, prior)", pol_fit * per);
  std::printf("%-36s %12.2f\n", "all 4 conditions, one iteration",
              (dyn_gmm + dyn_fit + pol_gmm + pol_fit) / iterations);
  return 0;
}
