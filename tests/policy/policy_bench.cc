// Timing of the S-step and of batched evaluation at the default sizes (13 → 200 → 100 → 4,
// batch 25, 4 conditions · 5 samples · 80 steps = 1600 rows), and a comparison of the two weight
// initialisations on a linear target. Prints a table; not run by ctest.

#include <time.h>
#include <cmath>
#include <cstdio>

#include <Eigen/Core>

#include "gps/base/random.h"
#include "gps/policy/global_policy.h"
#include "gps/testing/schema_defaults.h"

namespace {

using gps::RandomStream;
using namespace gps::policy;

// Thread CPU time: the machine is shared, so wall time overstates the cost under load.
double CpuSeconds() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

PolicyTrainingSet MakeLinearData(int rows, RandomStream& stream) {
  PolicyTrainingSet data(13, 4, rows);
  Eigen::VectorXd stddev(13), mean(13);
  for (int j = 0; j < 13; ++j) {
    stddev(j) = std::pow(10.0, stream.Uniform(-1.0, 1.0));
    mean(j) = 3.0 * stream.Normal();
  }
  Eigen::MatrixXd K(4, 13);
  stream.FillNormal(K);
  K = K / std::sqrt(13.0) * stddev.cwiseMax(1.0).cwiseInverse().asDiagonal();
  Eigen::VectorXd k(4), z(13);
  stream.FillNormal(k);
  for (int i = 0; i < rows; ++i) {
    stream.FillNormal(z);
    data.states.col(i) = mean + stddev.cwiseProduct(z);
    data.target_means.col(i) = K * data.states.col(i) + k;
    Eigen::MatrixXd G(4, 4);
    stream.FillNormal(G);
    data.precision(i) = G * G.transpose() / 4.0 + 0.05 * Eigen::MatrixXd::Identity(4, 4);
  }
  return data;
}

double RelativeError(const GlobalPolicy& policy, const PolicyTrainingSet& data) {
  PolicyWorkspace ws = policy.MakeWorkspace(400);
  Eigen::MatrixXd means(4, data.rows());
  policy.Means(data.states, means, ws);
  const Eigen::VectorXd centre = data.target_means.rowwise().mean();
  return std::sqrt((means - data.target_means).squaredNorm() /
                   (data.target_means.colwise() - centre).squaredNorm());
}

}  // namespace

int main() {
  RandomStream data_stream(1, "bench/data");
  const PolicyTrainingSet data = MakeLinearData(4 * 5 * 80, data_stream);

  std::printf("%-44s %12s\n", "operation (default sizes)", "CPU time");
  {
    GlobalPolicyOptions options = gps::testing::DefaultGlobalPolicy();
    RandomStream init(2, "bench/init"), shuffle(3, "bench/shuffle");
    GlobalPolicy policy(13, 4, options, init);
    policy.Fit(data, shuffle);  // warm-up (also freezes normalisation)
    const int repeats = 5;
    const double start = CpuSeconds();
    for (int r = 0; r < repeats; ++r) policy.Fit(data, shuffle);
    const double per_fit = (CpuSeconds() - start) / repeats;
    std::printf("%-44s %9.1f ms\n", "S-step: 1000 minibatch steps of 25 (1600 rows)",
                1e3 * per_fit);
    std::printf("%-44s %9.1f us\n", "  per minibatch step", 1e6 * per_fit / options.iterations);
    std::printf("%-44s %9.2f s\n", "  x 50 MD-GPS iterations", 50 * per_fit);

    PolicyWorkspace ws = policy.MakeWorkspace(kEvaluationChunk);
    Eigen::MatrixXd means(4, data.rows());
    const int evaluations = 200;
    const double eval_start = CpuSeconds();
    for (int r = 0; r < evaluations; ++r) policy.Means(data.states, means, ws);
    const double per_eval = (CpuSeconds() - eval_start) / evaluations;
    std::printf("%-44s %9.1f us\n", "Means of 4*5*80 = 1600 states (chunks of 400)",
                1e6 * per_eval);

    PolicyWorkspace single = policy.MakeWorkspace(1);
    Eigen::VectorXd u(4), xi = Eigen::VectorXd::Zero(4);
    const int acts = 20000;
    const double act_start = CpuSeconds();
    for (int r = 0; r < acts; ++r) policy.Act(data.states.col(r % data.rows()), xi, u, single);
    std::printf("%-44s %9.2f us\n", "Act (one state)", 1e6 * (CpuSeconds() - act_start) / acts);
  }

  // A nonlinear target on the same states: u = 2 tanh(K x + k) + 0.5 sin(x_0 / s_0).
  PolicyTrainingSet nonlinear = data;
  for (int i = 0; i < data.rows(); ++i) {
    nonlinear.target_means.col(i) =
        2.0 * data.target_means.col(i).array().tanh() + 0.5 * std::sin(data.states(0, i));
  }
  for (const PolicyTrainingSet* set : {&data, static_cast<const PolicyTrainingSet*>(&nonlinear)}) {
    std::printf("\n%s target\n%-22s %-10s %14s %14s %14s\n", set == &data ? "linear" : "nonlinear",
                "init", "fit", "data loss", "rel. error", "loss after");
    for (MlpInit scheme : {MlpInit::kHeElu, MlpInit::kReferenceNormal}) {
      GlobalPolicyOptions options = gps::testing::DefaultGlobalPolicy();
      options.init = scheme;
      RandomStream init(4, "bench/init"), shuffle(5, "bench/shuffle");
      GlobalPolicy policy(13, 4, options, init);
      for (int fit = 1; fit <= 5; ++fit) {
        const SStepSummary summary = policy.Fit(*set, shuffle);
        std::printf("%-22s %-10d %14.5f %14.4f %14.5f\n",
                    scheme == MlpInit::kHeElu ? "He (ELU) / LeCun out" : "N(0, 0.01^2)", fit,
                    summary.data_loss_after, RelativeError(policy, *set), summary.loss_after);
      }
    }
  }
  return 0;
}
