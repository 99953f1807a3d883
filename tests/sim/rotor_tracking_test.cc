// Thesis D.2.1 made checkable: the simplified body model (input [F, M] applied at once) stands in
// for the rotor model driven by the motor-level controller. Fly the demonstrator in closed loop for
// the experiments' horizon with both plants and compare the trajectories.

#include <algorithm>
#include <cmath>
#include <vector>

#include <gtest/gtest.h>
#include <Eigen/Core>
#include <Eigen/Geometry>

#include "gps/control/tilt_controller.h"
#include "gps/sim/quadcopter.h"
#include "gps/sim/rotor_quadcopter.h"

namespace gps::sim {
namespace {

using Eigen::Vector3d;

constexpr int kHorizon = 80;  // control periods of 0.03 s: 2.4 s

struct Comparison {
  double max_position_gap_m = 0;    // max_t ‖p_rotor − p_simplified‖
  double max_tilt_gap_rad = 0;      // max_t angle between the two body z axes
  double max_attitude_gap_rad = 0;  // max_t full attitude distance (includes yaw)
  double final_position_gap_m = 0;
  double final_distance_simplified_m = 0;
  double final_distance_rotor_m = 0;
};

// The controller sees each plant's own body state; the target is the origin.
Comparison FlyBoth(const control::ControllerGains& gains, const Vector3d& p0) {
  const SimplifiedQuadcopter simplified;
  const RotorQuadcopter rotor;
  const control::TiltPrioritizedController controller(gains, QuadcopterParams{});
  State xs = StateAtRest(p0);
  RotorState xr = rotor.HoverAt(p0);
  Comparison c;
  for (int t = 0; t < kHorizon; ++t) {
    xs = simplified.Step(xs, controller.Compute(xs, Vector3d::Zero()));
    xr = rotor.Step(xr, controller.Compute(RotorQuadcopter::Body(xr), Vector3d::Zero()));
    const State body = RotorQuadcopter::Body(xr);
    const Eigen::Quaterniond qs = AttitudeOf(xs), qr = AttitudeOf(body);
    const double cos_tilt = (qs * Vector3d::UnitZ()).dot(qr * Vector3d::UnitZ());
    c.max_position_gap_m = std::max(c.max_position_gap_m, (body.head<3>() - xs.head<3>()).norm());
    c.max_tilt_gap_rad = std::max(c.max_tilt_gap_rad, std::acos(std::min(1.0, cos_tilt)));
    c.max_attitude_gap_rad = std::max(c.max_attitude_gap_rad, qs.angularDistance(qr));
  }
  c.final_position_gap_m = (RotorQuadcopter::Body(xr).head<3>() - xs.head<3>()).norm();
  c.final_distance_simplified_m = xs.head<3>().norm();
  c.final_distance_rotor_m = xr.head<3>().norm();
  return c;
}

// Axis-aligned and diagonal offsets inside the experiments' [−2, 2]³ box; the diagonal ones tilt
// about a non-principal axis, which makes the controller command yaw.
const std::vector<Vector3d> kStarts = {Vector3d(2, 0, 0), Vector3d(0, 0, 2),
                                       Vector3d(-1.5, 1.2, 0.8), Vector3d(1.9, -1.9, -1.9)};

// Why the plants differ, and the tolerances. The rate loop's linear time constant I_p/K_α =
// 3.4e-5 s is ~1e-3 of a control period: alone it would shift the moments' impulse by 0.1% (see
// OpenLoopPeriodLagsSimplifiedByRotorTimeConstant). The larger effect is the motor-torque limit:
// the first periods command Mx, My ≈ 0.5 N·m, a thrust differential of ≈ 0.55 N per motor, i.e.
// Δα ≈ 150 rad/s, which the motors slew at ≈ 2.2e4 rad/s² (LargeRateStepIsTorqueLimited) in
// ≈ 7 ms: ≈ 12% of the first period's angular impulse arrives late. That shows up as tilt gaps of a
// few hundredths of a radian (measured ≤ 0.048 rad) that the loop then corrects, and a position gap
// of ≈ g·δθ·t²/2 ≲ 0.05 m over the ~0.5 s the tilt gap lasts (measured ≤ 0.028 m). Tolerances:
// 0.05 m and 0.08 rad, against 2–3.3 m of travel and tilts of ~0.5 rad.
constexpr double kPositionTolerance_m = 0.05;
constexpr double kTiltTolerance_rad = 0.08;

TEST(RotorTrackingTest, SmoothGainsRotorPlantFollowsSimplifiedModel) {
  // Smooth gains (yaw loop stable at dt = 0.03): the yaw command is small (|Mz| ≤ 0.2 N·m), so the
  // full attitude, yaw included, is compared too (measured ≤ 0.061 rad).
  for (const Vector3d& p0 : kStarts) {
    SCOPED_TRACE(::testing::Message() << "start " << p0.transpose());
    const Comparison c = FlyBoth(control::ControllerGains::Smooth(), p0);
    EXPECT_LT(c.max_position_gap_m, kPositionTolerance_m);
    EXPECT_LT(c.max_tilt_gap_rad, kTiltTolerance_rad);
    EXPECT_LT(c.max_attitude_gap_rad, 0.1);
    EXPECT_LT(c.final_position_gap_m, 0.01);
    // Both actually flew home (≈ 95% of the way in 2.4 s), so the gaps are small against the motion.
    EXPECT_LT(c.final_distance_simplified_m, 0.1 * p0.norm());
    EXPECT_LT(c.final_distance_rotor_m, 0.1 * p0.norm());
  }
}

TEST(RotorTrackingTest, ThesisGainsAgreeInPositionAndTiltNotYaw) {
  // Thesis gains: K_ω,z·dt ≈ 147, the yaw-rate loop is unstable in discrete time and chatters with
  // Mz at the ±3.2 N·m clamp (docs/quadcopter.md "Gain sets"). Mz = ±3.2 is the whole motor-torque
  // budget (4 τ_max), so the motors clip and the rotor plant's yaw follows its own chatter: its yaw
  // is unrelated to the simplified plant's (measured attitude gaps up to π), which makes a yaw
  // comparison meaningless.
  // Position and tilt are what the experiments' cost and the tilt-prioritised design care about,
  // and they still agree (measured ≤ 0.038 m, ≤ 0.076 rad): tolerances 0.06 m and 0.12 rad, looser
  // than above by the clipping's share of the thrust budget.
  for (const Vector3d& p0 : kStarts) {
    SCOPED_TRACE(::testing::Message() << "start " << p0.transpose());
    const Comparison c = FlyBoth(control::ControllerGains::Thesis(), p0);
    EXPECT_LT(c.max_position_gap_m, 0.06);
    EXPECT_LT(c.max_tilt_gap_rad, 0.12);
    EXPECT_LT(c.final_distance_simplified_m, 0.1 * p0.norm());
    EXPECT_LT(c.final_distance_rotor_m, 0.1 * p0.norm());
  }
}

}  // namespace
}  // namespace gps::sim
