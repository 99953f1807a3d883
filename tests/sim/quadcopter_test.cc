#include "gps/sim/quadcopter.h"

#include <cmath>
#include <numbers>
#include <stdexcept>

#include <gtest/gtest.h>
#include <Eigen/Core>
#include <Eigen/Geometry>

#include "gps/base/random.h"
#include "gps/testing/numdiff.h"

namespace gps::sim {
namespace {

using Eigen::Vector3d;
using Eigen::Vector4d;
using I = StateIndex;

constexpr double kDt = 0.03;
constexpr int kHorizon = 80;  // 2.4 s, the experiments' horizon

Vector3d PositionOf(const State& x) { return x.segment<3>(I::kPosition); }
Vector3d VelocityOf(const State& x) { return x.segment<3>(I::kVelocity); }
Vector3d RateOf(const State& x) { return x.segment<3>(I::kRate); }

// A uniformly distributed unit quaternion (normalised 4-D Gaussian), w ≥ 0.
Vector4d RandomUnitQuaternion(RandomStream& rng) {
  Vector4d q;
  for (int i = 0; i < 4; ++i) q(i) = rng.Normal();
  q.normalize();
  return q(0) < 0 ? Vector4d(-q) : q;
}

State RandomState(RandomStream& rng, double speed_mps, double rate_radps) {
  State x;
  for (int i = 0; i < 3; ++i) {
    x(I::kPosition + i) = rng.Uniform(-2.0, 2.0);
    x(I::kVelocity + i) = rng.Uniform(-speed_mps, speed_mps);
    x(I::kRate + i) = rng.Uniform(-rate_radps, rate_radps);
  }
  x.segment<4>(I::kQuaternion) = RandomUnitQuaternion(rng);
  return x;
}

Action RandomAction(RandomStream& rng, const Action& scale) {
  Action u;
  for (int i = 0; i < kActionDim; ++i) u(i) = rng.Uniform(-scale(i), scale(i));
  return u;
}

QuadcopterParams DragFree() {
  QuadcopterParams p;
  p.drag_Ns2pm2.setZero();
  return p;
}

// ---------------------------------------------------------------------------------------------
// Known answers.

TEST(SimplifiedQuadcopterTest, HoverAtWeightStaysPut) {
  const SimplifiedQuadcopter plant;
  const Vector3d p0(0.7, -1.3, 2.1);
  const Action hover(plant.params().mass_kg * plant.params().gravity_mps2, 0, 0, 0);
  State x = StateAtRest(p0);
  for (int t = 0; t < kHorizon; ++t) x = plant.Step(x, hover);
  EXPECT_LT((PositionOf(x) - p0).norm(), 1e-9);
  EXPECT_LT(VelocityOf(x).norm(), 1e-9);
  EXPECT_LT(RateOf(x).norm(), 1e-15);
  EXPECT_LT((x.segment<4>(I::kQuaternion) - Vector4d(1, 0, 0, 0)).norm(), 1e-15);
}

TEST(SimplifiedQuadcopterTest, DragFreeFallIsHalfGTSquared) {
  // Without drag v̇ = −g is constant, z(t) is a quadratic, and RK4 integrates a quadratic exactly;
  // the only error left is rounding (≈ 80 steps × eps × 28 m ≈ 1e-13 m), so 1e-10 m is tight.
  const SimplifiedQuadcopter plant(DragFree());
  const double g = plant.params().gravity_mps2;
  const Vector3d p0(0.5, 0.25, 10.0);
  State x = StateAtRest(p0);
  for (int t = 1; t <= kHorizon; ++t) {
    x = plant.Step(x, Action::Zero());
    const double time = t * kDt;
    ASSERT_NEAR(x(I::kPosition + 2), p0.z() - 0.5 * g * time * time, 1e-10) << "step " << t;
    ASSERT_NEAR(x(I::kVelocity + 2), -g * time, 1e-11) << "step " << t;
  }
  EXPECT_EQ(x(I::kPosition + 0), p0.x());
  EXPECT_EQ(x(I::kPosition + 1), p0.y());
}

TEST(SimplifiedQuadcopterTest, FreeFallWithDragMatchesClosedForm) {
  // Level body, v = (0, 0, v_z): drag is k_d,z v_z² upward, so v̇ = −g + (k/m) v² with the closed
  // form v(t) = −v_T tanh(g t / v_T), z(t) = z0 − (v_T²/g) ln cosh(g t / v_T), v_T = √(m g / k).
  // RK4's global error is O(h⁴) in units of the time scale v_T/g ≈ 3.3 s: (0.03/3.3)⁴ ≈ 7e-9
  // relative, i.e. ≲ 1e-7 m on a 26 m fall. Tolerance 1e-7 m (measured error is far below it).
  const SimplifiedQuadcopter plant;
  const QuadcopterParams& prm = plant.params();
  const double g = prm.gravity_mps2;
  const double v_terminal = std::sqrt(prm.mass_kg * g / prm.drag_Ns2pm2.z());
  const Vector3d p0(0, 0, 30.0);
  State x = StateAtRest(p0);
  for (int t = 1; t <= kHorizon; ++t) {
    x = plant.Step(x, Action::Zero());
    const double s = g * t * kDt / v_terminal;
    const double z_exact = p0.z() - v_terminal * v_terminal / g * std::log(std::cosh(s));
    ASSERT_NEAR(x(I::kPosition + 2), z_exact, 1e-7) << "step " << t;
    ASSERT_NEAR(x(I::kVelocity + 2), -v_terminal * std::tanh(s), 1e-7) << "step " << t;
  }
  // The drag matters (≈ 2 m over 2.4 s), so the comparison above can tell it from ½ g t².
  const double time = kHorizon * kDt;
  EXPECT_GT(x(I::kPosition + 2) - (p0.z() - 0.5 * g * time * time), 1.0);
}

TEST(SimplifiedQuadcopterTest, PureYawMomentSpinsAboutZ) {
  // ω stays on the z-axis (ω × Iω = 0), so ω_z = (M_z/I_zz) t exactly (RK4 is exact for a linear
  // ω), and the attitude is a rotation about z by ψ(t) = ½ (M_z/I_zz) t². The quaternion is then
  // (cos ψ/2, 0, 0, sin ψ/2); RK4 integrates it to O(h⁴): the measured error grows to 1.0e-8 by
  // 2.4 s (|ω| h ≤ 0.08), tolerance 3e-8.
  const SimplifiedQuadcopter plant;
  const double mz = 0.01;  // ψ(2.4 s) ≈ 3.3 rad: more than half a turn
  const double izz = plant.params().inertia_kgm2.z();
  const Vector3d p0(1, 2, 3);
  State x = StateAtRest(p0);
  const Action u(0, 0, 0, mz);
  for (int t = 1; t <= kHorizon; ++t) {
    x = plant.Step(x, u);
    const double time = t * kDt;
    const double yaw = 0.5 * mz / izz * time * time;
    ASSERT_NEAR(x(I::kRate + 2), mz / izz * time, 1e-12 * (1 + mz / izz * time));
    ASSERT_EQ(x(I::kRate + 0), 0.0);
    ASSERT_EQ(x(I::kRate + 1), 0.0);
    const Vector4d q_exact(std::cos(yaw / 2), 0, 0, std::sin(yaw / 2));
    ASSERT_LT((x.segment<4>(I::kQuaternion) - q_exact).norm(), 3e-8) << "step " << t;
  }
  // Free fall continues unaffected by the spin (zero thrust); x and y do not move.
  EXPECT_EQ(PositionOf(x).head<2>(), p0.head<2>());
}

// ---------------------------------------------------------------------------------------------
// Clamp.

TEST(SimplifiedQuadcopterTest, DefaultLimitsAreThesisD36) {
  const QuadcopterParams params;
  EXPECT_EQ(params.action_limit, Action(83.6, 18.8, 18.8, 3.2));
}

TEST(SimplifiedQuadcopterTest, ClampIsElementWiseAndSymmetric) {
  const SimplifiedQuadcopter plant;
  const Action limit(83.6, 18.8, 18.8, 3.2);
  EXPECT_EQ(plant.Clamp(Action(1e3, -1e3, 1e3, -1e3)), Action(83.6, -18.8, 18.8, -3.2));
  EXPECT_EQ(plant.Clamp(Action(-1e3, 1e3, -1e3, 1e3)), Action(-83.6, 18.8, -18.8, 3.2));
  EXPECT_EQ(plant.Clamp(limit), limit);
  EXPECT_EQ(plant.Clamp(-limit), Action(-limit));
  // Inside the box nothing changes, one saturated element does not affect the others.
  const Action inside(83.5, -18.7, 0.0, 3.1999);
  EXPECT_EQ(plant.Clamp(inside), inside);
  EXPECT_EQ(plant.Clamp(Action(200.0, 1.0, -2.0, 0.5)), Action(83.6, 1.0, -2.0, 0.5));
  EXPECT_EQ(plant.Clamp(Action(1.0, 1.0, -2.0, -50.0)), Action(1.0, 1.0, -2.0, -3.2));
  // Just beyond the limit clamps to it exactly.
  EXPECT_EQ(plant.Clamp(Action(std::nextafter(83.6, 1e9), 0, 0, 0))(0), 83.6);
}

TEST(SimplifiedQuadcopterTest, StepClampsTheInput) {
  const SimplifiedQuadcopter plant;
  RandomStream rng(7, "clamp/step");
  for (int trial = 0; trial < 20; ++trial) {
    const State x = RandomState(rng, 3.0, 2.0);
    const Action u = RandomAction(rng, Action(300, 60, 60, 12));
    EXPECT_EQ(plant.Step(x, u), plant.Step(x, plant.Clamp(u)));
  }
  // And it does clamp: an over-limit yaw moment spins up exactly as fast as the limit does.
  const State rest = StateAtRest(Vector3d::Zero());
  const double izz = plant.params().inertia_kgm2.z();
  EXPECT_NEAR(plant.Step(rest, Action(0, 0, 0, 100))(I::kRate + 2), 3.2 / izz * kDt, 1e-12);
}

// ---------------------------------------------------------------------------------------------
// Invariants.

TEST(SimplifiedQuadcopterTest, QuaternionStaysUnitUnderRandomInputs) {
  const SimplifiedQuadcopter plant;
  RandomStream rng(11, "unit quaternion");
  // Inputs redrawn every step, over 10 runs of 2000 steps (60 s). Thrust up to 20 N, moments up to
  // ±0.03 N·m, so the rates random-walk to O(10 rad/s): |ω|·dt stays inside explicit RK4's region
  // of stability (at |ω|·dt ≈ 6 the intermediate stages leave the unit sphere far enough to diverge).
  const Action scale(20.0, 0.03, 0.03, 0.03);
  for (int run = 0; run < 10; ++run) {
    State x = RandomState(rng, 2.0, 3.0);
    for (int t = 0; t < 2000; ++t) {
      x = plant.Step(x, RandomAction(rng, scale));
      ASSERT_TRUE(x.allFinite()) << "run " << run << " t " << t;
      ASSERT_NEAR(x.segment<4>(I::kQuaternion).norm(), 1.0, 1e-12) << "run " << run << " t " << t;
    }
  }
}

// Torque-free rotation of a rigid body: the inertial angular momentum R I ω is constant, hence so
// is |I ω| (R is orthogonal), and so is the rotational energy ½ ωᵀ I ω.
void ExpectTorqueFreeInvariants(const QuadcopterParams& params, const Vector3d& rate0, int substeps,
                                double tolerance, double inertial_tolerance) {
  const SimplifiedQuadcopter plant(params, kDt, substeps);
  const Vector3d& inertia = params.inertia_kgm2;
  State x = StateAtRest(Vector3d::Zero());
  x.segment<3>(I::kRate) = rate0;
  const Vector3d momentum0 = inertia.cwiseProduct(rate0);
  const double energy0 = 0.5 * rate0.dot(momentum0);
  double worst_norm = 0, worst_energy = 0, worst_inertial = 0;
  // Zero thrust: the body falls, which does not matter for the rotation. 400 steps = 12 s.
  for (int t = 0; t < 400; ++t) {
    x = plant.Step(x, Action::Zero());
    const Vector3d w = RateOf(x);
    const Vector3d body_momentum = inertia.cwiseProduct(w);
    const Vector3d inertial_momentum = AttitudeOf(x).toRotationMatrix() * body_momentum;
    worst_norm = std::max(worst_norm, std::abs(body_momentum.norm() / momentum0.norm() - 1));
    worst_energy = std::max(worst_energy, std::abs(0.5 * w.dot(body_momentum) / energy0 - 1));
    worst_inertial =
        std::max(worst_inertial, (inertial_momentum - momentum0).norm() / momentum0.norm());
  }
  EXPECT_LT(worst_norm, tolerance);
  EXPECT_LT(worst_energy, tolerance);
  EXPECT_LT(worst_inertial, inertial_tolerance);
}

TEST(SimplifiedQuadcopterTest, TorqueFreeRotationConservesMomentumAndEnergy) {
  // Axisymmetric thesis body: ω_z is constant and (ω_x, ω_y) precesses at Ω = ω_z (I_zz − I_xx)/I_xx
  // ≈ 2.4 rad/s. RK4 shrinks a rotating vector by (Ωh)⁶/144 per step, so over 400 steps the squared
  // amplitude (energy) drifts by ≤ 400 (Ωh)⁶/72 ≈ 8e-7 (measured 2.3e-7; |Iω| 7e-8, inertial
  // R I ω 6e-7, which also carries the attitude's phase error). Tolerances 1e-6 and 2e-6.
  // Note |Iω| and the energy are conserved even with the gyroscopic term's sign flipped; the
  // inertial-momentum check is the one that pins the sign and the q̇ convention.
  ExpectTorqueFreeInvariants(QuadcopterParams{}, Vector3d(2.0, -1.5, 3.0), 1, 1e-6, 2e-6);
}

TEST(SimplifiedQuadcopterTest, TumblingAsymmetricBodyConservesMomentumAndEnergy) {
  // Three distinct moments of inertia and a spin near the unstable middle axis (Dzhanibekov flip):
  // the rate changes direction violently, so 4 substeps keep the RK4 drift below 1e-7 relative.
  QuadcopterParams params;
  params.inertia_kgm2 = Vector3d(3e-3, 5e-3, 8e-3);
  ExpectTorqueFreeInvariants(params, Vector3d(0.05, 6.0, 0.05), 4, 1e-7, 1e-6);
}

TEST(SimplifiedQuadcopterTest, TumblingBodyActuallyFlips) {
  // The case above is not trivial: the body-y rate reverses sign within the 12 s.
  QuadcopterParams params;
  params.inertia_kgm2 = Vector3d(3e-3, 5e-3, 8e-3);
  const SimplifiedQuadcopter plant(params, kDt, 4);
  State x = StateAtRest(Vector3d::Zero());
  x.segment<3>(I::kRate) = Vector3d(0.05, 6.0, 0.05);
  double min_rate_y = 6.0;
  for (int t = 0; t < 400; ++t) {
    x = plant.Step(x, Action::Zero());
    min_rate_y = std::min(min_rate_y, x(I::kRate + 1));
  }
  EXPECT_LT(min_rate_y, -5.0);
}

// ---------------------------------------------------------------------------------------------
// Integration.

TEST(SimplifiedQuadcopterTest, SubstepsEqualRepeatedShortSteps) {
  RandomStream rng(3, "substeps");
  const QuadcopterParams params;
  for (int k : {2, 3, 7}) {
    const SimplifiedQuadcopter coarse(params, kDt, k);
    const SimplifiedQuadcopter fine(params, kDt / k, 1);
    for (int trial = 0; trial < 10; ++trial) {
      const State x = RandomState(rng, 4.0, 5.0);
      const Action u = RandomAction(rng, 0.5 * params.action_limit);
      State y = x;
      for (int s = 0; s < k; ++s) y = fine.Step(y, u);
      EXPECT_EQ(coarse.Step(x, u), y) << "substeps " << k;
    }
  }
}

TEST(SimplifiedQuadcopterTest, Rk4ConvergesWithOrderFour) {
  // A tumbling, moving, thrusting body over 0.6 s. The error against a 512-substep reference halves
  // ≈ 16× per halving of h; the observed order log2(e_h / e_{h/2}) must lie in [3.7, 4.3].
  QuadcopterParams params;
  params.inertia_kgm2 = Vector3d(3e-3, 5e-3, 8e-3);
  State x0 = StateAtRest(Vector3d(0.3, -0.2, 0.1));
  x0.segment<3>(I::kVelocity) = Vector3d(3.0, -2.0, 1.0);
  x0.segment<4>(I::kQuaternion) = Vector4d(0.9, 0.3, -0.2, 0.25).normalized();
  x0.segment<3>(I::kRate) = Vector3d(4.0, -3.0, 2.0);
  const Action u(6.0, 0.004, -0.003, 0.002);
  const auto run = [&](int substeps) {
    const SimplifiedQuadcopter plant(params, kDt, substeps);
    State x = x0;
    for (int t = 0; t < 20; ++t) x = plant.Step(x, u);
    return x;
  };
  const State reference = run(512);
  double previous_error = 0;
  for (int k : {1, 2, 4, 8}) {
    const double error = (run(k) - reference).norm();
    if (k > 1) {
      const double order = std::log2(previous_error / error);
      EXPECT_GT(order, 3.7) << "substeps " << k << " error " << error;
      EXPECT_LT(order, 4.3) << "substeps " << k << " error " << error;
    }
    previous_error = error;
  }
}

// ---------------------------------------------------------------------------------------------
// Jacobians.

TEST(SimplifiedQuadcopterTest, DerivativeJacobiansMatchFiniteDifferences) {
  RandomStream rng(5, "jacobians");
  QuadcopterParams params;
  // Larger drag than the thesis's so the drag terms are not lost in the tolerance.
  params.drag_Ns2pm2 = Vector3d(0.05, 0.07, 0.09);
  for (const QuadcopterParams& prm : {QuadcopterParams{}, params}) {
    const SimplifiedQuadcopter plant(prm);
    for (int trial = 0; trial < 200; ++trial) {
      const State x = RandomState(rng, 6.0, 4.0);  // moving (drag) and arbitrarily tilted
      const Action u = RandomAction(rng, prm.action_limit);
      Eigen::Matrix<double, 13, 13> A;
      Eigen::Matrix<double, 13, 4> B;
      plant.DerivativeJacobians(x, u, &A, &B);
      const Eigen::MatrixXd A_num = testing::NumericalJacobian(
          [&](const Eigen::VectorXd& y) { return Eigen::VectorXd(plant.Derivative(y, u)); }, x);
      const Eigen::MatrixXd B_num = testing::NumericalJacobian(
          [&](const Eigen::VectorXd& w) { return Eigen::VectorXd(plant.Derivative(x, w)); }, u);
      // Central differences with h ≈ 6e-6·max(1,|x_i|): truncation O(h²·f''') plus rounding
      // eps·|f|/h ≈ 4e-11·|f|; entries reach ~3e3 (M/I), so 1e-6 relative to the largest entry.
      const double scale_a = std::max(1.0, A_num.cwiseAbs().maxCoeff());
      const double scale_b = std::max(1.0, B_num.cwiseAbs().maxCoeff());
      ASSERT_TRUE(testing::MatricesNear(A, A_num, 1e-6 * scale_a)) << "trial " << trial;
      ASSERT_TRUE(testing::MatricesNear(B, B_num, 1e-6 * scale_b)) << "trial " << trial;
    }
  }
}

TEST(SimplifiedQuadcopterTest, DragJacobianBlockIsNonzeroWhenMoving) {
  // Guards the FD test against a state sampler that never exercises drag: ∂v̇/∂v ≠ 0 when v ≠ 0.
  const SimplifiedQuadcopter plant;
  State x = StateAtRest(Vector3d::Zero());
  x.segment<3>(I::kVelocity) = Vector3d(3, -4, 5);
  Eigen::Matrix<double, 13, 13> A;
  Eigen::Matrix<double, 13, 4> B;
  plant.DerivativeJacobians(x, Action(5, 0, 0, 0), &A, &B);
  // Level body: ∂v̇_i/∂v_i = −2 k_d |v_i| / m.
  const double m = plant.params().mass_kg, k = plant.params().drag_Ns2pm2.x();
  EXPECT_NEAR(A(I::kVelocity + 0, I::kVelocity + 0), -2 * k * 3 / m, 1e-15);
  EXPECT_NEAR(A(I::kVelocity + 1, I::kVelocity + 1), -2 * k * 4 / m, 1e-15);
  EXPECT_NEAR(A(I::kVelocity + 2, I::kVelocity + 2), -2 * k * 5 / m, 1e-15);
}

// ---------------------------------------------------------------------------------------------
// Construction.

TEST(SimplifiedQuadcopterTest, BadConstructionThrows) {
  const QuadcopterParams params;
  EXPECT_THROW(SimplifiedQuadcopter(params, 0.0), std::invalid_argument);
  EXPECT_THROW(SimplifiedQuadcopter(params, -0.03), std::invalid_argument);
  EXPECT_THROW(SimplifiedQuadcopter(params, std::nan("")), std::invalid_argument);
  EXPECT_THROW(SimplifiedQuadcopter(params, 0.03, 0), std::invalid_argument);
  EXPECT_THROW(SimplifiedQuadcopter(params, 0.03, -2), std::invalid_argument);
  QuadcopterParams no_mass;
  no_mass.mass_kg = 0.0;
  EXPECT_THROW(SimplifiedQuadcopter{no_mass}, std::invalid_argument);
  QuadcopterParams flat;
  flat.inertia_kgm2.z() = -1.0;
  EXPECT_THROW(SimplifiedQuadcopter{flat}, std::invalid_argument);
  EXPECT_NO_THROW(SimplifiedQuadcopter(params, 1e-5, 1));
}

}  // namespace
}  // namespace gps::sim

namespace gps::sim {
namespace {

// Regression for the NaN samples of noisy sub-policies: a body spinning at hundreds of rad/s with
// thrust must stay finite (plain RK4 at dt = 0.03 diverges there, and the unit-quaternion rotation
// formula applied to non-unit RK4 stages inflated the thrust). The guard's pieces have |ω|·h ≤ 1,
// where RK4 loses about (ωh)⁶/144 ≈ 0.7 % of the rotational amplitude per piece: the tumble stays
// bounded and roughly right (3200 pieces here lose ~10 % of |Iω|), which is all an already
// unstable trajectory needs; accurate tumbling would take substeps.
TEST(SimplifiedQuadcopterStabilityGuard, FastTumbleStaysFiniteAndConservesMomentum) {
  QuadcopterParams params;
  params.drag_Ns2pm2.setZero();
  const SimplifiedQuadcopter plant(params, 0.03, 1);
  State x = StateAtRest(Eigen::Vector3d::Zero());
  x.segment<3>(StateIndex::kRate) << 300.0, -150.0, 400.0;
  const Eigen::Vector3d inertia = params.inertia_kgm2;
  const double momentum0 = inertia.cwiseProduct(x.segment<3>(StateIndex::kRate)).norm();
  Action u;
  u << 40.0, 0.0, 0.0, 0.0;  // thrust, no moments: torque-free rotation
  for (int t = 0; t < 200; ++t) {
    x = plant.Step(x, u);
    ASSERT_TRUE(x.allFinite()) << "step " << t;
  }
  const double momentum = inertia.cwiseProduct(x.segment<3>(StateIndex::kRate)).norm();
  EXPECT_LE(momentum, momentum0 * (1 + 1e-9));  // RK4 only damps here, never amplifies
  EXPECT_GT(momentum, 0.8 * momentum0);
  EXPECT_NEAR(x.segment<4>(StateIndex::kQuaternion).norm(), 1.0, 1e-12);
  // Thrust averages out over a fast tumble: the speed is bounded by ‖F‖/m · t = 17 m/s.
  EXPECT_LT(x.segment<3>(StateIndex::kVelocity).norm(), 40.0 / params.mass_kg * 6.0);
}

TEST(SimplifiedQuadcopterStabilityGuard, SlowFlightIsPlainRk4) {
  // Below the guard's threshold a step equals one RK4 step of dt with the quaternion renormalised.
  const SimplifiedQuadcopter plant({}, 0.03, 1);
  const SimplifiedQuadcopter fine({}, 0.03, 1);
  State x = StateAtRest(Eigen::Vector3d(1, 2, 3));
  x.segment<3>(StateIndex::kRate) << 10.0, -5.0, 20.0;  // |ω| h = 0.69 < 1
  Action u;
  u << 5.0, 0.01, -0.02, 0.003;
  const State once = plant.Step(x, u);
  const SimplifiedQuadcopter two_substeps({}, 0.03, 2);
  EXPECT_FALSE(once.isApprox(two_substeps.Step(x, u), 1e-14));  // a split would have changed it
  EXPECT_EQ(once, fine.Step(x, u));
}

}  // namespace
}  // namespace gps::sim
