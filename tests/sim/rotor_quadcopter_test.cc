#include "gps/sim/rotor_quadcopter.h"

#include <cmath>
#include <cstdlib>
#include <new>
#include <stdexcept>

#include <gtest/gtest.h>
#include <Eigen/Core>
#include <Eigen/Geometry>

#include "gps/base/random.h"
#include "gps/sim/quadcopter.h"
#include "gps/testing/allocation_counter.h"
#include "gps/testing/numdiff.h"

namespace {
void* volatile g_probe_sink = nullptr;
}  // namespace

namespace gps::sim {
namespace {

using Eigen::Vector3d;
using I = StateIndex;

const RotorParams kParams{};

MotorVector PropRates(const RotorState& x) { return x.tail<kMotorCount>(); }

double HoverRate() {
  return std::sqrt(kParams.body.mass_kg * kParams.body.gravity_mps2 /
                   (4 * kParams.lift_coefficient));
}

// Commands well inside the motors' range: no motor saturates at steady state or reverses.
Action RandomFeasibleCommand(RandomStream& rng) {
  return Action(rng.Uniform(3.0, 12.0), rng.Uniform(-0.3, 0.3), rng.Uniform(-0.3, 0.3),
                rng.Uniform(-0.02, 0.02));
}

TEST(RotorQuadcopterTest, SimplifiedLimitsAreThesisD36) {
  const RotorQuadcopter plant;
  const Action limits = plant.SimplifiedLimits();
  const double alpha_max = std::sqrt(0.8 / 1.140e-7);  // eq. D.35
  const double f_max = 4 * 2.98e-6 * alpha_max * alpha_max;
  EXPECT_NEAR(limits(0), f_max, 1e-12 * f_max);
  EXPECT_NEAR(limits(1), 0.225 * f_max, 1e-12 * f_max);
  EXPECT_NEAR(limits(2), 0.225 * f_max, 1e-12 * f_max);
  EXPECT_DOUBLE_EQ(limits(3), 3.2);
  // The thesis prints three significant figures: 83.6, 18.8, 18.8, 3.20.
  EXPECT_NEAR(limits(0), 83.6, 0.05);
  EXPECT_NEAR(limits(1), 18.8, 0.05);
  EXPECT_NEAR(limits(2), 18.8, 0.05);
  // And they are the simplified plant's default clamp.
  EXPECT_TRUE(testing::MatricesNear(limits, QuadcopterParams{}.action_limit, 0.05));
}

TEST(RotorQuadcopterTest, GeometryIsCrossProductOfArmsAndThrust) {
  // BodyWrench's moment formulas against Σ r_i × f_i computed with explicit 3-D cross products.
  const RotorQuadcopter plant;
  const Eigen::Matrix<double, kMotorCount, 2> signs = RotorQuadcopter::MotorSigns();
  RandomStream rng(1, "geometry");
  for (int trial = 0; trial < 50; ++trial) {
    RotorState x = plant.HoverAt(Vector3d::Zero());
    MotorVector torque;
    for (int i = 0; i < kMotorCount; ++i) {
      x(kPropRateIndex + i) = rng.Uniform(-2000, 2000);
      torque(i) = rng.Uniform(-0.8, 0.8);
    }
    Vector3d moment = Vector3d::Zero();
    double thrust = 0;
    for (int i = 0; i < kMotorCount; ++i) {
      const Vector3d r(signs(i, 0) * kParams.arm_x_m, signs(i, 1) * kParams.arm_y_m, 0);
      const double alpha = x(kPropRateIndex + i);
      const Vector3d f(0, 0, kParams.lift_coefficient * alpha * std::abs(alpha));
      moment += r.cross(f);                                                        // eq. D.14
      moment -= torque(i) * Vector3d(0, 0, RotorQuadcopter::SpinDirections()(i));  // eq. D.15
      thrust += f.z();
    }
    const Action wrench = plant.BodyWrench(x, torque);
    EXPECT_NEAR(wrench(0), thrust, 1e-12 * std::max(1.0, std::abs(thrust)));
    EXPECT_TRUE(testing::MatricesNear(wrench.tail<3>(), moment, 1e-12 * (1 + moment.norm())));
  }
}

TEST(RotorQuadcopterTest, MixingReproducesPrintedD32Signs) {
  // Pure Mx raises motors 3, 4 (+y side) and lowers 1, 2: pattern (−, −, +, +); pure My raises
  // 1, 4 (−x side): (+, −, −, +) — the printed vectors of eq. D.32, its lost element being +1.
  const RotorQuadcopter plant;
  const Action hover(kParams.body.mass_kg * kParams.body.gravity_mps2, 0, 0, 0);
  const MotorVector base = plant.SteadyStateRates(hover);
  const MotorVector dx = plant.SteadyStateRates(hover + Action(0, 0.01, 0, 0)) - base;
  const MotorVector dy = plant.SteadyStateRates(hover + Action(0, 0, 0.01, 0)) - base;
  EXPECT_EQ(dx.cwiseSign(), MotorVector(-1, -1, 1, 1));
  EXPECT_EQ(dy.cwiseSign(), MotorVector(1, -1, -1, 1));
  // At steady state a positive Mz spins up the s = −1 props (2, 4): their larger drag torque's
  // reaction is +z.
  const MotorVector dz = plant.SteadyStateRates(hover + Action(0, 0, 0, 0.01)) - base;
  EXPECT_EQ(dz.cwiseSign(), MotorVector(-1, 1, -1, 1));
}

TEST(RotorQuadcopterTest, AtSteadyStateRealisedWrenchEqualsCommand) {
  // Hold a command long enough for the rate loop to settle, then the thrust and moments the rotors
  // exert must equal the command: Mz at every instant (the torques' spin mode), F, Mx, My once the
  // rate loop has converged. From hover the motors first slew at ≈ 2e4 rad/s² (torque-limited, see
  // LargeRateStepIsTorqueLimited) by up to ~450 rad/s (≈ 25 ms); 60 ms is past that. The spin mode
  // of α still drifts toward the drag equilibrium at ≤ |Mz + s·τ_d|/I_p ≈ 600 rad/s² (sum of four),
  // a ramp the rate loop follows with lag I_p/K_α: α trails α_ref by ≲ 5e-3 rad/s, i.e.
  // ≲ 2 k_l α_h · 5e-3 ≈ 2e-5 N of thrust per motor. Tolerance 3e-5 (measured ≤ 4e-6).
  const RotorQuadcopter plant(kParams, 0.06, 1e-5);
  RandomStream rng(2, "steady wrench");
  for (int trial = 0; trial < 30; ++trial) {
    const Action u = RandomFeasibleCommand(rng);
    const RotorState x = plant.Step(plant.HoverAt(Vector3d::Zero()), u);
    const Action realised = plant.BodyWrench(x, plant.MotorTorques(x, u));
    EXPECT_TRUE(testing::MatricesNear(realised, u, 3e-5)) << "command " << u.transpose();
  }
}

TEST(RotorQuadcopterTest, AtSteadyStateBodyDerivativeEqualsSimplifiedModel) {
  // With the propellers at α_ref, the rotor plant's body equations are the simplified model's for the
  // same command, at any (moving, tilted, spinning) body state: that is the thesis's D.2.1 argument.
  const RotorQuadcopter rotor;
  const SimplifiedQuadcopter simplified;
  RandomStream rng(3, "steady derivative");
  for (int trial = 0; trial < 30; ++trial) {
    const Action u = RandomFeasibleCommand(rng);
    State body;
    for (int i = 0; i < kStateDim; ++i) body(i) = rng.Uniform(-3, 3);
    body.segment<4>(I::kQuaternion).normalize();
    const RotorState x = RotorQuadcopter::Join(body, rotor.SteadyStateRates(u));
    const RotorState xdot = rotor.Derivative(x, rotor.MotorTorques(x, u));
    const State expected = simplified.Derivative(body, u);
    EXPECT_TRUE(testing::MatricesNear(xdot.head<kStateDim>(), expected, 1e-9 * expected.norm()));
    EXPECT_LT(xdot.tail<kMotorCount>().norm(), 1e-6);  // α̇ = 0: a steady state
  }
}

TEST(RotorQuadcopterTest, ReferenceRatesKeepTheSpinModeAndRealiseThrustAndTilt) {
  // The rate loop's targets: thrust, Mx, My of k_l α_ref|α_ref| equal the command, and the spin
  // mode Σ s_i α_ref,i equals the current one (so the loop leaves the yaw to the torques).
  const RotorQuadcopter plant;
  const MotorVector s = RotorQuadcopter::SpinDirections();
  RandomStream rng(6, "reference rates");
  for (int trial = 0; trial < 200; ++trial) {
    const Action u = RandomFeasibleCommand(rng);
    RotorState x = plant.HoverAt(Vector3d::Zero());
    for (int i = 0; i < kMotorCount; ++i) x(kPropRateIndex + i) += rng.Uniform(-150, 150);
    const MotorVector alpha_ref = plant.ReferenceRates(x, u);
    EXPECT_NEAR(s.dot(alpha_ref), s.dot(PropRates(x)), 1e-9 * HoverRate());
    const RotorState at_ref = RotorQuadcopter::Join(RotorQuadcopter::Body(x), alpha_ref);
    const Action wrench = plant.BodyWrench(at_ref, MotorVector::Zero());
    EXPECT_TRUE(testing::MatricesNear(wrench.head<3>(), u.head<3>(), 1e-9 * u(0)));
  }
}

TEST(RotorQuadcopterTest, YawMomentIsRealisedAtOnce) {
  // The spin mode of the motor torques realises Mz from the first internal step on, while thrust
  // and tilt are still converging, as long as no motor torque clips at ±τ_max (a larger Mx/My
  // step clips, and the per-motor clip then leaks into the yaw until the slew is over).
  const RotorQuadcopter plant;
  RotorState x = plant.HoverAt(Vector3d::Zero());
  const Action u(kParams.body.mass_kg * kParams.body.gravity_mps2, 1e-3, -5e-4, 0.4);
  const Action first = plant.BodyWrench(x, plant.MotorTorques(x, u));
  EXPECT_NEAR(first(3), u(3), 1e-12);
  EXPECT_GT(std::abs(first(1) - u(1)), 1e-4);  // Mx not yet there
  const RotorQuadcopter one_step(kParams, 1e-5, 1e-5);
  for (int k = 0; k < 5; ++k) {
    x = one_step.Step(x, u);
    // Newton leaves ~1e-12 of spin mode in the feedback: tolerance 1e-9 N·m.
    EXPECT_NEAR(plant.BodyWrench(x, plant.MotorTorques(x, u))(3), u(3), 1e-9) << k;
  }
}

TEST(RotorQuadcopterTest, PropellerSpinModeSettlesAtTheDragEquilibrium) {
  // Held long enough (3 s ≈ 13 open-loop time constants I_p/(2 k_pd α_h) ≈ 0.24 s), the rates reach
  // the true steady state SteadyStateRates(u), where the yaw is carried by the drag differential.
  const RotorQuadcopter plant(kParams, 0.5, 1e-5);
  const Action u(6.0, 0.1, -0.05, 0.01);
  RotorState x = plant.HoverAt(Vector3d::Zero());
  for (int t = 0; t < 6; ++t) x = plant.Step(x, u);
  EXPECT_LT((PropRates(x) - plant.SteadyStateRates(u)).norm(), 1e-4);
  // The yaw differential is a real one: the s = −1 pair spins faster than with Mz = 0.
  const MotorVector without_yaw = plant.SteadyStateRates(Action(6.0, 0.1, -0.05, 0.0));
  EXPECT_GT(PropRates(x)(1) - without_yaw(1), 1.0);
}

TEST(RotorQuadcopterTest, HoverStaysPut) {
  const RotorQuadcopter plant;
  const Vector3d p0(-1.0, 0.5, 1.5);
  const RotorState start = plant.HoverAt(p0);
  EXPECT_NEAR(PropRates(start).minCoeff(), HoverRate(), 1e-12 * HoverRate());
  EXPECT_NEAR(PropRates(start).maxCoeff(), HoverRate(), 1e-12 * HoverRate());
  const Action hover(kParams.body.mass_kg * kParams.body.gravity_mps2, 0, 0, 0);
  RotorState x = start;
  for (int t = 0; t < 80; ++t) x = plant.Step(x, hover);  // 2.4 s, 240 000 internal steps
  EXPECT_LT((x.head<3>() - p0).norm(), 1e-9);
  EXPECT_LT(x.segment<3>(I::kRate).norm(), 1e-12);
  EXPECT_LT((PropRates(x) - PropRates(start)).norm(), 1e-9);
}

// Drives the rate loop from hover with a thrust command whose reference rate is `step` rad/s above
// hover on every motor, one internal step per Step() call; returns α_1 − α_hover per step.
std::vector<double> RateStepResponse(double step, int steps) {
  const RotorQuadcopter plant(kParams, 1e-5, 1e-5);
  const double alpha_ref = HoverRate() + step;
  const Action u(4 * kParams.lift_coefficient * alpha_ref * alpha_ref, 0, 0, 0);
  RotorState x = plant.HoverAt(Vector3d::Zero());
  std::vector<double> response;
  for (int k = 0; k < steps; ++k) {
    x = plant.Step(x, u);
    response.push_back(x(kPropRateIndex) - HoverRate());
  }
  return response;
}

TEST(RotorQuadcopterTest, SmallRateStepSettlesWithin2e4Seconds) {
  // Figure D.1: a motor-rate step settles in under 2e-4 s. Inside the unsaturated range
  // (|K_α Δα| + τ_d < τ_max) the loop is first order, time constant I_p/K_α = 3.4e-5 s.
  const double step = 0.5;  // rad/s
  const std::vector<double> r = RateStepResponse(step, 40);
  for (std::size_t k = 1; k < r.size(); ++k) ASSERT_GE(r[k], r[k - 1]) << "monotone, k " << k;
  EXPECT_LE(r.back(), step * (1 + 1e-9));  // no overshoot
  // After 3e-5 s (≈ one time constant) between 50% and 80% of the step is done: a real lag.
  EXPECT_GT(r[2], 0.5 * step);
  EXPECT_LT(r[2], 0.8 * step);
  // Within 2% at 2e-4 s (step 20).
  EXPECT_NEAR(r[19], step, 0.02 * step);
}

TEST(RotorQuadcopterTest, LargeRateStepIsTorqueLimited) {
  // A 300 rad/s step saturates the motor torque: α̇ = (τ_max − k_pd α²)/I_p ≈ 2.25e4 rad/s², so the
  // first 1e-4 s gain ≈ 2.25 rad/s (the drag grows by < 0.5% over it: tolerance 1%).
  const std::vector<double> r = RateStepResponse(300.0, 10);
  const double rate =
      (kParams.max_motor_torque_nm - kParams.drag_torque_coefficient * HoverRate() * HoverRate()) /
      kParams.propeller_inertia_kgm2;
  EXPECT_NEAR(r.back(), rate * 1e-4, 0.01 * rate * 1e-4);
  const RotorQuadcopter plant;
  const RotorState x = plant.HoverAt(Vector3d::Zero());
  const MotorVector tau = plant.MotorTorques(x, Action(80.0, 0, 0, 0));
  EXPECT_EQ(tau, MotorVector::Constant(kParams.max_motor_torque_nm));
}

TEST(RotorQuadcopterTest, OpenLoopPeriodLagsSimplifiedByRotorTimeConstant) {
  // A small roll command from hover over one 0.03 s period: the simplified plant applies Mx at
  // once, the rotor plant after its first-order lag T = I_p/K_α (discretely h/(1 − 0.702) ≈ T),
  // so ω_x,rotor ≈ ω_x,simplified (1 − T/dt): relative shortfall ≈ 1.1e-3 (±20%).
  const RotorQuadcopter rotor;
  const SimplifiedQuadcopter simplified;
  const Action u(kParams.body.mass_kg * kParams.body.gravity_mps2, 1e-3, 0, 0);
  const double w_rotor = rotor.Step(rotor.HoverAt(Vector3d::Zero()), u)(I::kRate);
  const double w_simple = simplified.Step(StateAtRest(Vector3d::Zero()), u)(I::kRate);
  const double shortfall = 1 - w_rotor / w_simple;
  const double predicted = kParams.propeller_inertia_kgm2 / kParams.rate_gain / 0.03;
  EXPECT_NEAR(shortfall, predicted, 0.2 * predicted);
}

TEST(RotorQuadcopterTest, ThesisYawFeedforwardRealisesAlmostNoSteadyYaw) {
  // Eq. D.31 as printed: τ_z,ref shifts the steady rates by τ_z,ref/K_α = ∓Mz/4 and the drag
  // differential that results gives Mz_realised = 2 k_pd α_h Mz/K_α (≈ 1.4e-4 Mz) — the reason
  // the default allocation puts the yaw into the reference rates instead.
  RotorParams params = kParams;
  params.yaw_allocation = YawAllocation::kThesisAsPrinted;
  const RotorQuadcopter plant(params, 2e-3, 1e-5);  // small rate changes: settled after 2 ms
  const double mz = 0.1;
  const Action u(kParams.body.mass_kg * kParams.body.gravity_mps2, 0, 0, mz);
  const RotorState x = plant.Step(plant.HoverAt(Vector3d::Zero()), u);
  const Action realised = plant.BodyWrench(x, plant.MotorTorques(x, u));
  const double predicted =
      2 * kParams.drag_torque_coefficient * HoverRate() / kParams.rate_gain * mz;
  EXPECT_NEAR(realised(3), predicted, 1e-3 * predicted);
  EXPECT_LT(realised(3), 1e-3 * mz);
  // Thrust and tilt moments are still realised, except that the ∓Mz/(4 K_α) rate shift adds
  // 4 k_l (Mz/(4 K_α))² of thrust (its first-order part cancels between the spin directions).
  const double shift = mz / (4 * kParams.rate_gain);
  EXPECT_NEAR(realised(0) - u(0), 4 * kParams.lift_coefficient * shift * shift, 1e-12);
  EXPECT_NEAR(realised(1), 0, 1e-12);
  EXPECT_NEAR(realised(2), 0, 1e-12);
}

TEST(RotorQuadcopterTest, StepClampsTheCommandLikeTheSimplifiedPlant) {
  const RotorQuadcopter plant(kParams, 1e-3, 1e-5);
  const RotorState x = plant.HoverAt(Vector3d::Zero());
  const Action big(500, -40, 40, 10);
  EXPECT_EQ(plant.Step(x, big), plant.Step(x, SimplifiedQuadcopter().Clamp(big)));
}

TEST(RotorQuadcopterTest, JoinAndBodyRoundTrip) {
  RandomStream rng(4, "join");
  State body;
  MotorVector alpha;
  for (int i = 0; i < kStateDim; ++i) body(i) = rng.Normal();
  for (int i = 0; i < kMotorCount; ++i) alpha(i) = rng.Normal();
  const RotorState x = RotorQuadcopter::Join(body, alpha);
  EXPECT_EQ(RotorQuadcopter::Body(x), body);
  EXPECT_EQ(PropRates(x), alpha);
}

TEST(RotorQuadcopterTest, StepsDoNotAllocate) {
  const RotorQuadcopter rotor(kParams, 1e-3, 1e-5);
  const SimplifiedQuadcopter simplified;
  const Action u(5.0, 0.01, -0.02, 0.003);
  RotorState x = rotor.HoverAt(Vector3d::Zero());
  State y = StateAtRest(Vector3d::Zero());
  x = rotor.Step(x, u);  // warm-up
  y = simplified.Step(y, u);
  EXPECT_EQ(gps::testing::AllocationsDuring([&] {
              for (int t = 0; t < 10; ++t) {
                x = rotor.Step(x, u);
                y = simplified.Step(y, u);
              }
            }),
            0);
  // The counter does count (guards against the replacement not being linked in).
  EXPECT_EQ(gps::testing::AllocationsDuring([] {
              g_probe_sink = ::operator new(16);  // a direct call: not subject to elision
              ::operator delete(g_probe_sink);
            }),
            1);
  EXPECT_TRUE(x.allFinite() && y.allFinite());
}

TEST(RotorQuadcopterTest, BadConstructionThrows) {
  EXPECT_THROW(RotorQuadcopter(kParams, 0.0, 1e-5), std::invalid_argument);
  EXPECT_THROW(RotorQuadcopter(kParams, 0.03, 0.0), std::invalid_argument);
  EXPECT_THROW(RotorQuadcopter(kParams, 0.03, 0.04), std::invalid_argument);
  EXPECT_THROW(RotorQuadcopter(kParams, 0.03, 0.7e-5), std::invalid_argument);  // not a divisor
  RotorParams bad = kParams;
  bad.propeller_inertia_kgm2 = 0;
  EXPECT_THROW(RotorQuadcopter{bad}, std::invalid_argument);
  bad = kParams;
  bad.rate_gain = -1;
  EXPECT_THROW(RotorQuadcopter{bad}, std::invalid_argument);
  const RotorQuadcopter plant(kParams, 0.03, 1e-5);
  EXPECT_EQ(plant.internal_steps(), 3000);
  EXPECT_NEAR(plant.internal_step(), 1e-5, 1e-18);
}

}  // namespace
}  // namespace gps::sim
