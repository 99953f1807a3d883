// Study program (not a test): how the settings of the demonstration sub-policy affect the first
// MD-GPS iteration. For each setting and gain set it builds the initial sub-policies of the 4
// conditions of seeds 0–4 exactly as worker/mdgps does (MakeDemonstration + LinearizeDemonstration)
// and samples them exactly as worker/mdgps does (LinearGaussianSampler, SampleCondition with
// purpose "sample", iteration 1, 5 samples per condition, smoothed renormalised noise), then prints
// the number of unstable samples (of 100) and the median reported sample cost.
//
// Usage: control_subpolicy_study [table [seeds]]   the settings table over seeds 0..seeds−1 (5)
//        control_subpolicy_study diagnose G S     per-condition diagnosis, gains G, seed S

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <functional>
#include <string>
#include <vector>

#include "gps/control/demonstration.h"
#include "gps/mdgps/sampler.h"
#include "gps/testing/schema_defaults.h"

namespace gps::control {
namespace {

using Eigen::MatrixXd;
using Eigen::VectorXd;

constexpr int kConditions = 4;
constexpr int kSamples = 5;  // samples_per_condition of the thesis defaults
constexpr int T = kDefaultHorizon;

// How a row of the table turns a demonstration into the sampled policy.
enum class Variant {
  kSubPolicy,          // LinearizeDemonstration with the row's options (what MD-GPS does)
  kFeedForwardOnly,    // diagnostic: K_t = 0, mean ū_t
  kMzFeedForward,      // diagnostic: row Mz of K_t = 0 (Mz replays the nominal)
  kClampedRegression,  // diagnostic: regress the clamped outputs (paper III.C: the unclamped)
  kControllerInLoop,   // diagnostic: the controller itself plus the same exploration noise
};

struct Row {
  std::string name;
  SubPolicyOptions options = gps::testing::DefaultSubPolicy();
  Variant variant = Variant::kSubPolicy;
};

// u = controller(x) + chol(C_t) ξ_t: the demonstrator under the sub-policy's exploration noise.
class ControllerSampler final : public mdgps::SamplingPolicy {
 public:
  ControllerSampler(const TiltPrioritizedController& controller, const Eigen::Vector3d& p_ref,
                    const traj::LinearGaussianPolicy& covariance_source)
      : controller_(controller), p_ref_(p_ref) {
    for (const MatrixXd& C : covariance_source.cov) chol_.push_back(C.llt().matrixL());
  }
  void Act(int t, const Eigen::Ref<const VectorXd>& x, const Eigen::Ref<const VectorXd>& noise,
           Eigen::Ref<VectorXd> u) const override {
    u = controller_.Compute(sim::State(x), p_ref_);
    u.noalias() += chol_[t] * noise;
  }

 private:
  TiltPrioritizedController controller_;
  Eigen::Vector3d p_ref_;
  std::vector<MatrixXd> chol_;
};

traj::LinearGaussianPolicy BuildPolicy(const Row& row, const Demonstration& demo,
                                       const sim::SimplifiedQuadcopter& plant, std::uint64_t seed,
                                       int m) {
  traj::LinearGaussianPolicy policy = LinearizeDemonstration(demo, plant, row.options, seed, m);
  if (row.variant == Variant::kClampedRegression) {
    std::vector<Rollout> rollouts = RegressionRollouts(demo, plant, row.options, seed, m);
    for (Rollout& r : rollouts) {
      for (int t = 0; t < T; ++t) {
        r.U_policy.row(t) = plant.Clamp(r.U_policy.row(t).transpose()).transpose();
      }
    }
    policy.K = RegressFeedbackGains(rollouts, row.options);
  }
  for (int t = 0; t < T; ++t) {
    if (row.variant == Variant::kFeedForwardOnly) policy.K[t].setZero();
    if (row.variant == Variant::kMzFeedForward) policy.K[t].row(3).setZero();
    policy.k[t] =
        demo.nominal.U.row(t).transpose() - policy.K[t] * demo.nominal.X.row(t).transpose();
  }
  return policy;
}

struct Outcome {
  int unstable = 0;
  std::vector<int> unstable_per_seed;
  std::vector<double> costs;
  std::vector<double> max_gain;  // max |K_t| entry per sub-policy
};

double Median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  const size_t n = v.size();
  return n % 2 == 1 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

Outcome Evaluate(const Row& row, const ControllerGains& gains, int seeds) {
  const sim::SimplifiedQuadcopter plant;
  DemoSpec spec;
  spec.gains = gains;
  const TiltPrioritizedController controller(gains, plant.params());
  mdgps::RolloutSpec rollout_spec;
  rollout_spec.noise = gps::testing::DefaultNoise();
  rollout_spec.T = T;
  Outcome out;
  for (std::uint64_t seed = 0; seed < static_cast<std::uint64_t>(seeds); ++seed) {
    const std::vector<Eigen::Vector3d> positions =
        InitialPositions(seed, kConditions, "conditions");
    int unstable = 0;
    for (int m = 0; m < kConditions; ++m) {
      const sim::State x0 = sim::StateAtRest(positions[m]);
      const Demonstration demo =
          MakeDemonstration(spec, plant, x0, T, rollout_spec.target, seed, m);
      const traj::LinearGaussianPolicy policy = BuildPolicy(row, demo, plant, seed, m);
      double max_gain = 0.0;
      for (const MatrixXd& K : policy.K) max_gain = std::max(max_gain, K.cwiseAbs().maxCoeff());
      out.max_gain.push_back(max_gain);
      mdgps::SampleBatch batch;
      if (row.variant == Variant::kControllerInLoop) {
        const ControllerSampler sampler(controller, demo.controller_target, policy);
        batch = mdgps::SampleCondition(plant, sampler, x0, kSamples, rollout_spec, seed, "sample",
                                       1, m);
      } else {
        const mdgps::LinearGaussianSampler sampler(policy);
        batch = mdgps::SampleCondition(plant, sampler, x0, kSamples, rollout_spec, seed, "sample",
                                       1, m);
      }
      unstable += batch.UnstableCount();
      for (int n = 0; n < batch.N(); ++n) out.costs.push_back(batch.MeanCost(n));
    }
    out.unstable += unstable;
    out.unstable_per_seed.push_back(unstable);
  }
  return out;
}

void PrintTable(int seeds) {
  std::vector<Row> rows;
  const SubPolicyOptions defaults = gps::testing::DefaultSubPolicy();
  rows.push_back({"default (v=1e-2, N=40, lambda=1e-6)", defaults});
  for (double v : {1e-4, 1e-3, 1e-1, 1.0}) {
    Row r{"regression noise v=" + std::to_string(v).substr(0, 6), defaults};
    r.options.regression_noise_variance = v;
    rows.push_back(r);
  }
  for (int n : {10, 20, 80, 160, 640}) {
    Row r{"regression rollouts N=" + std::to_string(n), defaults};
    r.options.regression_rollouts = n;
    rows.push_back(r);
  }
  for (double l : {1e-4, 1e-2, 1e-1}) {
    char name[64];
    std::snprintf(name, sizeof name, "ridge lambda=%.0e", l);
    Row r{name, defaults};
    r.options.ridge_lambda = l;
    rows.push_back(r);
  }
  for (double l : {1e-3, 1e-2, 1e-1, 1.0}) {
    char name[64];
    std::snprintf(name, sizeof name, "relative lambda=%.0e*diag", l);
    Row r{name, defaults};
    r.options.ridge_lambda_relative = l;
    rows.push_back(r);
  }
  for (int w : {1, 2, 4}) {
    Row r{"pooling half-width w=" + std::to_string(w), defaults};
    r.options.pooling_half_width = w;
    rows.push_back(r);
  }
  {
    Row r{"pooling w=2, v=1e-4", defaults};
    r.options.pooling_half_width = 2;
    r.options.regression_noise_variance = 1e-4;
    rows.push_back(r);
  }
  {
    Row r{"N=160, pooling w=4", defaults};
    r.options.regression_rollouts = 160;
    r.options.pooling_half_width = 4;
    rows.push_back(r);
    r.name = "N=160, lambda=1e-2";
    r.options.pooling_half_width = 0;
    r.options.ridge_lambda = 1e-2;
    rows.push_back(r);
  }
  rows.push_back({"[diag] K=0 (feed-forward only)", defaults, Variant::kFeedForwardOnly});
  rows.push_back({"[diag] Mz row of K = 0", defaults, Variant::kMzFeedForward});
  rows.push_back({"[diag] regress clamped outputs", defaults, Variant::kClampedRegression});
  rows.push_back({"[diag] controller + same noise", defaults, Variant::kControllerInLoop});

  std::printf("%-36s | %-34s | %-34s\n", "setting (seeds 0-4, 100 samples)",
              "thesis: unst per-seed  med.cost max|K|", "smooth: unst per-seed  med.cost max|K|");
  for (const Row& row : rows) {
    std::printf("%-36s", row.name.c_str());
    for (const ControllerGains& g : {ControllerGains::Thesis(), ControllerGains::Smooth()}) {
      const Outcome o = Evaluate(row, g, seeds);
      std::string per_seed;
      for (int u : o.unstable_per_seed) per_seed += std::to_string(u) + ",";
      per_seed.pop_back();
      std::printf(" | %3d (%-12s) %7.3f %8.1e", o.unstable, per_seed.c_str(), Median(o.costs),
                  Median(o.max_gain));
    }
    std::printf("\n");
    std::fflush(stdout);
  }
}

double AttitudeDistance(const MatrixXd& X, int row, const MatrixXd& X_ref, int row_ref) {
  return sim::AttitudeOf(X_ref.row(row_ref).transpose())
      .angularDistance(sim::AttitudeOf(X.row(row).transpose()));
}

// Per condition of one seed: the regression's data and fit per step, then where the samples leave.
void Diagnose(const ControllerGains& gains, std::uint64_t seed) {
  const sim::SimplifiedQuadcopter plant;
  DemoSpec spec;
  spec.gains = gains;
  const SubPolicyOptions options = gps::testing::DefaultSubPolicy();
  const TiltPrioritizedController controller(gains, plant.params());
  const std::vector<Eigen::Vector3d> positions = InitialPositions(seed, kConditions, "conditions");
  mdgps::RolloutSpec rollout_spec;
  rollout_spec.noise = gps::testing::DefaultNoise();
  rollout_spec.T = T;
  const char* block_name[4] = {"p", "v", "q", "w"};
  const int block_start[5] = {0, 3, 6, 10, 13};
  for (int m = 0; m < kConditions; ++m) {
    const sim::State x0 = sim::StateAtRest(positions[m]);
    const Demonstration demo = MakeDemonstration(spec, plant, x0, T, rollout_spec.target, seed, m);
    const std::vector<Rollout> rollouts = RegressionRollouts(demo, plant, options, seed, m);
    const traj::LinearGaussianPolicy policy = LinearizeDemonstration(demo, plant, options, seed, m);
    const int N = static_cast<int>(rollouts.size());
    std::printf("=== seed %llu condition %d, nominal cost %.3f\n",
                static_cast<unsigned long long>(seed), m, demo.nominal.Cost());
    std::printf(
        "  t | w_z nominal  w_z over rollouts: min max #>0 | sv(X~) max min #<1e-3 |"
        " att.dist med max | in-sample resid Mx My Mz | max|K| (u,x)\n");
    for (int t : {1, 2, 3, 5, 10, 20, 30, 40, 50, 60, 70, 79}) {
      MatrixXd X(N, 13), Y(N, 4);
      for (int n = 0; n < N; ++n) {
        X.row(n) = rollouts[n].X.row(t);
        Y.row(n) = rollouts[n].U_policy.row(t);
      }
      MatrixXd Xc = X.rowwise() - X.colwise().mean();
      const VectorXd sv = Eigen::JacobiSVD<MatrixXd>(Xc).singularValues();
      int small = 0, positive = 0;
      for (int i = 0; i < sv.size(); ++i) small += sv(i) < 1e-3;
      std::vector<double> distance;
      for (int n = 0; n < N; ++n) {
        positive += X(n, 12) > 0.0;
        distance.push_back(AttitudeDistance(rollouts[n].X, t, demo.nominal.X, t));
      }
      // In-sample residual ratio per moment: ‖y − μ(x)‖ / ‖y − ȳ‖ over the N rollouts.
      const MatrixXd mu = (X * policy.K[t].transpose()).rowwise() + policy.k[t].transpose();
      const MatrixXd Yc = Y.rowwise() - Y.colwise().mean();
      const Eigen::Vector4d ratio =
          ((Y - mu).colwise().squaredNorm().array() / Yc.colwise().squaredNorm().array())
              .sqrt()
              .transpose();
      Eigen::Index r = 0, c = 0;
      const double k_max = policy.K[t].cwiseAbs().maxCoeff(&r, &c);
      std::printf(
          " %2d | %7.2f  %7.2f %7.2f %3d | %8.1e %8.1e %2d | %5.2f %5.2f | %5.2f %5.2f %5.2f |"
          " %8.1e (%ld,%ld)\n",
          t, demo.nominal.X(t, 12), X.col(12).minCoeff(), X.col(12).maxCoeff(), positive, sv(0),
          sv(sv.size() - 1), small, Median(distance),
          *std::max_element(distance.begin(), distance.end()), ratio(1), ratio(2), ratio(3), k_max,
          static_cast<long>(r), static_cast<long>(c));
    }
    // Largest gain per (action, state block) over t.
    std::printf("  max_t |K| by block:");
    for (int u = 0; u < 4; ++u) {
      std::printf("  u%d:", u);
      for (int b = 0; b < 4; ++b) {
        double k = 0.0;
        for (const MatrixXd& K : policy.K) {
          k = std::max(k, K.row(u)
                              .segment(block_start[b], block_start[b + 1] - block_start[b])
                              .cwiseAbs()
                              .maxCoeff());
        }
        std::printf(" %s %.1e", block_name[b], k);
      }
    }
    std::printf("\n");
    const mdgps::LinearGaussianSampler sampler(policy);
    const mdgps::SampleBatch batch =
        mdgps::SampleCondition(plant, sampler, x0, kSamples, rollout_spec, seed, "sample", 1, m);
    for (int n = 0; n < kSamples; ++n) {
      const MatrixXd& X = batch.trajectories.X[n];
      int t_unstable = -1, t_attitude = -1, t_tilt_moment = -1;
      for (int t = 0; t < T; ++t) {
        if (t_unstable < 0 && batch.distance(n, t) > rollout_spec.unstable_distance_m)
          t_unstable = t;
        if (t_attitude < 0 && AttitudeDistance(X, t, demo.nominal.X, t) > 0.5) t_attitude = t;
        const sim::State x = X.row(t).transpose();
        const sim::Action u_ctrl = plant.Clamp(controller.Compute(x, demo.controller_target));
        const sim::Action u_tvlg = plant.Clamp(policy.K[t] * x + policy.k[t]);
        if (t_tilt_moment < 0 && (u_ctrl - u_tvlg).segment<2>(1).cwiseAbs().maxCoeff() > 0.5)
          t_tilt_moment = t;
      }
      std::printf(
          "  sample %d: cost %6.3f unstable %d (t=%2d) | attitude >0.5 rad off the nominal"
          " from t=%2d | |Mx,My tvlg - ctrl| > 0.5 N m from t=%2d | att.dist t=40 %.2f\n",
          n, batch.MeanCost(n), static_cast<int>(batch.unstable[n]), t_unstable, t_attitude,
          t_tilt_moment, AttitudeDistance(X, 40, demo.nominal.X, 40));
    }
  }
}

}  // namespace
}  // namespace gps::control

int main(int argc, char** argv) {
  const std::string mode = argc > 1 ? argv[1] : "table";
  if (mode == "table") {
    gps::control::PrintTable(argc > 2 ? std::atoi(argv[2]) : 5);
    return 0;
  }
  if (mode == "diagnose" && argc > 3) {
    gps::control::Diagnose(gps::control::GainsNamed(argv[2]), std::strtoull(argv[3], nullptr, 10));
    return 0;
  }
  std::fprintf(stderr, "usage: %s [table [seeds]] | diagnose thesis|smooth SEED\n", argv[0]);
  return 2;
}
