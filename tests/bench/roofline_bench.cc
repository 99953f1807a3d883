// Roofline of the hot numerical kernels of one MD-GPS iteration at the thesis sweep's sizes
// (docs/algorithm.md: dX = 13, dU = 4, T = 80, M = 4 conditions × N = 5 samples; network
// 13 → 200 → 100 → 4 ELU, S-step minibatches of B = 25 over R = M·N·T = 1600 rows, 1000 Adam
// steps; priors of 10 buffered trajectories, K = points / 20 clusters). For each kernel: the
// FLOPs from its sizes (formula beside each), the time per call (median and minimum of the
// repeats: the machine is shared, the minimum is the figure with the least interference), the
// GFLOP/s at the minimum time, and its share of one core's peak, measured per x86-64 level by the
// multiply-add loops of roofline_peak.cc. The network kernels are timed at every compute level
// this CPU can run (gps/base/compute_level.h); everything else runs at the baseline.
// Times are the thread's CPU time (CLOCK_THREAD_CPUTIME_ID), not wall time: on a machine shared
// with other builds the process is descheduled for part of every repeat, which wall time would
// count. Cache and memory interference from the other processes remain; the minimum limits them.
//
// usage: roofline_bench [--repeats R] (default 7)

#include <algorithm>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <fstream>
#include <functional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "gps/base/compute_level.h"
#include "gps/base/random.h"
#include "gps/dynamics/dynamics_fit.h"
#include "gps/dynamics/gmm.h"
#include "gps/policy/global_policy.h"
#include "gps/policy/mlp.h"
#include "gps/testing/schema_defaults.h"
#include "gps/traj/linear_gaussian.h"
#include "gps/traj/lqr.h"

#if defined(GPS_BENCH_X86_PEAKS)
namespace gps::bench {
namespace sse2 {
double FlopsPerIteration();
double MultiplyAddLoop(long iterations, double seed);
}  // namespace sse2
namespace x86_64_v3 {
double FlopsPerIteration();
double MultiplyAddLoop(long iterations, double seed);
}  // namespace x86_64_v3
namespace x86_64_v4 {
double FlopsPerIteration();
double MultiplyAddLoop(long iterations, double seed);
}  // namespace x86_64_v4
}  // namespace gps::bench
#endif

namespace {

using gps::ComputeLevel;
using gps::RandomStream;
double ThreadSeconds() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

volatile double g_sink = 0.0;  // keeps results observable

struct Timing {
  double median_s = 0.0, min_s = 0.0;
};

// Calls `fn` `calls` times per repeat (after one warm-up call); seconds per call.
Timing Time(int repeats, int calls, const std::function<void()>& fn) {
  fn();
  std::vector<double> per_call;
  for (int r = 0; r < repeats; ++r) {
    const double start = ThreadSeconds();
    for (int i = 0; i < calls; ++i) fn();
    per_call.push_back((ThreadSeconds() - start) / calls);
  }
  std::sort(per_call.begin(), per_call.end());
  return {per_call[per_call.size() / 2], per_call.front()};
}

std::string LoadAverage() {
  std::ifstream in("/proc/loadavg");
  std::string a, b, c;
  in >> a >> b >> c;
  return a + " " + b + " " + c;
}

struct Peak {
  const char* level;
  double gflops = 0.0;  // 0: not runnable on this CPU
};

std::vector<Peak> MeasurePeaks(int repeats) {
  std::vector<Peak> peaks = {{"baseline"}, {"x86-64-v3"}, {"x86-64-v4"}};
#if defined(GPS_BENCH_X86_PEAKS)
  constexpr long kIterations = 20'000'000;
  struct Loop {
    double (*flops)();
    double (*run)(long, double);
    bool runnable;
  };
  const Loop loops[] = {
      {&gps::bench::sse2::FlopsPerIteration, &gps::bench::sse2::MultiplyAddLoop, true},
      {&gps::bench::x86_64_v3::FlopsPerIteration, &gps::bench::x86_64_v3::MultiplyAddLoop,
       gps::CheckComputeLevel(ComputeLevel::kX86_64_v3).ok()},
      {&gps::bench::x86_64_v4::FlopsPerIteration, &gps::bench::x86_64_v4::MultiplyAddLoop,
       gps::CheckComputeLevel(ComputeLevel::kX86_64_v4).ok()},
  };
  for (int i = 0; i < 3; ++i) {
    if (!loops[i].runnable) continue;
    const Timing t = Time(repeats, 1, [&] { g_sink = g_sink + loops[i].run(kIterations, 1.0); });
    peaks[i].gflops = loops[i].flops() * kIterations / t.min_s * 1e-9;
  }
#else
  (void)repeats;
#endif
  return peaks;
}

struct Row {
  std::string kernel, level, sizes;
  double flops;
  Timing t;
};

void Print(const std::vector<Row>& rows, const std::vector<Peak>& peaks) {
  std::printf("\n%-34s %-10s %-28s %12s %11s %11s %8s %7s\n", "kernel", "level", "sizes",
              "MFLOP/call", "median us", "min us", "GFLOP/s", "% peak");
  for (const Row& row : rows) {
    double peak = 0.0;
    for (const Peak& p : peaks) {
      if (row.level == p.level) peak = p.gflops;
    }
    const double gflops = row.flops / row.t.min_s * 1e-9;
    char share[16] = "n/a";
    if (peak > 0.0) std::snprintf(share, sizeof(share), "%.1f", 100.0 * gflops / peak);
    std::printf("%-34s %-10s %-28s %12.4f %11.2f %11.2f %8.2f %7s\n", row.kernel.c_str(),
                row.level.c_str(), row.sizes.c_str(), row.flops * 1e-6, row.t.median_s * 1e6,
                row.t.min_s * 1e6, gflops, share);
  }
}

// ---- network (S-step) ----------------------------------------------------------------------
// Layer sizes n_0..n_3 = 13, 200, 100, 4; B columns.
// Forward:  Σ_l (2 n_l n_{l+1} B  [GEMM]  +  n_{l+1} B  [bias])  +  Σ_hidden 4 n_{l+1} B  [ELU:
//           min, max, exp counted as 1, −1 and +]
// Backward: Σ_l (2 n_{l+1} n_l B  [dW]  +  n_{l+1} B  [db])  +  Σ_{l>0} (2 n_l n_{l+1} B  [δ_{l−1}]
//           + 3 n_l B  [ELU′: min, +1, ×])
// Adam:     12 per parameter (m: 3, v: 4, θ: √, +ε, ÷, ×step, −), P = 23,304 parameters
double ForwardFlops(const std::vector<int>& n, double B) {
  double f = 0.0;
  for (std::size_t l = 0; l + 1 < n.size(); ++l) {
    f += 2.0 * n[l] * n[l + 1] * B + n[l + 1] * B;
    if (l + 2 < n.size()) f += 4.0 * n[l + 1] * B;
  }
  return f;
}
double BackwardFlops(const std::vector<int>& n, double B) {
  double f = 0.0;
  for (std::size_t l = 0; l + 1 < n.size(); ++l) {
    f += 2.0 * n[l + 1] * n[l] * B + n[l + 1] * B;
    if (l > 0) f += 2.0 * n[l] * n[l + 1] * B + 3.0 * n[l] * B;
  }
  return f;
}
// One S-step iteration (PrecisionWeightedLoss + Adam): forward + backward + Adam + the loss's
// residual and P r (B (dU + 2 dU² + 2 dU)) + weight decay (2 P gradient, 2 P ‖θ‖²).
double SStepIterationFlops(const std::vector<int>& n, double B, double P) {
  const double dU = n.back();
  return ForwardFlops(n, B) + BackwardFlops(n, B) + 12.0 * P + B * (dU + 2 * dU * dU + 2 * dU) +
         4.0 * P;
}

void NetworkRows(ComputeLevel level, int repeats, std::vector<Row>* rows) {
  const std::vector<int> sizes = gps::policy::Mlp::DefaultLayerSizes();
  RandomStream stream(1, "roofline/network");
  gps::policy::Mlp mlp(sizes);
  mlp.Initialize(gps::policy::MlpInit::kReferenceNormal, stream);
  if (!mlp.SetComputeLevel(level).ok()) return;
  const std::string name = gps::ComputeLevelName(level);
  const double P = mlp.num_parameters();
  for (int B : {25, 400}) {
    Eigen::MatrixXd inputs(13, B), G(4, B);
    stream.FillNormal(inputs);
    stream.FillNormal(G);
    gps::policy::MlpWorkspace ws = mlp.MakeWorkspace(B);
    Eigen::VectorXd gradient(mlp.num_parameters());
    const int calls = B == 25 ? 2000 : 100;
    const std::string what = "B = " + std::to_string(B);
    rows->push_back({"network forward", name, what, ForwardFlops(sizes, B),
                     Time(repeats, calls, [&] { mlp.Forward(inputs, ws); })});
    if (B != 25) continue;  // the S-step trains on B = 25; B = 400 is the evaluation chunk
    mlp.Forward(inputs, ws);
    rows->push_back({"network backward", name, what, BackwardFlops(sizes, B),
                     Time(repeats, calls, [&] { mlp.Backward(G, ws, gradient); })});
  }
  Eigen::VectorXd g = Eigen::VectorXd::Constant(mlp.num_parameters(), 1e-3);
  Eigen::VectorXd m = Eigen::VectorXd::Zero(mlp.num_parameters());
  Eigen::VectorXd v = Eigen::VectorXd::Zero(mlp.num_parameters());
  rows->push_back({"Adam update", name, "P = 23304", 12.0 * P,
                   Time(repeats, 2000, [&] { mlp.AdamUpdate(g, 0.9, 0.999, 1e-9, 1e-8, m, v); })});

  // The whole S-step as MD-GPS runs it: R = 1600 rows, 1000 Adam steps on B = 25.
  gps::policy::PolicyTrainingSet data(13, 4, 1600);
  stream.FillNormal(data.states);
  stream.FillNormal(data.target_means);
  for (int i = 0; i < data.rows(); ++i) data.precision(i) = Eigen::MatrixXd::Identity(4, 4);
  gps::policy::GlobalPolicyOptions options = gps::testing::DefaultGlobalPolicy();
  options.compute_level = level;
  RandomStream init(2, "roofline/policy"), shuffle(2, "roofline/shuffle");
  gps::policy::GlobalPolicy policy(13, 4, options, init);
  // Fit's two DataLoss passes: 2 × forward of 1600 rows in chunks of 400, plus the loss.
  const double fit_flops =
      options.iterations * SStepIterationFlops(sizes, 25, P) + 2.0 * 4.0 * ForwardFlops(sizes, 400);
  rows->push_back({"S-step (GlobalPolicy::Fit)", name, "R = 1600, 1000 x B = 25", fit_flops,
                   Time(std::max(3, repeats / 2), 1, [&] { policy.Fit(data, shuffle); })});
}

// ---- priors, NIW fit, C-step (baseline) -----------------------------------------------------
// Synthetic trajectories of a stable linear system x_{t+1} = A x_t + B u_t + noise.
gps::traj::TrajectorySamples Trajectories(int N, int T, RandomStream& stream) {
  gps::traj::TrajectorySamples s(N, T, 13, 4);
  Eigen::MatrixXd A = Eigen::MatrixXd::Identity(13, 13), Bm(13, 4);
  Eigen::MatrixXd noise(13, 13);
  stream.FillNormal(noise);
  A += 0.03 * noise;
  stream.FillNormal(Bm);
  Bm *= 0.05;
  for (int n = 0; n < N; ++n) {
    Eigen::VectorXd x(13), u(4), w(13);
    stream.FillNormal(x);
    for (int t = 0; t < T; ++t) {
      stream.FillNormal(u);
      stream.FillNormal(w);
      s.X[n].row(t) = x.transpose();
      s.U[n].row(t) = u.transpose();
      x = A * x + Bm * u + 0.01 * w;
    }
  }
  return s;
}

// GMM EM iteration, dense equivalent (every (point, cluster) pair; the E-step prunes most pairs
// once the clusters have settled, see gps/dynamics/gmm.h):
//   E: N K (D² [triangular solve] + 3 D [difference, squared norm])
//   M: K (N (2 D [mean] + 2 D² [scatter]) + D³/3 [Cholesky])
double EmIterationFlops(double N, double K, double D) {
  return N * K * (D * D + 3 * D) + K * (N * (2 * D + 2 * D * D) + D * D * D / 3);
}
double EStepFlops(double N, double K, double D) { return N * K * (D * D + 3 * D); }

void GmmRows(const char* name, int D, const Eigen::MatrixXd& points, int repeats,
             std::vector<Row>* rows) {
  const int N = static_cast<int>(points.cols());
  const int K = std::max(2, std::min(1000, N / 20));
  gps::dynamics::GmmOptions options = gps::testing::DefaultGmm();
  gps::dynamics::Gmm gmm(options, RandomStream(3, "roofline/gmm"));
  gmm.Update(points, K);  // converge first: MD-GPS refits warm
  gps::dynamics::GmmOptions one = options;
  one.em_max_iterations = 1;
  one.em_tolerance = 0.0;
  gps::dynamics::Gmm warm(one, RandomStream(3, "roofline/gmm"));
  warm.SetParameters(gmm.log_weights(), gmm.means(), gmm.covariances(), N);
  double fraction = 0.0;
  const Timing em =
      Time(repeats, 20, [&] { fraction = warm.Update(points, K).evaluated_fraction; });
  char sizes[64];
  std::snprintf(sizes, sizeof(sizes), "D=%d N=%d K=%d", D, N, K);
  char label[64];
  std::snprintf(label, sizeof(label), "%s EM iter (%.0f%% pairs)", name, 100.0 * fraction);
  rows->push_back({label, "baseline", sizes, EmIterationFlops(N, K, D), em});
  gps::dynamics::GmmInferenceWorkspace ws;
  Eigen::VectorXd log_density(N);
  std::snprintf(label, sizeof(label), "%s E-step, dense", name);
  rows->push_back({label, "baseline", sizes, EStepFlops(N, K, D),
                   Time(repeats, 20, [&] { gmm.LogDensity(points, &ws, log_density); })});
}

// NIW fit per step t (one condition, N = 5 samples, D = 30, dA = 17, dB = 13, K clusters):
//   prior: N K (D² + 3 D) [responsibilities] + K (2 D + 3 D²) [μ0, Φ]
//   fit:   N (D + 2 D²) [mean, scatter] + 2 D²
//   condition: dA³/3 + 2 dA² dB [gain solve] + 2 dA dB² [Schur] + dB³/3 [SPD check]
double NiwStepFlops(double N, double K, double D, double dA, double dB) {
  return N * K * (D * D + 3 * D) + K * (2 * D + 3 * D * D) + N * (D + 2 * D * D) + 2 * D * D +
         dA * dA * dA / 3 + 2 * dA * dA * dB + 2 * dA * dB * dB + dB * dB * dB / 3;
}

// LQR backward step (dX = 13, dU = 4, n = dX + dU):
//   Fᵀ V: 2 n dX²;  Q += Fᵀ V F: 2 n² dX;  q: 2 n dX;  Cholesky of Q_uu: dU³/3;
//   K, k: 2 dU² (dX + 1);  V_xx, V_x: 2 dX² dU + 2 dX dU;  C = Q_uu⁻¹: dU³
double LqrStepFlops(double dX, double dU) {
  const double n = dX + dU;
  return 2 * n * dX * dX + 2 * n * n * dX + 2 * n * dX + dU * dU * dU / 3 + 2 * dU * dU * (dX + 1) +
         2 * dX * dX * dU + 2 * dX * dU + dU * dU * dU;
}

void BaselineRows(int repeats, std::vector<Row>* rows) {
  RandomStream stream(4, "roofline/data");
  const int T = 80;
  // Dynamics prior: 10 trajectories, points [x_t; u_t; x_{t+1}], D = 30.
  const gps::traj::TrajectorySamples buffer = Trajectories(10, T, stream);
  Eigen::MatrixXd transitions(30, 10 * (T - 1)), state_actions(17, 10 * T);
  for (int n = 0; n < 10; ++n) {
    for (int t = 0; t < T; ++t) {
      state_actions.col(n * T + t) << buffer.X[n].row(t).transpose(),
          buffer.U[n].row(t).transpose();
      if (t + 1 < T) {
        transitions.col(n * (T - 1) + t) << buffer.X[n].row(t).transpose(),
            buffer.U[n].row(t).transpose(), buffer.X[n].row(t + 1).transpose();
      }
    }
  }
  GmmRows("dynamics prior", 30, transitions, repeats, rows);
  GmmRows("policy prior", 17, state_actions, repeats, rows);

  // NIW fit of one condition's dynamics (5 samples, 79 steps) with the GMM prior.
  gps::dynamics::GmmPriorOptions prior_options = gps::testing::DefaultGmmPrior();
  gps::dynamics::DynamicsPriorGmm prior(13, 4, prior_options, RandomStream(5, "roofline/prior"));
  prior.Update(Trajectories(5, T, stream));
  prior.Update(Trajectories(5, T, stream));
  const gps::traj::TrajectorySamples samples = Trajectories(5, T, stream);
  gps::dynamics::DynamicsFitter fitter(T, 13, 4, gps::testing::DefaultDynamicsFit());
  gps::traj::LinearGaussianDynamics dynamics(T, 13, 4);
  const int K = prior.gmm().num_clusters();
  rows->push_back({"NIW dynamics fit (1 condition)", "baseline",
                   "T-1=79 x (N=5, D=30, K=" + std::to_string(K) + ")",
                   (T - 1) * NiwStepFlops(5, K, 30, 17, 13),
                   Time(repeats, 20, [&] { fitter.Fit(samples, &prior, &dynamics); })});

  // C-step backward pass on the fitted dynamics with a quadratic cost.
  std::vector<Eigen::MatrixXd> H(T, Eigen::MatrixXd::Identity(17, 17));
  std::vector<Eigen::VectorXd> h(T, Eigen::VectorXd::Zero(17));
  for (auto& g : h) stream.FillNormal(g);
  gps::traj::LqrWorkspace lqr_ws(T, 13, 4);
  gps::traj::LinearGaussianPolicy policy(T, 13, 4);
  rows->push_back(
      {"C-step LQR backward pass", "baseline", "T=80 dX=13 dU=4", T * LqrStepFlops(13, 4),
       Time(repeats, 200, [&] {
         g_sink = g_sink +
                  gps::traj::LqrBackwardPass(dynamics, H, h, 1e-10, &lqr_ws, &policy).failed_step;
       })});
}

// Determinism across processes and machines: θ after one S-step of a fresh policy, per level, as a
// 64-bit FNV-1a hash of its bytes. Two runs (or two machines) must print the same hashes.
void PrintChecksums() {
  std::printf("\nθ after one S-step from a fresh policy (FNV-1a of the bytes):\n");
  for (ComputeLevel level :
       {ComputeLevel::kBaseline, ComputeLevel::kX86_64_v3, ComputeLevel::kX86_64_v4}) {
    if (!gps::CheckComputeLevel(level).ok()) continue;
    RandomStream fill(6, "roofline/checksum-data");
    gps::policy::PolicyTrainingSet data(13, 4, 1600);
    fill.FillNormal(data.states);
    fill.FillNormal(data.target_means);
    for (int i = 0; i < data.rows(); ++i) data.precision(i) = Eigen::MatrixXd::Identity(4, 4);
    gps::policy::GlobalPolicyOptions options = gps::testing::DefaultGlobalPolicy();
    options.compute_level = level;
    RandomStream init(6, "roofline/checksum-init"), shuffle(6, "roofline/checksum-shuffle");
    gps::policy::GlobalPolicy policy(13, 4, options, init);
    policy.Fit(data, shuffle);
    const Eigen::VectorXd& theta = policy.network().parameters();
    std::uint64_t hash = 1469598103934665603ull;
    const auto* bytes = reinterpret_cast<const unsigned char*>(theta.data());
    for (std::size_t i = 0; i < sizeof(double) * static_cast<std::size_t>(theta.size()); ++i) {
      hash = (hash ^ bytes[i]) * 1099511628211ull;
    }
    std::printf("  %-10s %016llx\n", gps::ComputeLevelName(level),
                static_cast<unsigned long long>(hash));
  }
}

}  // namespace

int main(int argc, char** argv) {
  int repeats = 7;
  for (int i = 1; i < argc; ++i) {
    if (std::strcmp(argv[i], "--repeats") == 0 && i + 1 < argc) {
      repeats = std::max(1, std::atoi(argv[++i]));
    } else {
      std::fprintf(stderr, "usage: roofline_bench [--repeats R]\n");
      return 2;
    }
  }
  std::printf("roofline_bench: one core, double precision, %d repeats; load average before: %s\n",
              repeats, LoadAverage().c_str());
  const std::vector<Peak> peaks = MeasurePeaks(repeats);
  std::printf("\npeak (multiply-add loop, best repeat):\n");
  for (const Peak& p : peaks) {
    if (p.gflops > 0.0) {
      std::printf("  %-10s %8.2f GFLOP/s\n", p.level, p.gflops);
    } else {
      std::printf("  %-10s not runnable here (%s)\n", p.level,
                  std::strcmp(p.level, "baseline") == 0
                      ? "no x86 peak loop in this build"
                      : gps::CheckComputeLevel(std::strcmp(p.level, "x86-64-v3") == 0
                                                   ? ComputeLevel::kX86_64_v3
                                                   : ComputeLevel::kX86_64_v4)
                            .message()
                            .c_str());
    }
  }
  std::vector<Row> rows;
  for (ComputeLevel level :
       {ComputeLevel::kBaseline, ComputeLevel::kX86_64_v3, ComputeLevel::kX86_64_v4}) {
    NetworkRows(level, repeats, &rows);
  }
  BaselineRows(repeats, &rows);
  Print(rows, peaks);
  PrintChecksums();
  std::printf("\nload average after: %s\n", LoadAverage().c_str());
  return 0;
}
