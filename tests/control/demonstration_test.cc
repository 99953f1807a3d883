#include "gps/control/demonstration.h"

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdlib>
#include <new>
#include <stdexcept>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "gps/base/random.h"
#include "gps/base/smoothed_noise.h"
#include "gps/testing/allocation_counter.h"
#include "gps/testing/numdiff.h"
#include "gps/testing/schema_defaults.h"

namespace gps::control {
namespace {

using Eigen::MatrixXd;
using Eigen::Vector3d;
using Eigen::Vector4d;
using Eigen::VectorXd;
using sim::State;

constexpr int T = kDefaultHorizon;
constexpr std::uint64_t kSeed = 3;
const Vector3d kTarget = Vector3d::Zero();

DemoSpec HighQuality(const ControllerGains& gains) {
  DemoSpec spec;
  spec.gains = gains;
  return spec;
}

// ---- rollouts, cost ---------------------------------------------------------------------------

TEST(RolloutTest, RecordsStatesCommandedActionsAndDistances) {
  const sim::SimplifiedQuadcopter plant;
  const TiltPrioritizedController controller(ControllerGains::Thesis(), plant.params());
  // A policy that depends on t as well, and noise large enough to hit the |Mz| clamp.
  const PolicyFunction policy = [&](const State& x, int t) {
    sim::Action u = controller.Compute(x, kTarget);
    u(1) += 0.01 * t;
    return u;
  };
  RandomStream stream(1, "rollout_noise");
  const MatrixXd noise = DrawInputNoise(30, 16.0, stream);
  const State x0 = sim::StateAtRest(Vector3d(1, -1, 0.5));
  const Vector3d target(0.1, 0.2, 0.3);
  const Rollout r = RunRollout(plant, policy, x0, 30, target, noise);
  ASSERT_EQ(r.T(), 30);
  ASSERT_EQ(r.X.rows(), 31);
  EXPECT_EQ(r.X.row(0).transpose(), x0);
  bool clamped = false;
  double cost = 0.0;
  for (int t = 0; t < 30; ++t) {
    const State x = r.X.row(t).transpose();
    EXPECT_EQ(r.U_policy.row(t).transpose(), policy(x, t));
    EXPECT_EQ(r.U.row(t), r.U_policy.row(t) + noise.row(t));
    const sim::Action u = r.U.row(t).transpose();
    clamped = clamped || plant.Clamp(u) != u;
    EXPECT_EQ(r.X.row(t + 1).transpose(), plant.Step(x, u));
    EXPECT_DOUBLE_EQ(r.target_distance(t), (x.head<3>() - target).norm());
    cost += StepCost(x, target) / 30.0;
  }
  EXPECT_TRUE(clamped);  // the recorded action is the unclamped one
  EXPECT_DOUBLE_EQ(r.target_distance(30), (r.X.row(30).head<3>().transpose() - target).norm());
  EXPECT_NEAR(r.Cost(), cost, 1e-12 * cost);

  // Without noise, the commanded action is the policy's.
  const Rollout clean = RunRollout(plant, policy, x0, 30, target);
  EXPECT_EQ(clean.U, clean.U_policy);
}

TEST(RolloutTest, CostIsMeanOfOneThirdSquaredDistanceAndUnstableAboveSixMetres) {
  MatrixXd states = MatrixXd::Zero(4, sim::kStateDim);
  states.row(0).head<3>() << 3, 0, 0;  // ℓ = 3
  states.row(1).head<3>() << 0, 0, 0;  // ℓ = 0
  states.row(2).head<3>() << 1, 1, 1;  // ℓ = 1
  states.row(3).head<3>() << 0, 5.9, 0;
  EXPECT_NEAR(TrajectoryCost(states, kTarget), (3.0 + 0.0 + 1.0 + 5.9 * 5.9 / 3.0) / 4.0, 1e-14);
  EXPECT_FALSE(IsUnstable(states, kTarget));
  states(3, 1) = 6.1;
  EXPECT_TRUE(IsUnstable(states, kTarget));
  EXPECT_FALSE(IsUnstable(states, Vector3d(0, 1, 0)));  // relative to the target
}

TEST(RolloutTest, AllocationsDoNotGrowWithTheHorizon) {
  const sim::SimplifiedQuadcopter plant;
  const PolicyFunction policy = ControllerPolicy(
      TiltPrioritizedController(ControllerGains::Thesis(), plant.params()), kTarget);
  const State x0 = sim::StateAtRest(Vector3d(1, 1, 1));
  auto count = [&](int horizon) {
    const MatrixXd noise = MatrixXd::Zero(horizon, 4);
    Rollout r;
    const std::int64_t allocations = testing::AllocationsDuring(
        [&] { r = RunRollout(plant, policy, x0, horizon, kTarget, noise); });
    EXPECT_EQ(r.T(), horizon);
    return allocations;
  };
  EXPECT_EQ(count(10), count(400));
}

TEST(RolloutTest, ToSamplesKeepsTheTStatesAndCommandedActions) {
  const sim::SimplifiedQuadcopter plant;
  RandomStream stream(2, "to_samples");
  std::vector<Rollout> rollouts;
  for (int n = 0; n < 3; ++n) {
    const MatrixXd noise = DrawInputNoise(12, 1.0, stream);
    rollouts.push_back(RunRollout(plant, HoverPolicy(plant.params()),
                                  sim::StateAtRest(Vector3d(n, 0, 0)), 12, kTarget, noise));
  }
  const traj::TrajectorySamples samples = ToSamples(rollouts);
  ASSERT_EQ(samples.N(), 3);
  ASSERT_EQ(samples.T(), 12);
  for (int n = 0; n < 3; ++n) {
    EXPECT_EQ(samples.X[n], rollouts[n].X.topRows(12));
    EXPECT_EQ(samples.U[n], rollouts[n].U);
  }
}

TEST(PolicyTest, HoverZeroAndLinearGaussianMean) {
  const sim::SimplifiedQuadcopter plant;
  const State x = sim::StateAtRest(Vector3d(0.5, 0, 2));
  EXPECT_EQ(HoverPolicy(plant.params())(x, 3),
            sim::Action(plant.params().mass_kg * plant.params().gravity_mps2, 0, 0, 0));
  EXPECT_EQ(ZeroPolicy()(x, 0), sim::Action::Zero());
  // Hover at rest stays at rest (to rounding).
  const Rollout hover = RunRollout(plant, HoverPolicy(plant.params()), x, 50, kTarget);
  EXPECT_LT((hover.X.row(50) - hover.X.row(0)).norm(), 1e-9);

  traj::LinearGaussianPolicy tvlg(2, sim::kStateDim, sim::kActionDim);
  RandomStream rng(4, "tvlg_mean");
  for (int t = 0; t < 2; ++t) {
    rng.FillNormal(tvlg.K[t]);
    rng.FillNormal(tvlg.k[t]);
  }
  const PolicyFunction mean = LinearGaussianMeanPolicy(tvlg);
  for (int t = 0; t < 2; ++t) {
    const VectorXd expected = tvlg.K[t] * x + tvlg.k[t];
    EXPECT_LT((mean(x, t) - expected).norm(), 1e-12);
  }
}

// ---- initial conditions -----------------------------------------------------------------------

TEST(InitialPositionsTest, DeterministicPerSeedDifferentAcrossSeedsAndStreams) {
  const std::vector<Vector3d> a = InitialPositions(17, 4, "conditions");
  const std::vector<Vector3d> b = InitialPositions(17, 4, "conditions");
  ASSERT_EQ(a.size(), 4u);
  for (int i = 0; i < 4; ++i) EXPECT_EQ(a[i], b[i]);  // bit-identical
  const std::vector<Vector3d> other_seed = InitialPositions(18, 4, "conditions");
  const std::vector<Vector3d> test = InitialPositions(17, 8, "test_conditions");
  ASSERT_EQ(test.size(), 8u);
  for (int i = 0; i < 4; ++i) {
    EXPECT_NE(a[i], other_seed[i]);
    EXPECT_NE(a[i], test[i]);
  }
  // Drawn in order: a shorter list is a prefix of a longer one.
  const std::vector<Vector3d> longer = InitialPositions(17, 6, "conditions");
  for (int i = 0; i < 4; ++i) EXPECT_EQ(a[i], longer[i]);
}

TEST(InitialPositionsTest, UniformInTheCube) {
  // 1000 seeds × 4 conditions × 3 axes = 12000 draws of U(−2, 2): mean 0 (sd of the estimate
  // 0.0105), variance 4/3 (sd of the estimate 0.011); tolerances ≈ 5 sd.
  double sum = 0.0, sum_sq = 0.0;
  int n = 0;
  for (std::uint64_t seed = 0; seed < 1000; ++seed) {
    for (const Vector3d& p : InitialPositions(seed, 4, "conditions")) {
      for (int i = 0; i < 3; ++i) {
        ASSERT_GE(p(i), -2.0);
        ASSERT_LT(p(i), 2.0);
        sum += p(i);
        sum_sq += p(i) * p(i);
        ++n;
      }
    }
  }
  EXPECT_NEAR(sum / n, 0.0, 0.05);
  EXPECT_NEAR(sum_sq / n, 4.0 / 3.0, 0.06);
}

TEST(DemoStreamNameTest, NamesPurposeConditionAndRollout) {
  EXPECT_EQ(DemoStreamName("squiggly", 2), "demo/squiggly/2");
  EXPECT_EQ(DemoStreamName("regression", 0, 39), "demo/regression/0/39");
}

// ---- variance schedule, random sub-policy -----------------------------------------------------

TEST(VarianceScheduleTest, MatchesEquation20InBothDirections) {
  const double sigma2 = 1e-2, discount = 1.0;
  const std::vector<double> printed =
      VarianceSchedule(T, sigma2, discount, VarianceScheduleDirection::kAsPrinted);
  ASSERT_EQ(printed.size(), static_cast<std::size_t>(T));
  EXPECT_NEAR(printed[0], sigma2 / std::exp(discount), 1e-17);
  EXPECT_NEAR(printed[T - 1], sigma2, 1e-17);
  const std::vector<double> reversed =
      VarianceSchedule(T, sigma2, discount, VarianceScheduleDirection::kReversed);
  EXPECT_NEAR(reversed[0], sigma2, 1e-17);
  EXPECT_NEAR(reversed[T - 1], sigma2 / std::exp(discount), 1e-17);
  // Geometric: a constant ratio exp(±δ) per step, δ = d_σ / (T − 1).
  const double delta = discount / (T - 1);
  for (int t = 1; t < T; ++t) {
    EXPECT_NEAR(printed[t] / printed[t - 1], std::exp(delta), 1e-12);
    EXPECT_NEAR(reversed[t] / reversed[t - 1], std::exp(-delta), 1e-12);
  }
  // d_σ = 2.5 at t = 0 of the printed direction; T = 1 has no discount.
  EXPECT_NEAR(VarianceSchedule(T, 0.3, 2.5, VarianceScheduleDirection::kAsPrinted)[0],
              0.3 * std::exp(-2.5), 1e-15);
  EXPECT_EQ(VarianceSchedule(1, 0.3, 2.5, VarianceScheduleDirection::kAsPrinted)[0], 0.3);
}

TEST(RandomSubPolicyTest, ZeroGainsGaussianFeedForwardFixedCovariance) {
  // 100 seeds × 80 steps × 4 = 32000 draws of N(0, 2.5): mean within 5 sd of its estimate
  // (sd 0.0088), variance within 5 % (sd of the estimate ≈ 0.8 %).
  const double variance = 2.5;
  double sum = 0.0, sum_sq = 0.0;
  int n = 0;
  for (std::uint64_t seed = 0; seed < 100; ++seed) {
    const traj::LinearGaussianPolicy p = RandomSubPolicy(T, variance, seed, 1);
    ASSERT_EQ(p.T(), T);
    for (int t = 0; t < T; ++t) {
      ASSERT_TRUE(p.K[t].isZero(0.0));
      ASSERT_TRUE(p.cov[t].isApprox(variance * MatrixXd::Identity(4, 4), 0.0));
      sum += p.k[t].sum();
      sum_sq += p.k[t].squaredNorm();
      n += 4;
    }
  }
  EXPECT_NEAR(sum / n, 0.0, 5.0 * std::sqrt(variance / n));
  EXPECT_NEAR(sum_sq / n / variance, 1.0, 0.05);

  const traj::LinearGaussianPolicy a = RandomSubPolicy(T, variance, 5, 0);
  const traj::LinearGaussianPolicy b = RandomSubPolicy(T, variance, 5, 0);
  const traj::LinearGaussianPolicy c = RandomSubPolicy(T, variance, 5, 1);
  for (int t = 0; t < T; ++t) {
    EXPECT_EQ(a.k[t], b.k[t]);
    EXPECT_NE(a.k[t], c.k[t]);
  }
  EXPECT_THROW(RandomSubPolicy(T, 0.0, 5, 0), std::invalid_argument);
}

// ---- demonstrations ---------------------------------------------------------------------------

TEST(DemonstrationTest, DemonstratorCostFromSeededConditionsIsAboutOneThird) {
  // docs/quadcopter.md "Conditions and cost": about 0.3. Measured over seeds 1..20 × 4 conditions
  // (thesis gains): 0.317.
  const sim::SimplifiedQuadcopter plant;
  for (const ControllerGains& gains : {ControllerGains::Thesis(), ControllerGains::Smooth()}) {
    double total = 0.0;
    int n = 0;
    for (std::uint64_t seed = 1; seed <= 20; ++seed) {
      const std::vector<Vector3d> positions = InitialPositions(seed, 4, "conditions");
      for (int c = 0; c < 4; ++c) {
        const Demonstration demo = MakeDemonstration(
            HighQuality(gains), plant, sim::StateAtRest(positions[c]), T, kTarget, seed, c);
        EXPECT_FALSE(demo.nominal.Unstable());
        EXPECT_TRUE(demo.nominal_noise.isZero(0.0));
        EXPECT_EQ(demo.nominal.U, demo.nominal.U_policy);
        total += demo.nominal.Cost();
        ++n;
      }
    }
    const double mean_cost = total / n;
    EXPECT_GT(mean_cost, 0.28);
    EXPECT_LT(mean_cost, 0.38);
    RecordProperty(gains.K_omega.z() > 100 ? "thesis_mean_cost" : "smooth_mean_cost",
                   std::to_string(mean_cost));
  }
}

TEST(DemonstrationTest, LinearizedHighQualityDemonstrationReproducesItsNominal) {
  // Both gain sets: with the thesis's the nominal Mz sits far beyond the clamp (yaw chatter), so
  // rounding-level deviations do not grow through the unstable discrete yaw loop either.
  const sim::SimplifiedQuadcopter plant;
  const std::vector<Vector3d> positions = InitialPositions(kSeed, 4, "conditions");
  for (const ControllerGains& gains : {ControllerGains::Smooth(), ControllerGains::Thesis()}) {
    for (int c = 0; c < 4; ++c) {
      SCOPED_TRACE(c);
      const State x0 = sim::StateAtRest(positions[c]);
      const Demonstration demo =
          MakeDemonstration(HighQuality(gains), plant, x0, T, kTarget, kSeed, c);
      const traj::LinearGaussianPolicy tvlg =
          LinearizeDemonstration(demo, plant, gps::testing::DefaultSubPolicy(), kSeed, c);
      // Eq. 18–19: the mean at x̄_t is ū_t.
      for (int t = 0; t < T; ++t) {
        const VectorXd at_nominal = tvlg.K[t] * demo.nominal.X.row(t).transpose() + tvlg.k[t];
        EXPECT_LT((at_nominal - demo.nominal.U.row(t).transpose()).norm(),
                  1e-12 * (1.0 + demo.nominal.U.row(t).norm() +
                           tvlg.K[t].norm() * demo.nominal.X.row(t).norm()));
      }
      const Rollout mean = RunRollout(plant, LinearGaussianMeanPolicy(tvlg), x0, T, kTarget);
      for (int t = 0; t <= T; ++t) {
        EXPECT_LT((mean.X.row(t).head<3>() - demo.nominal.X.row(t).head<3>()).norm(), 0.01) << t;
      }
    }
  }
}

// Residual metric. On fresh rollouts (streams "validation", never used by the fit) of the
// controller with N(0, v·I₄) input noise, per action channel i, pooled over 4 conditions × 20
// rollouts × T steps:  ratio_i = √( Σ (u_i − μ_i(x))² / Σ (u_i − ū_{t,i})² ), u = the controller's
// action (plus the nominal's own noise for a squiggly demonstration, i.e. what the TVLG mean is
// meant to predict), μ(x) = K_t x + k_t the TVLG mean, ū_t the nominal action. "pooled" sums over
// the channels as well. The same ratio for the exact linearisation ū_t + J_t (x − x̄_t), J_t the
// finite-difference Jacobian of the controller at x̄_t, is the best any linear model can do.
struct Residuals {
  Vector4d regression = Vector4d::Zero();
  Vector4d jacobian = Vector4d::Zero();
  double pooled = 0.0;
};

Residuals MeasureResiduals(const DemoSpec& spec, const SubPolicyOptions& options,
                           double validation_variance) {
  const sim::SimplifiedQuadcopter plant;
  const std::vector<Vector3d> positions = InitialPositions(kSeed, 4, "conditions");
  const TiltPrioritizedController controller(spec.gains, plant.params());
  Vector4d num = Vector4d::Zero(), num_jacobian = Vector4d::Zero(), den = Vector4d::Zero();
  for (int c = 0; c < 4; ++c) {
    const State x0 = sim::StateAtRest(positions[c]);
    const Demonstration demo = MakeDemonstration(spec, plant, x0, T, kTarget, kSeed, c);
    const traj::LinearGaussianPolicy tvlg = LinearizeDemonstration(demo, plant, options, kSeed, c);
    const PolicyFunction policy = ControllerPolicy(controller, demo.controller_target);
    std::vector<MatrixXd> J(T);
    for (int t = 0; t < T; ++t) {
      J[t] = gps::testing::NumericalJacobian(
          [&](const VectorXd& x) -> VectorXd {
            return controller.Compute(x, demo.controller_target);
          },
          demo.nominal.X.row(t).transpose());
    }
    for (int m = 0; m < 20; ++m) {
      RandomStream stream(kSeed, DemoStreamName("validation", c, m));
      const MatrixXd noise = demo.nominal_noise + DrawInputNoise(T, validation_variance, stream);
      const Rollout r = RunRollout(plant, policy, x0, T, kTarget, noise);
      for (int t = 0; t < T; ++t) {
        const VectorXd x = r.X.row(t).transpose();
        const VectorXd dx = x - demo.nominal.X.row(t).transpose();
        const Vector4d u = r.U_policy.row(t).transpose() + demo.nominal_noise.row(t).transpose();
        const Vector4d u_bar = demo.nominal.U.row(t).transpose();
        const Vector4d mu = tvlg.K[t] * x + tvlg.k[t];
        const Vector4d linear = u_bar + J[t] * dx;
        num += (u - mu).cwiseAbs2();
        num_jacobian += (u - linear).cwiseAbs2();
        den += (u - u_bar).cwiseAbs2();
      }
    }
  }
  Residuals result;
  result.regression = num.cwiseQuotient(den).cwiseSqrt();
  result.jacobian = num_jacobian.cwiseQuotient(den).cwiseSqrt();
  result.pooled = std::sqrt(num.sum() / den.sum());
  return result;
}

std::string Format(const Vector4d& v) {
  return std::to_string(v(0)) + " " + std::to_string(v(1)) + " " + std::to_string(v(2)) + " " +
         std::to_string(v(3));
}

TEST(DemonstrationTest, LinearizationPredictsTheControllerOnFreshRollouts) {
  const DemoSpec spec = HighQuality(ControllerGains::Smooth());
  // Default settings (regression noise 1e-2), validated at the same noise. At this spread the
  // controller is itself markedly nonlinear in thrust (its first-order thrust response is to
  // z-errors only; horizontal errors enter quadratically), so even the exact linearisation leaves
  // ~30 % in thrust and ~4.5 % in the moments (measured: regression 0.34 0.056 0.058 0.003,
  // Jacobian 0.29 0.044 0.045 0.002). The regression must be about as good as the Jacobian.
  {
    const Residuals r = MeasureResiduals(spec, gps::testing::DefaultSubPolicy(), 1e-2);
    RecordProperty("default_regression", Format(r.regression));
    RecordProperty("default_jacobian", Format(r.jacobian));
    for (int i = 0; i < 4; ++i) EXPECT_LT(r.regression(i), 1.5 * r.jacobian(i) + 1e-3) << i;
    for (int i = 1; i < 4; ++i) EXPECT_LT(r.regression(i), 0.07) << i;
  }
  // Near-linear regime (regression and validation noise 1e-4): under 5 % pooled and per moment
  // (measured: 0.058 0.007 0.007 0.0005, pooled 0.015).
  {
    SubPolicyOptions options = gps::testing::DefaultSubPolicy();
    options.regression_noise_variance = 1e-4;
    const Residuals r = MeasureResiduals(spec, options, 1e-4);
    RecordProperty("small_noise_regression", Format(r.regression));
    EXPECT_LT(r.pooled, 0.05);
    for (int i = 1; i < 4; ++i) EXPECT_LT(r.regression(i), 0.05) << i;
    EXPECT_LT(r.regression(0), 0.10);
  }
}

TEST(DemonstrationTest, SubPolicyCovarianceFollowsTheSchedule) {
  const sim::SimplifiedQuadcopter plant;
  const State x0 = sim::StateAtRest(Vector3d(1, 0.5, -1));
  const Demonstration demo =
      MakeDemonstration(HighQuality(ControllerGains::Smooth()), plant, x0, T, kTarget, kSeed, 0);
  for (const VarianceScheduleDirection direction :
       {VarianceScheduleDirection::kAsPrinted, VarianceScheduleDirection::kReversed}) {
    SubPolicyOptions options = gps::testing::DefaultSubPolicy();
    options.schedule_direction = direction;
    options.regression_rollouts = 20;
    const traj::LinearGaussianPolicy tvlg = LinearizeDemonstration(demo, plant, options, kSeed, 0);
    const std::vector<double> schedule = VarianceSchedule(T, 1e-2, 1.0, direction);
    for (int t = 0; t < T; ++t) {
      EXPECT_TRUE(tvlg.cov[t].isApprox(schedule[t] * MatrixXd::Identity(4, 4), 1e-15));
    }
  }
}

TEST(DemonstrationTest, SameSeedSameBitsOtherSeedOtherGains) {
  const sim::SimplifiedQuadcopter plant;
  const State x0 = sim::StateAtRest(Vector3d(-1, 0.5, 1));
  DemoSpec spec;
  spec.kind = DemoKind::kSquiggly;
  spec.noise_variance = 0.3;
  const SubPolicyOptions options = gps::testing::DefaultSubPolicy();
  const traj::LinearGaussianPolicy a = MakeSubPolicy(spec, options, plant, x0, T, kTarget, 9, 2);
  const traj::LinearGaussianPolicy b = MakeSubPolicy(spec, options, plant, x0, T, kTarget, 9, 2);
  const traj::LinearGaussianPolicy c = MakeSubPolicy(spec, options, plant, x0, T, kTarget, 10, 2);
  for (int t = 0; t < T; ++t) {
    EXPECT_EQ(a.K[t], b.K[t]);
    EXPECT_EQ(a.k[t], b.k[t]);
    EXPECT_NE(a.k[t], c.k[t]);
  }
  // Dispatch: kRandom is the random sub-policy with σ²_init = options.sub_policy_variance.
  spec.kind = DemoKind::kRandom;
  const traj::LinearGaussianPolicy r = MakeSubPolicy(spec, options, plant, x0, T, kTarget, 9, 2);
  const traj::LinearGaussianPolicy expected = RandomSubPolicy(T, options.sub_policy_variance, 9, 2);
  for (int t = 0; t < T; ++t) EXPECT_EQ(r.k[t], expected.k[t]);
}

TEST(DemonstrationTest, TargetOffsetSettlesAtOffsetDistanceAndIsReproduced) {
  // Settling is judged on a 6 s run (the position loop is critically damped with a double pole at
  // −2 1/s: about 5 % of the initial error is left at 2.4 s).
  const sim::SimplifiedQuadcopter plant;
  const std::vector<Vector3d> positions = InitialPositions(kSeed, 4, "conditions");
  const Demonstration high_quality =
      MakeDemonstration(HighQuality(ControllerGains::Thesis()), plant,
                        sim::StateAtRest(positions[0]), T, kTarget, kSeed, 0);
  for (const double d : {0.25, 1.0}) {
    SCOPED_TRACE(d);
    DemoSpec spec;
    spec.kind = DemoKind::kTargetOffset;
    spec.target_offset_m = d;
    EXPECT_EQ(ControllerTarget(spec, Vector3d(1, 2, 3)), Vector3d(1 + d, 2 + d, 3 + d));
    for (int c = 0; c < 4; ++c) {
      const Demonstration demo =
          MakeDemonstration(spec, plant, sim::StateAtRest(positions[c]), 200, kTarget, kSeed, c);
      EXPECT_EQ(demo.controller_target, d * Vector3d::Ones());
      for (int t = 134; t <= 200; ++t) {
        EXPECT_NEAR(demo.nominal.target_distance(t), d * std::sqrt(3.0), 0.02 * d * std::sqrt(3.0));
      }
    }
    // Within the horizon its cost (w.r.t. the true target) exceeds the high-quality one.
    const Demonstration demo =
        MakeDemonstration(spec, plant, sim::StateAtRest(positions[0]), T, kTarget, kSeed, 0);
    EXPECT_GT(demo.nominal.Cost(), high_quality.nominal.Cost());
    spec.gains = ControllerGains::Smooth();
    const Demonstration smooth =
        MakeDemonstration(spec, plant, sim::StateAtRest(positions[0]), T, kTarget, kSeed, 0);
    const traj::LinearGaussianPolicy tvlg =
        LinearizeDemonstration(smooth, plant, gps::testing::DefaultSubPolicy(), kSeed, 0);
    const Rollout mean = RunRollout(plant, LinearGaussianMeanPolicy(tvlg),
                                    sim::StateAtRest(positions[0]), T, kTarget);
    EXPECT_LT((mean.X.leftCols(3) - smooth.nominal.X.leftCols(3)).rowwise().norm().maxCoeff(),
              0.01);
  }
}

// Calls f(seed, condition, x0) for the 80 seeded conditions (seeds 1..20 × 4, at rest) that the
// squiggly tests measure over.
template <typename F>
void ForEachSeededCondition(F&& f) {
  for (std::uint64_t seed = 1; seed <= 20; ++seed) {
    const std::vector<Vector3d> positions = InitialPositions(seed, 4, "conditions");
    for (int c = 0; c < 4; ++c) f(seed, c, sim::StateAtRest(positions[c]));
  }
}

TEST(DemonstrationTest, WhiteSquigglyNominalIsOneNoisyRollout) {
  const sim::SimplifiedQuadcopter plant;
  const double s = 7.5;
  DemoSpec spec;
  spec.kind = DemoKind::kSquiggly;
  spec.squiggly = SquigglyNoise::kWhite;
  spec.noise_variance = s;
  // The injected noise is N(0, s·I₄) from the "squiggly" stream of each condition, and the recorded
  // action is controller output + noise. 20 seeds × 4 conditions × 80 × 4 = 25600 draws: variance
  // within 4 % (sd of the estimate ≈ 0.9 %), mean within 5 sd.
  double sum = 0.0, sum_sq = 0.0, squiggly_cost = 0.0, high_quality_cost = 0.0;
  int n = 0;
  ForEachSeededCondition([&](std::uint64_t seed, int c, const State& x0) {
    const Demonstration demo = MakeDemonstration(spec, plant, x0, T, kTarget, seed, c);
    RandomStream stream(seed, DemoStreamName("squiggly", c));
    ASSERT_EQ(demo.nominal_noise, DrawInputNoise(T, s, stream));
    ASSERT_EQ(demo.nominal.U, demo.nominal.U_policy + demo.nominal_noise);
    sum += demo.nominal_noise.sum();
    sum_sq += demo.nominal_noise.squaredNorm();
    n += static_cast<int>(demo.nominal_noise.size());
    squiggly_cost += demo.nominal.Cost();
    high_quality_cost +=
        MakeDemonstration(HighQuality(spec.gains), plant, x0, T, kTarget, seed, c).nominal.Cost();
  });
  EXPECT_NEAR(sum / n, 0.0, 5.0 * std::sqrt(s / n));
  EXPECT_NEAR(sum_sq / n / s, 1.0, 0.04);
  EXPECT_GT(squiggly_cost, high_quality_cost);
}

TEST(DemonstrationTest, SmoothedSquigglyNoiseIsTheReferenceGeneratorScaledAndMostlyStaysInTheBall) {
  // The smoothed reading: s is the σ (steps) of the reference's noise filter, unit variance per
  // input after renormalisation, times squiggly_std.
  const sim::SimplifiedQuadcopter plant;
  DemoSpec spec;
  spec.kind = DemoKind::kSquiggly;
  ASSERT_EQ(spec.squiggly, SquigglyNoise::kSmoothed);  // the default reading
  for (const double s : {7.5, 15.0}) {
    SCOPED_TRACE(s);
    spec.noise_variance = s;
    int unstable = 0, white_unstable = 0;
    double lag1 = 0.0, cost = 0.0, high_quality_cost = 0.0;
    int columns = 0;
    ForEachSeededCondition([&](std::uint64_t seed, int c, const State& x0) {
      const Demonstration demo = MakeDemonstration(spec, plant, x0, T, kTarget, seed, c);
      RandomStream stream(seed, DemoStreamName("squiggly", c));
      // The reference's generate_noise shape: σ = s steps, 4σ truncation, renormalised.
      NoiseOptions shape;
      shape.smooth = true;
      shape.smooth_sigma_steps = s;
      shape.renormalise = true;
      shape.truncate_sigmas = 4.0;
      NoiseGenerator generator(T, 4, shape);
      MatrixXd expected(T, 4);
      generator.Generate(&stream, expected);
      ASSERT_EQ(demo.nominal_noise, spec.squiggly_std * expected);
      ASSERT_EQ(demo.nominal.U, demo.nominal.U_policy + demo.nominal_noise);
      for (int j = 0; j < 4; ++j) {
        const Eigen::VectorXd col = demo.nominal_noise.col(j);
        const double mean = col.mean();
        // Population variance std² exactly (renormalised), up to rounding.
        EXPECT_NEAR((col.array() - mean).square().mean(), spec.squiggly_std * spec.squiggly_std,
                    1e-12);
        const Eigen::VectorXd d = col.array() - mean;
        lag1 += d.head(T - 1).dot(d.tail(T - 1)) / d.squaredNorm();
        ++columns;
      }
      unstable += demo.nominal.Unstable() ? 1 : 0;
      DemoSpec white = spec;
      white.squiggly = SquigglyNoise::kWhite;
      white_unstable += MakeDemonstration(white, plant, x0, T, kTarget, seed, c).nominal.Unstable();
      cost += demo.nominal.Cost();
      high_quality_cost +=
          MakeDemonstration(HighQuality(spec.gains), plant, x0, T, kTarget, seed, c).nominal.Cost();
    });
    // Slow, wandering noise: neighbouring steps almost equal (white noise would give ≈ 0).
    EXPECT_GT(lag1 / columns, 0.9);
    // The thesis reports no unstable E5 (s = 7.5) trajectory and some for E6 (s = 15, fig. 8). The
    // smoothed demonstrations stay in the ball (none of 80 at 7.5, 2 of 80 at 15, measured); the
    // white reading of the same s leaves it in most of the same 80. Both are worse than the clean
    // demonstrations.
    EXPECT_LE(unstable, s < 10.0 ? 0 : 4);  // at most 5 % at s = 15
    EXPECT_GT(white_unstable, 40);
    EXPECT_GT(cost, high_quality_cost);
    RecordProperty("smoothed_squiggly_cost_ratio_s" + std::to_string(static_cast<int>(s)),
                   std::to_string(cost / high_quality_cost));
    RecordProperty("smoothed_squiggly_unstable_s" + std::to_string(static_cast<int>(s)), unstable);
    RecordProperty("white_squiggly_unstable_s" + std::to_string(static_cast<int>(s)),
                   white_unstable);
  }
  spec.noise_variance = 0.0;
  EXPECT_FALSE(spec.IsValid());  // a filter needs σ > 0
}

TEST(DemonstrationTest, LinearizedSquigglyDemonstrationReproducesItsNominal) {
  const sim::SimplifiedQuadcopter plant;
  const std::vector<Vector3d> positions = InitialPositions(kSeed, 4, "conditions");
  for (const double s : {0.3, 7.5}) {
    SCOPED_TRACE(s);
    DemoSpec spec;
    spec.kind = DemoKind::kSquiggly;
    spec.noise_variance = s;
    spec.gains = ControllerGains::Smooth();
    const State x0 = sim::StateAtRest(positions[1]);
    const Demonstration demo = MakeDemonstration(spec, plant, x0, T, kTarget, kSeed, 1);
    const Demonstration clean =
        MakeDemonstration(HighQuality(spec.gains), plant, x0, T, kTarget, kSeed, 1);
    EXPECT_GT((demo.nominal.X - clean.nominal.X).norm(), 1e-3);  // it is squiggly
    const traj::LinearGaussianPolicy tvlg =
        LinearizeDemonstration(demo, plant, gps::testing::DefaultSubPolicy(), kSeed, 1);
    const Rollout mean = RunRollout(plant, LinearGaussianMeanPolicy(tvlg), x0, T, kTarget);
    EXPECT_LT((mean.X.leftCols(3) - demo.nominal.X.leftCols(3)).rowwise().norm().maxCoeff(), 0.01);
  }
  // Its mean predicts controller + nominal noise on fresh rollouts (metric above), s = 0.3.
  DemoSpec spec;
  spec.kind = DemoKind::kSquiggly;
  spec.noise_variance = 0.3;
  spec.gains = ControllerGains::Smooth();
  SubPolicyOptions options = gps::testing::DefaultSubPolicy();
  options.regression_noise_variance = 1e-4;
  const Residuals r = MeasureResiduals(spec, options, 1e-4);
  RecordProperty("squiggly_small_noise_regression", Format(r.regression));
  EXPECT_LT(r.pooled, 0.05);
}

// ---- the regression itself, on synthetic data with a known answer --------------------------

// N rollouts of T steps whose states are standard normal and whose "controller outputs" are exactly
// A x + b_t (one gain for every step, a different intercept per step).
std::vector<Rollout> LinearData(int N, int steps, const MatrixXd& A, RandomStream& rng) {
  std::vector<Rollout> rollouts(N);
  for (Rollout& r : rollouts) {
    r.X.resize(steps + 1, 13);
    rng.FillNormal(r.X);
    r.U_policy.resize(steps, 4);
    r.U = r.U_policy;
    for (int t = 0; t < steps; ++t) {
      r.U_policy.row(t) = (A * r.X.row(t).transpose()).transpose();
      r.U_policy.row(t).array() += 10.0 * t;  // per-step intercept b_t
    }
  }
  return rollouts;
}

TEST(RegressFeedbackGainsTest, RecoversExactLinearGainsWithAndWithoutPooling) {
  RandomStream rng(5, "linear_data");
  MatrixXd A(4, 13);
  rng.FillNormal(A);
  const std::vector<Rollout> rollouts = LinearData(20, 12, A, rng);
  for (const int w : {0, 1, 3}) {
    SCOPED_TRACE(w);
    SubPolicyOptions options = gps::testing::DefaultSubPolicy();
    options.pooling_half_width = w;
    options.ridge_lambda = 1e-12;
    const std::vector<MatrixXd> K = RegressFeedbackGains(rollouts, options);
    ASSERT_EQ(K.size(), 12u);
    // 20 points in 13 dimensions (more with pooling): exact up to the λ bias (~1e-12/20).
    // Pooling without per-step centring would mix the intercepts 10 t into the gains.
    for (const MatrixXd& K_t : K) EXPECT_TRUE(gps::testing::MatricesNear(K_t, A, 1e-9));
  }
}

TEST(RegressFeedbackGainsTest, PoolingWindowIsClippedAndZeroWidthIsPerStep) {
  // Gains that change with t: pooling w = 0 must recover each step's own gain, and w ≥ 1 the
  // least-squares gain of the clipped window (at t = 0 the window is steps 0..w only).
  RandomStream rng(6, "switching_data");
  MatrixXd A0(4, 13), A1(4, 13);
  rng.FillNormal(A0);
  rng.FillNormal(A1);
  std::vector<Rollout> rollouts = LinearData(30, 6, A0, rng);
  for (Rollout& r : rollouts) {
    for (int t = 3; t < 6; ++t) r.U_policy.row(t) = (A1 * r.X.row(t).transpose()).transpose();
  }
  SubPolicyOptions options = gps::testing::DefaultSubPolicy();
  options.ridge_lambda = 1e-12;
  const std::vector<MatrixXd> per_step = RegressFeedbackGains(rollouts, options);
  for (int t = 0; t < 6; ++t) {
    EXPECT_TRUE(gps::testing::MatricesNear(per_step[t], t < 3 ? A0 : A1, 1e-9)) << t;
  }
  options.pooling_half_width = 2;
  const std::vector<MatrixXd> pooled = RegressFeedbackGains(rollouts, options);
  EXPECT_TRUE(gps::testing::MatricesNear(pooled[0], A0, 1e-9));   // window 0..2
  EXPECT_TRUE(gps::testing::MatricesNear(pooled[5], A1, 1e-9));   // window 3..5
  EXPECT_FALSE(gps::testing::MatricesNear(pooled[2], A0, 1e-3));  // window 0..4 mixes the two
}

TEST(RegressFeedbackGainsTest, RelativeRidgeShrinksBy1PlusLambdaAndIsScaleInvariant) {
  RandomStream rng(7, "ridge_data");
  MatrixXd A = MatrixXd::Zero(4, 13);
  A.col(4) << 1.0, -2.0, 3.0, 0.5;
  std::vector<Rollout> rollouts = LinearData(25, 3, A, rng);
  // Only state 4 varies: one regressor, so K = K_ols / (1 + λ_rel) exactly (absolute λ ≈ 0).
  for (Rollout& r : rollouts) {
    for (int j = 0; j < 13; ++j) {
      if (j != 4) r.X.col(j).setConstant(0.5);
    }
  }
  SubPolicyOptions options = gps::testing::DefaultSubPolicy();
  options.ridge_lambda = 1e-300;
  options.ridge_lambda_relative = 0.25;
  const std::vector<MatrixXd> K = RegressFeedbackGains(rollouts, options);
  for (const MatrixXd& K_t : K) EXPECT_TRUE(gps::testing::MatricesNear(K_t, A / 1.25, 1e-12));
  // Scaling a state by c scales its gain column by 1/c: the relative ridge sees standardised
  // states. (An absolute λ would not: it shrinks small-scale states more.)
  std::vector<Rollout> scaled = LinearData(25, 3, MatrixXd::Zero(4, 13), rng);
  std::vector<Rollout> original = scaled;
  MatrixXd B(4, 13);
  rng.FillNormal(B);
  for (int n = 0; n < 25; ++n) {
    for (int t = 0; t < 3; ++t) {
      original[n].U_policy.row(t) = (B * original[n].X.row(t).transpose()).transpose();
      original[n].U_policy(t, 0) += 0.3 * rng.Normal();  // noise, so that the ridge matters
    }
    scaled[n].U_policy = original[n].U_policy;
    scaled[n].X.col(2) *= 1e-3;
  }
  options.ridge_lambda_relative = 0.1;
  const std::vector<MatrixXd> K_original = RegressFeedbackGains(original, options);
  const std::vector<MatrixXd> K_scaled = RegressFeedbackGains(scaled, options);
  for (int t = 0; t < 3; ++t) {
    MatrixXd expected = K_original[t];
    expected.col(2) *= 1e3;
    EXPECT_TRUE(gps::testing::MatricesNear(K_scaled[t], expected, 1e-8 * expected.norm()));
  }
}

TEST(RegressFeedbackGainsTest, LinearizeDemonstrationIsRolloutsThenRegression) {
  const sim::SimplifiedQuadcopter plant;
  const State x0 = sim::StateAtRest(Vector3d(1, -0.5, 0.5));
  const Demonstration demo =
      MakeDemonstration(HighQuality(ControllerGains::Smooth()), plant, x0, T, kTarget, kSeed, 1);
  SubPolicyOptions options = gps::testing::DefaultSubPolicy();
  options.regression_rollouts = 12;
  options.pooling_half_width = 1;
  options.ridge_lambda_relative = 1e-2;
  const std::vector<Rollout> rollouts = RegressionRollouts(demo, plant, options, kSeed, 1);
  ASSERT_EQ(rollouts.size(), 12u);
  const TiltPrioritizedController controller(ControllerGains::Smooth(), plant.params());
  RandomStream stream(kSeed, DemoStreamName("regression", 1, 7));
  const Rollout expected = RunRollout(plant, ControllerPolicy(controller, kTarget), x0, T, kTarget,
                                      DrawInputNoise(T, options.regression_noise_variance, stream));
  EXPECT_EQ(rollouts[7].X, expected.X);
  EXPECT_EQ(rollouts[7].U_policy, expected.U_policy);
  const std::vector<MatrixXd> K = RegressFeedbackGains(rollouts, options);
  const traj::LinearGaussianPolicy tvlg = LinearizeDemonstration(demo, plant, options, kSeed, 1);
  for (int t = 0; t < T; ++t) EXPECT_EQ(tvlg.K[t], K[t]) << t;
}

// The cause of the thesis-gain first-iteration instability (see the study program
// control_subpolicy_study): with K_ω,z·dt ≈ 147 the yaw-rate loop is a bang-bang switch between the
// |Mz| limits whose period-2 limit cycles (ω_z alternating between a and a + 10.9 rad/s) are
// neutrally stable for a whole interval of a, i.e. of the mean yaw rate, so a 0.1 N·m perturbation
// picks a different yaw drift. The 40 regression rollouts therefore spread over the whole yaw
// circle (median attitude distance to the nominal > 1 rad after 0.6 s, measured 1.1–2.2), where
// no linear model in the 13 states can follow the body-frame controller; the smooth gains stay
// within ~0.1 rad. This pins that property, so that a change in the controller or the plant that
// removes (or worsens) it is noticed.
TEST(DemonstrationTest, ThesisGainsYawIsNotReproducibleAcrossRegressionRollouts) {
  const sim::SimplifiedQuadcopter plant;
  const std::vector<Vector3d> positions = InitialPositions(0, 4, "conditions");
  for (const ControllerGains& gains : {ControllerGains::Thesis(), ControllerGains::Smooth()}) {
    const bool thesis = gains.K_omega.z() > 100.0;
    for (int c = 0; c < 4; ++c) {
      SCOPED_TRACE(c);
      const Demonstration demo = MakeDemonstration(
          HighQuality(gains), plant, sim::StateAtRest(positions[c]), T, kTarget, 0, c);
      const std::vector<Rollout> rollouts =
          RegressionRollouts(demo, plant, gps::testing::DefaultSubPolicy(), 0, c);
      for (const int t : {20, 40, 79}) {
        std::vector<double> distance;
        const Eigen::Quaterniond q_bar = sim::AttitudeOf(demo.nominal.X.row(t).transpose());
        for (const Rollout& r : rollouts) {
          distance.push_back(q_bar.angularDistance(sim::AttitudeOf(r.X.row(t).transpose())));
        }
        std::nth_element(distance.begin(), distance.begin() + 20, distance.end());
        if (thesis) {
          EXPECT_GT(distance[20], 0.8) << t;
        } else {
          EXPECT_LT(distance[20], 0.2) << t;
        }
      }
    }
  }
}

TEST(DemonstrationTest, InvalidSettingsThrow) {
  const sim::SimplifiedQuadcopter plant;
  const State x0 = sim::StateAtRest(Vector3d(1, 1, 1));
  DemoSpec spec;
  spec.kind = DemoKind::kRandom;
  EXPECT_THROW(MakeDemonstration(spec, plant, x0, T, kTarget, 1, 0), std::invalid_argument);
  spec.kind = DemoKind::kTargetOffset;
  spec.target_offset_m = -1.0;
  std::string why;
  EXPECT_FALSE(spec.IsValid(&why));
  EXPECT_FALSE(why.empty());
  EXPECT_THROW(MakeDemonstration(spec, plant, x0, T, kTarget, 1, 0), std::invalid_argument);
  const Demonstration demo = MakeDemonstration(DemoSpec{}, plant, x0, T, kTarget, 1, 0);
  SubPolicyOptions options = gps::testing::DefaultSubPolicy();
  options.regression_rollouts = 1;
  EXPECT_FALSE(options.IsValid());
  EXPECT_THROW(LinearizeDemonstration(demo, plant, options, 1, 0), std::invalid_argument);
  options = gps::testing::DefaultSubPolicy();
  options.pooling_half_width = -1;
  EXPECT_FALSE(options.IsValid());
  EXPECT_THROW(RegressionRollouts(demo, plant, options, 1, 0), std::invalid_argument);
  options = gps::testing::DefaultSubPolicy();
  options.ridge_lambda_relative = -1e-3;
  EXPECT_FALSE(options.IsValid(&why));
  EXPECT_NE(why.find("relative"), std::string::npos);
  EXPECT_THROW(
      RegressFeedbackGains(RegressionRollouts(demo, plant, gps::testing::DefaultSubPolicy(), 1, 0),
                           options),
      std::invalid_argument);
  // The schema holds the defaults (mdgps::DefaultOptions); the struct's own zero state is rejected.
  EXPECT_FALSE(SubPolicyOptions{}.IsValid(&why));
  EXPECT_NE(why.find("rollouts"), std::string::npos);
  EXPECT_THROW(RegressionRollouts(demo, plant, SubPolicyOptions{}, 1, 0), std::invalid_argument);
}

}  // namespace
}  // namespace gps::control
