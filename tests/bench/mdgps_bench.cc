// MD-GPS run benchmark: wall time of every phase per iteration, and of a whole run.
// Usage: mdgps_bench [iterations = 50] [gains = thesis|smooth] [seed = 1]
// Prints one row per iteration (seconds per phase, median sample cost, unstable samples) and the
// total. The run is RQ-CTRL (the defaults) with the chosen demonstrator gain set.

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "gps/mdgps/mdgps.h"
#include "proto/experiment.pb.h"

int main(int argc, char** argv) {
  using gps::mdgps::Phase;
  const int iterations = argc > 1 ? std::atoi(argv[1]) : 50;
  const std::string gains = argc > 2 ? argv[2] : "smooth";
  const std::uint64_t seed = argc > 3 ? std::strtoull(argv[3], nullptr, 10) : 1;
  gps::config::ExperimentConfig config;
  config.set_iterations(iterations);
  if (gains == "thesis")
    config.mutable_demonstrator()->set_gains(gps::config::DemonstratorConfig::THESIS);
  const gps::mdgps::MdgpsOptions options = gps::mdgps::FromConfig(config);

  std::printf("MD-GPS RQ-CTRL, %s gains, seed %llu, %d iterations (M=%d, N=%d, T=%d, S-step %d)\n",
              gains.c_str(), static_cast<unsigned long long>(seed), iterations, options.conditions,
              options.samples_per_condition, options.T, options.policy.iterations);
  std::printf("%4s", "iter");
  for (int p = 0; p < gps::mdgps::kNumPhases; ++p) {
    std::printf(" %10s", gps::mdgps::PhaseName(static_cast<Phase>(p)));
  }
  // pi_var: mean variance of π_θ's closed-form covariance (trace / dU, eq. 5.25), which scales the
  // exploration noise of its samples; sub_var: the same for the sub-policies' C_t, averaged over
  // conditions and steps. Printed to watch the exploration noise, not for the timing.
  std::printf(" %10s %12s %8s %10s %10s\n", "total_s", "median_cost", "unstable", "pi_var",
              "sub_var");
  double phase_total[gps::mdgps::kNumPhases] = {};
  const auto start = std::chrono::steady_clock::now();
  gps::mdgps::MdgpsRun run(options, seed);
  const gps::mdgps::RunStatus status = run.Run([&](const gps::mdgps::IterationReport& r) {
    double total = 0.0;
    std::printf("%4d", r.iteration);
    for (int p = 0; p < gps::mdgps::kNumPhases; ++p) {
      std::printf(" %10.3f", r.seconds[p]);
      phase_total[p] += r.seconds[p];
      total += r.seconds[p];
    }
    const double dU = static_cast<double>(run.global_policy().covariance().rows());
    const double pi_var = run.global_policy().covariance().trace() / dU;
    double sub_var = 0.0;
    int terms = 0;
    for (int m = 0; m < options.conditions; ++m) {
      for (const Eigen::MatrixXd& c : run.sub_policy(m).cov) {
        sub_var += c.trace() / dU;
        ++terms;
      }
    }
    std::printf(" %10.3f %12.4g %8d %10.3g %10.3g\n", total, r.MedianSampleCost(), r.unstable_count,
                pi_var, sub_var / terms);
    std::fflush(stdout);
    return gps::mdgps::IterationAction::kContinue;
  });
  const double wall =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  std::printf(" sum");
  for (int p = 0; p < gps::mdgps::kNumPhases; ++p) std::printf(" %10.3f", phase_total[p]);
  std::printf("\nwhole run: %.2f s wall, %s\n", wall, status.ToString().c_str());
  return status.ok ? 0 : 1;
}
