// Writes the inputs of one MD-GPS run (experiment of a sweep file, seed, --set overrides) as .npy
// files, so that another implementation can be driven from exactly the same starting point:
//   x0.npy            M × 13        training initial states
//   init_K.npy        M × T × 4 × 13, init_k.npy M × T × 4, init_cov.npy M × T × 4 × 4
//                                   the initial TVLG sub-policies
//   pre_dyn_X.npy     M × R × T × 13, pre_dyn_U.npy M × R × T × 4
//                                   the dynamics pre-training rollouts (prior buffer fill)
//   pre_pol_states.npy  rows × 13, pre_pol_targets.npy rows × 4, pre_pol_prec.npy rows × 4 × 4
//                                   the global-policy pre-training set
//   noise.npy         K × M × N × T × 4  the shaped exploration noise ξ of every sample of every
//                                   iteration (streams "sample/<i>/<m>/<n>", as SampleCondition)
//   net_init.npy      the network parameters after initialisation (stream "policy_init"),
//   net_pretrained.npy  after gpsfarm's own pre-training Fit, with
//   norm_scale.npy, norm_bias.npy, cov_pretrained.npy (its frozen normalisation and Σ_π)
//   layers.txt        the layer sizes; parameters are per layer W (out × in, column-major), b (out)
// It replicates the setup part of MdgpsRun::Run (worker/mdgps/src/mdgps.cc); keep them in step.
//
// Usage: export_run_inputs SWEEP EXPERIMENT SEED OUTDIR [key=value ...]

#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <stdexcept>
#include <string>
#include <vector>

#include <Eigen/Cholesky>
#include <Eigen/Core>

#include "gps/base/random.h"
#include "gps/config/experiment.h"
#include "gps/config/sweep.h"
#include "gps/control/demonstration.h"
#include "gps/mdgps/mdgps.h"
#include "gps/mdgps/pretraining.h"
#include "gps/mdgps/sampler.h"
#include "gps/policy/global_policy.h"

namespace {

using gps::RandomStream;
namespace control = gps::control;
namespace mdgps = gps::mdgps;

constexpr int kDX = gps::sim::kStateDim;
constexpr int kDU = gps::sim::kActionDim;

// A C-order float64 .npy file of the given shape; `data` in C order.
void WriteNpy(const std::filesystem::path& path, const std::vector<int>& shape,
              const std::vector<double>& data) {
  std::string dims;
  std::size_t count = 1;
  for (std::size_t i = 0; i < shape.size(); ++i) {
    if (i > 0) dims += ", ";
    dims += std::to_string(shape[i]);
    count *= static_cast<std::size_t>(shape[i]);
  }
  if (shape.size() == 1) dims += ",";
  if (count != data.size())
    throw std::runtime_error("WriteNpy: size mismatch for " + path.string());
  std::string header = "{'descr': '<f8', 'fortran_order': False, 'shape': (" + dims + "), }";
  const std::size_t total = 10 + header.size() + 1;
  header.append((64 - total % 64) % 64, ' ');
  header += '\n';
  std::ofstream out(path, std::ios::binary);
  out.write("\x93NUMPY\x01\x00", 8);
  const std::uint16_t len = static_cast<std::uint16_t>(header.size());
  out.put(static_cast<char>(len & 0xff));
  out.put(static_cast<char>(len >> 8));
  out.write(header.data(), static_cast<std::streamsize>(header.size()));
  out.write(reinterpret_cast<const char*>(data.data()),
            static_cast<std::streamsize>(data.size() * sizeof(double)));
}

void AppendRowMajor(const Eigen::MatrixXd& m, std::vector<double>* out) {
  for (Eigen::Index r = 0; r < m.rows(); ++r) {
    for (Eigen::Index c = 0; c < m.cols(); ++c) out->push_back(m(r, c));
  }
}

std::vector<double> Vec(const Eigen::VectorXd& v) { return {v.data(), v.data() + v.size()}; }

}  // namespace

int main(int argc, char** argv) {
  if (argc < 5) {
    std::cerr << "usage: export_run_inputs SWEEP EXPERIMENT SEED OUTDIR [key=value ...]\n";
    return 2;
  }
  const std::string sweep_path = argv[1], experiment_name = argv[2];
  const std::uint64_t seed = std::stoull(argv[3]);
  const std::filesystem::path dir = argv[4];
  std::vector<std::string> sets(argv + 5, argv + argc);
  std::filesystem::create_directories(dir);

  const gps::config::Sweep sweep = gps::config::LoadSweepFile(sweep_path);
  const gps::config::SweepExperiment* experiment = sweep.FindExperiment(experiment_name);
  if (experiment == nullptr) {
    std::cerr << "no experiment " << experiment_name << "\n";
    return 2;
  }
  gps::config::ExperimentConfig config = experiment->config;
  gps::config::ApplyOverrides(&config, sets);
  const mdgps::MdgpsOptions o = mdgps::FromConfig(config);
  {
    std::ofstream resolved(dir / "resolved.txt");
    resolved << gps::config::ResolvedConfigText(config);
  }

  const int M = o.conditions, N = o.samples_per_condition, T = o.T, K = o.iterations;
  const gps::sim::SimplifiedQuadcopter plant(o.plant, o.dt_s, o.substeps);

  // Conditions (MdgpsRun constructor).
  std::vector<Eigen::Vector3d> positions = control::InitialPositions(seed, M, "conditions");
  for (auto& p : positions) p *= o.position_half_range_m / 2.0;
  std::vector<gps::sim::State> x0(M);
  std::vector<double> x0_data;
  for (int m = 0; m < M; ++m) {
    x0[m] = gps::sim::StateAtRest(positions[m]);
    for (int j = 0; j < kDX; ++j) x0_data.push_back(x0[m](j));
  }
  WriteNpy(dir / "x0.npy", {M, kDX}, x0_data);

  // Initial sub-policies.
  std::vector<gps::traj::LinearGaussianPolicy> sub(M);
  std::vector<double> Kd, kd, Cd;
  for (int m = 0; m < M; ++m) {
    const mdgps::DemonstrationSource& source = o.sub_policy_source;
    if (source.spec.kind == control::DemoKind::kRandom) {
      sub[m] = control::RandomSubPolicy(T, source.random_variance, seed, m);
    } else {
      const control::Demonstration demo =
          control::MakeDemonstration(source.spec, plant, x0[m], T, o.target, seed, m);
      sub[m] = control::LinearizeDemonstration(demo, plant, o.sub_policy, seed, m);
    }
    for (int t = 0; t < T; ++t) {
      AppendRowMajor(sub[m].K[t], &Kd);
      for (int j = 0; j < kDU; ++j) kd.push_back(sub[m].k[t](j));
      AppendRowMajor(sub[m].cov[t], &Cd);
    }
  }
  WriteNpy(dir / "init_K.npy", {M, T, kDU, kDX}, Kd);
  WriteNpy(dir / "init_k.npy", {M, T, kDU}, kd);
  WriteNpy(dir / "init_cov.npy", {M, T, kDU, kDU}, Cd);

  // Network initialisation.
  RandomStream init_stream(seed, "policy_init");
  gps::policy::GlobalPolicy pi(kDX, kDU, o.policy, init_stream);
  WriteNpy(dir / "net_init.npy", {static_cast<int>(pi.network().num_parameters())},
           Vec(pi.network().parameters()));
  {
    std::ofstream layers(dir / "layers.txt");
    for (int s : pi.network().layer_sizes()) layers << s << "\n";
  }

  // Dynamics pre-training rollouts.
  if (o.pretrain_dynamics) {
    std::vector<double> Xd, Ud;
    const int R = o.pretrain_dynamics_rollouts;
    for (int m = 0; m < M; ++m) {
      const control::PolicyFunction generating =
          mdgps::SourcePolicy(o.generating, plant, x0[m], T, o.target, seed, m);
      const gps::traj::TrajectorySamples data =
          mdgps::NoisyRollouts(plant, generating, x0[m], T, o.target, o.rollout_noise_variance, R,
                               seed, "pretrain_dynamics", m);
      for (int r = 0; r < R; ++r) {
        AppendRowMajor(data.X[r], &Xd);
        AppendRowMajor(data.U[r], &Ud);
      }
    }
    WriteNpy(dir / "pre_dyn_X.npy", {M, R, T, kDX}, Xd);
    WriteNpy(dir / "pre_dyn_U.npy", {M, R, T, kDU}, Ud);
  }

  // Policy pre-training set, and gpsfarm's own pre-training fit.
  if (o.pretrain_policy) {
    const int rows = M * o.pretrain_policy_rollouts * T;
    gps::policy::PolicyTrainingSet data(kDX, kDU, rows);
    int row = 0;
    for (int m = 0; m < M; ++m) {
      const control::PolicyFunction generating =
          mdgps::SourcePolicy(o.generating, plant, x0[m], T, o.target, seed, m);
      const control::PolicyFunction imitation =
          mdgps::SourcePolicy(o.imitation, plant, x0[m], T, o.target, seed, m);
      const gps::traj::TrajectorySamples visited =
          mdgps::NoisyRollouts(plant, generating, x0[m], T, o.target, o.rollout_noise_variance,
                               o.pretrain_policy_rollouts, seed, "pretrain_policy", m);
      const std::vector<Eigen::MatrixXd> precision = mdgps::SubPolicyPrecisions(sub[m]);
      for (int r = 0; r < visited.N(); ++r) {
        for (int t = 0; t < T; ++t, ++row) {
          const gps::sim::State x = visited.X[r].row(t).transpose();
          data.states.col(row) = x;
          data.target_means.col(row) = imitation(x, t);
          data.precision(row) = precision[t];
        }
      }
    }
    std::vector<double> S, Y, P;
    for (int r = 0; r < rows; ++r) {
      for (int j = 0; j < kDX; ++j) S.push_back(data.states(j, r));
      for (int j = 0; j < kDU; ++j) Y.push_back(data.target_means(j, r));
      AppendRowMajor(data.precision(r), &P);
    }
    WriteNpy(dir / "pre_pol_states.npy", {rows, kDX}, S);
    WriteNpy(dir / "pre_pol_targets.npy", {rows, kDU}, Y);
    WriteNpy(dir / "pre_pol_prec.npy", {rows, kDU, kDU}, P);

    RandomStream shuffle(seed, "pretrain_policy/s_step");
    const gps::policy::SStepSummary summary = pi.Fit(data, shuffle);
    WriteNpy(dir / "net_pretrained.npy", {static_cast<int>(pi.network().num_parameters())},
             Vec(pi.network().parameters()));
    WriteNpy(dir / "norm_scale.npy", {kDX}, Vec(pi.normalization_scale()));
    WriteNpy(dir / "norm_bias.npy", {kDX}, Vec(pi.normalization_bias()));
    std::vector<double> cov;
    AppendRowMajor(pi.covariance(), &cov);
    WriteNpy(dir / "cov_pretrained.npy", {kDU, kDU}, cov);
    std::ofstream(dir / "pretrain_loss.txt") << summary.loss_before << " " << summary.loss_after
                                             << " " << summary.data_loss_after << "\n";
  }

  // Exploration noise of every sample (SampleCondition's streams).
  {
    std::vector<double> noise_data;
    noise_data.reserve(static_cast<std::size_t>(K) * M * N * T * kDU);
    mdgps::NoiseGenerator generator(T, kDU, o.noise);
    Eigen::MatrixXd noise(T, kDU);
    for (int i = 1; i <= K; ++i) {
      for (int m = 0; m < M; ++m) {
        for (int n = 0; n < N; ++n) {
          RandomStream stream(seed, mdgps::NoiseStreamName("sample", i, m, n));
          generator.Generate(&stream, noise);
          AppendRowMajor(noise, &noise_data);
        }
      }
    }
    WriteNpy(dir / "noise.npy", {K, M, N, T, kDU}, noise_data);
  }
  std::cout << "wrote " << dir.string() << "\n";
  return 0;
}
