#include "gps/control/tilt_controller.h"

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdlib>
#include <new>
#include <numbers>
#include <stdexcept>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "gps/base/random.h"
#include "gps/sim/quadcopter.h"
#include "gps/testing/allocation_counter.h"

namespace gps::control {
namespace {

using Eigen::Quaterniond;
using Eigen::Vector3d;
using sim::State;
using sim::StateIndex;

constexpr double kDt = 0.03;
constexpr int kHorizon = 80;  // 2.4 s

Vector3d RandomVector(RandomStream& rng) {
  return Vector3d(rng.Normal(), rng.Normal(), rng.Normal());
}

// Uniform random unit quaternion: a normalised 4-vector of standard normals.
Quaterniond RandomUnitQuaternion(RandomStream& rng) {
  Eigen::Vector4d q;
  rng.FillNormal(q);
  q.normalize();
  return Quaterniond(q(0), q(1), q(2), q(3));
}

State WithAttitude(State x, const Quaterniond& q) {
  x(StateIndex::kQuaternion) = q.w();
  x.segment<3>(StateIndex::kQuaternion + 1) = q.vec();
  return x;
}

// Angle between body z and inertial z.
double Tilt(const State& x) {
  const double c = sim::AttitudeOf(x).normalized().toRotationMatrix()(2, 2);
  return std::acos(std::clamp(c, -1.0, 1.0));
}

struct ClosedLoop {
  std::vector<State> x;        // x_0..x_T
  std::vector<sim::Action> u;  // commanded u_0..u_{T−1}
};

ClosedLoop Fly(const TiltPrioritizedController& controller, const State& x0, const Vector3d& p_ref,
               int steps) {
  const sim::SimplifiedQuadcopter plant(controller.params(), kDt);
  ClosedLoop loop;
  loop.x.push_back(x0);
  for (int t = 0; t < steps; ++t) {
    loop.u.push_back(controller.Compute(loop.x.back(), p_ref));
    loop.x.push_back(plant.Step(loop.x.back(), loop.u.back()));
  }
  return loop;
}

ControllerGains AttitudeOnly(ControllerGains gains) {
  gains.K_p.setZero();
  gains.K_v.setZero();
  return gains;
}

struct NamedGains {
  std::string name;
  ControllerGains gains;
};

std::vector<NamedGains> BothGainSets() {
  return {{"thesis", ControllerGains::Thesis()}, {"smooth", ControllerGains::Smooth()}};
}

// ---------------------------------------------------------------------------------------------
// FindQuaternion and the axis–angle form.

TEST(FindQuaternionTest, RotatesRandomVectorsOntoEachOtherByTheShortestArc) {
  RandomStream rng(7, "find_quaternion");
  for (int trial = 0; trial < 1000; ++trial) {
    const Vector3d u = RandomVector(rng);
    const Vector3d v = 3.0 * RandomVector(rng);
    const Quaterniond q = FindQuaternion(u, v);
    EXPECT_NEAR(q.norm(), 1.0, 1e-14);
    EXPECT_GE(q.w(), 0.0);
    EXPECT_LT((q * u.normalized() - v.normalized()).norm(), 1e-13);
    // Shortest arc: the rotation angle is the angle between u and v, about an axis normal to both.
    const AxisAngle aa = AxisAngleOf(q);
    const double between = std::atan2(u.cross(v).norm(), u.dot(v));
    EXPECT_NEAR(aa.angle_rad, between, 1e-12);
    EXPECT_LT(std::abs(aa.axis.dot(u.normalized())), 1e-12);
    EXPECT_LT(std::abs(aa.axis.dot(v.normalized())), 1e-12);
  }
}

TEST(FindQuaternionTest, ParallelVectorsGiveIdentity) {
  RandomStream rng(8, "find_quaternion_parallel");
  for (int trial = 0; trial < 100; ++trial) {
    const Vector3d u = RandomVector(rng);
    const Quaterniond q = FindQuaternion(u, 2.5 * u);
    EXPECT_NEAR(q.w(), 1.0, 1e-15);
    EXPECT_LT(q.vec().norm(), 1e-15);
  }
}

TEST(FindQuaternionTest, OppositeVectorsGiveAHalfTurnAboutANormalAxis) {
  RandomStream rng(9, "find_quaternion_opposite");
  for (int trial = 0; trial < 100; ++trial) {
    const Vector3d u = RandomVector(rng);
    const Quaterniond q = FindQuaternion(u, -0.5 * u);
    EXPECT_NEAR(q.norm(), 1.0, 1e-14);
    EXPECT_NEAR(q.w(), 0.0, 1e-15);
    EXPECT_LT(std::abs(q.vec().dot(u)), 1e-12 * u.norm());
    EXPECT_LT((q * u + u).norm(), 1e-12 * u.norm());
  }
  // The documented axis choice: e_x → −e_x turns about z, e_z → −e_z about an axis in the xy-plane.
  EXPECT_LT(
      (FindQuaternion(Vector3d::UnitX(), -Vector3d::UnitX()).vec().cwiseAbs() - Vector3d::UnitZ())
          .norm(),
      1e-15);
  EXPECT_NEAR(FindQuaternion(Vector3d::UnitZ(), -Vector3d::UnitZ()).vec().z(), 0.0, 1e-15);
}

TEST(FindQuaternionTest, ZeroVectorGivesIdentity) {
  EXPECT_TRUE(
      FindQuaternion(Vector3d::Zero(), Vector3d::UnitX()).isApprox(Quaterniond::Identity()));
  EXPECT_TRUE(
      FindQuaternion(Vector3d::UnitX(), Vector3d::Zero()).isApprox(Quaterniond::Identity()));
}

TEST(AxisAngleTest, RecoversAxisAndAngle) {
  RandomStream rng(10, "axis_angle");
  for (int trial = 0; trial < 200; ++trial) {
    const Vector3d axis = RandomVector(rng).normalized();
    const double angle = rng.Uniform(1e-9, std::numbers::pi);
    const AxisAngle aa = AxisAngleOf(Quaterniond(Eigen::AngleAxisd(angle, axis)));
    EXPECT_NEAR(aa.angle_rad, angle, 1e-14 * std::max(1.0, angle) + 1e-15);
    EXPECT_LT((aa.axis - axis).norm(), 1e-12);
  }
  const AxisAngle zero = AxisAngleOf(Quaterniond::Identity());
  EXPECT_EQ(zero.angle_rad, 0.0);
  EXPECT_EQ(zero.axis, Vector3d::Zero());
}

TEST(ControllerGainsTest, NamedSetsDifferOnlyInTheYawLoop) {
  const ControllerGains thesis = GainsNamed("thesis");
  const ControllerGains smooth = GainsNamed("smooth");
  EXPECT_EQ(thesis.K_omega, Vector3d(17.5, 17.5, 4900));
  EXPECT_EQ(thesis.K_z, Vector3d(0, 0, 7000));
  EXPECT_EQ(thesis.K_p, smooth.K_p);
  EXPECT_EQ(thesis.K_v, smooth.K_v);
  EXPECT_EQ(thesis.K_xy, smooth.K_xy);
  EXPECT_EQ(smooth.K_omega, Vector3d(17.5, 17.5, 20));
  EXPECT_EQ(smooth.K_z, Vector3d(0, 0, 28));
  // Both yaw loops have the slow root of s² + K_ω,z s + K_z,z/π within 1 % of each other.
  auto slow_root = [](const ControllerGains& g) {
    const double b = g.K_omega.z(), c = g.K_z.z() / std::numbers::pi;
    return (b - std::sqrt(b * b - 4 * c)) / 2;
  };
  EXPECT_NEAR(slow_root(smooth) / slow_root(thesis), 1.0, 0.01);
  EXPECT_THROW(GainsNamed("fast"), std::invalid_argument);
}

// ---------------------------------------------------------------------------------------------
// Steps of the control law.

TEST(TiltControllerTest, HoversAtTheTargetWithWeightCompensation) {
  const sim::QuadcopterParams params;
  const TiltPrioritizedController controller(ControllerGains::Thesis(), params);
  const Vector3d target(0.3, -0.2, 1.0);
  const sim::Action u = controller.Compute(sim::StateAtRest(target), target);
  EXPECT_NEAR(u(0), params.mass_kg * params.gravity_mps2, 1e-12);
  EXPECT_LT(u.tail<3>().norm(), 1e-12);
}

TEST(TiltControllerTest, MomentIsInverseRigidBodyDynamicsWithOneInertia) {
  // Attitude gains zero and level attitude, so ω̇_ref = −K_ω ⊙ ω and M = I ω̇_ref + ω × I ω (step 7).
  const sim::QuadcopterParams params;
  ControllerGains gains = ControllerGains::Thesis();
  gains.K_xy.setZero();
  gains.K_z.setZero();
  const TiltPrioritizedController controller(gains, params);
  State x = sim::StateAtRest(Vector3d::Zero());
  const Vector3d omega(1.5, -2.0, 0.7);
  x.segment<3>(StateIndex::kRate) = omega;
  const Vector3d& I = params.inertia_kgm2;
  const Vector3d expected =
      I.cwiseProduct(-gains.K_omega.cwiseProduct(omega)) + omega.cross(I.cwiseProduct(omega));
  EXPECT_LT((controller.Compute(x, Vector3d::Zero()).tail<3>() - expected).norm(), 1e-12);
}

TEST(TiltControllerTest, AttitudeTermsDriveTowardTheDesiredAttitude) {
  const sim::QuadcopterParams params;
  const TiltPrioritizedController controller(ControllerGains::Thesis(), params);
  const double angle = 0.2;
  // Rolled by +0.2 rad about body x: the restoring moment is about −x, magnitude I·K_xy·(0.2/π).
  const State rolled = WithAttitude(sim::StateAtRest(Vector3d::Zero()),
                                    Quaterniond(Eigen::AngleAxisd(angle, Vector3d::UnitX())));
  const sim::Action u_roll = controller.Compute(rolled, Vector3d::Zero());
  EXPECT_NEAR(u_roll(1), -params.inertia_kgm2.x() * 500.0 * angle / std::numbers::pi, 1e-12);
  EXPECT_NEAR(u_roll(2), 0.0, 1e-12);
  // Yawed by +0.2 rad: restoring moment about −z, magnitude I_z·K_z·(0.2/π) (‖ẽ‖ = 1 when level).
  const State yawed = WithAttitude(sim::StateAtRest(Vector3d::Zero()),
                                   Quaterniond(Eigen::AngleAxisd(angle, Vector3d::UnitZ())));
  const sim::Action u_yaw = controller.Compute(yawed, Vector3d::Zero());
  EXPECT_NEAR(u_yaw(3), -params.inertia_kgm2.z() * 7000.0 * angle / std::numbers::pi, 1e-12);
  EXPECT_LT(u_yaw.segment<2>(1).norm(), 1e-12);
  // A position error along +x asks for a tilt toward +x: positive rotation about body y.
  const sim::Action u_pos =
      controller.Compute(sim::StateAtRest(Vector3d(-1, 0, 0)), Vector3d::Zero());
  EXPECT_GT(u_pos(2), 0.0);
  EXPECT_NEAR(u_pos(1), 0.0, 1e-12);
}

TEST(TiltControllerTest, ComputeDoesNotAllocate) {
  const TiltPrioritizedController controller(ControllerGains::Thesis(), sim::QuadcopterParams{});
  RandomStream rng(11, "no_alloc");
  State x = WithAttitude(sim::StateAtRest(Vector3d(1, 2, 3)), RandomUnitQuaternion(rng));
  x.segment<3>(StateIndex::kRate) = RandomVector(rng);
  double sink = 0.0;
  const std::int64_t allocations = testing::AllocationsDuring([&] {
    for (int i = 0; i < 1000; ++i) {
      x(0) += 1e-3;
      sink += controller.Compute(x, Vector3d::Zero()).sum();
    }
  });
  EXPECT_EQ(allocations, 0);
  EXPECT_TRUE(std::isfinite(sink));
}

// ---------------------------------------------------------------------------------------------
// Closed-loop behaviour (docs/quadcopter.md "Demonstrator", thesis figs. D.2 and D.3).

TEST(TiltControllerTest, PositionConvergesFromOffsetWithBothGainSets) {
  for (const NamedGains& set : BothGainSets()) {
    SCOPED_TRACE(set.name);
    const TiltPrioritizedController controller(set.gains, sim::QuadcopterParams{});
    const ClosedLoop loop =
        Fly(controller, sim::StateAtRest(Vector3d(1.5, -1, 0.5)), Vector3d::Zero(), kHorizon);
    const double final_distance = loop.x.back().head<3>().norm();
    EXPECT_LT(final_distance, 0.15);
    // No overshoot to speak of: no axis crosses the target by more than 5 cm.
    for (const State& x : loop.x) {
      EXPECT_GT(x(0), -0.05);
      EXPECT_LT(x(1), 0.05);
      EXPECT_GT(x(2), -0.05);
    }
  }
}

TEST(TiltControllerTest, TiltConvergesFromRandomAttitudes) {
  for (const NamedGains& set : BothGainSets()) {
    SCOPED_TRACE(set.name);
    const TiltPrioritizedController controller(AttitudeOnly(set.gains), sim::QuadcopterParams{});
    RandomStream rng(12, "random_attitudes");
    double worst_at_0_6 = 0.0;
    for (int trial = 0; trial < 100; ++trial) {
      const Quaterniond q0 = RandomUnitQuaternion(rng);
      const ClosedLoop loop = Fly(controller, WithAttitude(sim::StateAtRest(Vector3d::Zero()), q0),
                                  Vector3d::Zero(), 40);
      for (int t = 20; t <= 40; ++t) {  // from 0.6 s on
        ASSERT_LT(Tilt(loop.x[t]), 0.05) << "trial " << trial << " t " << t;
      }
      worst_at_0_6 = std::max(worst_at_0_6, Tilt(loop.x[20]));
    }
    RecordProperty(set.name + "_worst_tilt_at_0_6s", std::to_string(worst_at_0_6));
  }
}

// docs/quadcopter.md "Gain sets": with the thesis's gains the discrete yaw-rate loop is unstable
// and chatters between the |Mz| limits while position and tilt converge; the smooth set does not.
TEST(TiltControllerTest, ThesisGainsChatterInYawSmoothGainsDoNot) {
  const sim::QuadcopterParams params;
  const State x0 = WithAttitude(sim::StateAtRest(Vector3d(1.5, -1, 0.5)),
                                Quaterniond(Eigen::AngleAxisd(0.3, Vector3d::UnitZ())));
  const double Mz_limit = params.action_limit(3);
  constexpr int kFrom = 40;  // judge the last 1.2 s

  {
    const ClosedLoop loop = Fly(TiltPrioritizedController(ControllerGains::Thesis(), params), x0,
                                Vector3d::Zero(), kHorizon);
    int saturated = 0, sign_flips = 0;
    double rate_sq = 0.0;
    for (int t = kFrom; t < kHorizon; ++t) {
      saturated += std::abs(loop.u[t](3)) > Mz_limit;
      sign_flips += (t > kFrom) && (loop.u[t](3) * loop.u[t - 1](3) < 0.0);
      rate_sq += loop.x[t](StateIndex::kRate + 2) * loop.x[t](StateIndex::kRate + 2);
    }
    const int n = kHorizon - kFrom;
    EXPECT_EQ(saturated, n);                 // Mz asks for more than the clamp at every step
    EXPECT_GE(sign_flips, n - 2);            // and switches between the limits
    EXPECT_GT(std::sqrt(rate_sq / n), 3.0);  // a yaw-rate chatter of several rad/s
    EXPECT_LT(loop.x.back().head<3>().norm(), 0.15);
    EXPECT_LT(Tilt(loop.x.back()), 0.05);
  }
  {
    const ClosedLoop loop = Fly(TiltPrioritizedController(ControllerGains::Smooth(), params), x0,
                                Vector3d::Zero(), kHorizon);
    for (int t = 0; t < kHorizon; ++t) EXPECT_LE(std::abs(loop.u[t](3)), Mz_limit);
    for (int t = kFrom; t <= kHorizon; ++t) {
      EXPECT_LT(std::abs(loop.x[t](StateIndex::kRate + 2)), 0.2);
    }
    // The yaw error decays monotonically (no oscillation) toward zero.
    auto yaw = [](const State& x) {
      return std::abs(2.0 * std::atan2(sim::AttitudeOf(x).z(), sim::AttitudeOf(x).w()));
    };
    for (int t = 1; t <= kHorizon; ++t) EXPECT_LE(yaw(loop.x[t]), yaw(loop.x[t - 1]) + 1e-9);
    EXPECT_LT(yaw(loop.x.back()), 0.3);
    EXPECT_LT(loop.x.back().head<3>().norm(), 0.15);
    EXPECT_LT(Tilt(loop.x.back()), 0.05);
  }
}

TEST(TiltControllerTest, TargetOffsetSettlesAtOffsetDistance) {
  // p_ref = d·(1, 1, 1): the trajectory settles at distance d√3 from the origin. A longer run
  // (6 s) than the 2.4 s horizon, since the critically damped position loop (double pole at −2)
  // still has ~5 % of a step left at 2.4 s; judged over the last 2 s.
  for (const NamedGains& set : BothGainSets()) {
    for (const double d : {0.25, 1.0}) {
      SCOPED_TRACE(set.name + " d=" + std::to_string(d));
      const TiltPrioritizedController controller(set.gains, sim::QuadcopterParams{});
      const ClosedLoop loop =
          Fly(controller, sim::StateAtRest(Vector3d(1.5, -1, 0.5)), d * Vector3d::Ones(), 200);
      for (int t = 134; t <= 200; ++t) {
        EXPECT_NEAR(loop.x[t].head<3>().norm(), d * std::sqrt(3.0), 0.02 * d * std::sqrt(3.0));
      }
    }
  }
}

}  // namespace
}  // namespace gps::control
