#pragma once

// The tilt-prioritised nonlinear quaternion controller that generates the demonstrations
// (docs/quadcopter.md "Demonstrator", thesis appendix D.2, after Mueller's proportional
// tilt-prioritised control). It maps (state, target position) to [‖F_ref‖, M_ref] for the
// simplified body model; the plant, not the controller, clamps the input. Everything here is
// fixed-size Eigen and does not allocate.

#include <string_view>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "gps/sim/quadcopter.h"

namespace gps::control {

/// Gains of the controller, all element-wise (diagonal gain matrices of eqs. D.17 and D.29).
struct ControllerGains {
  Eigen::Vector3d K_p;      ///< position gain, 1/s²
  Eigen::Vector3d K_v;      ///< velocity gain, 1/s
  Eigen::Vector3d K_omega;  ///< body-rate gain, 1/s
  Eigen::Vector3d K_xy;     ///< tilt gain, rad/s² per unit of normalised angle ρ/π
  Eigen::Vector3d K_z;      ///< z-angle gain, rad/s² per unit of normalised angle ρ/π
  /// e_x,ref: the desired direction of the body x-axis (inertial; any length, needs a horizontal
  /// component; thesis appendix D.2, eqs. D.22–D.24). Not a gain, but chosen with them.
  Eigen::Vector3d reference_x_axis = Eigen::Vector3d::UnitX();

  /// Thesis table D.2. Its K_ω,z·dt ≈ 147 at dt = 0.03, so the yaw-rate loop is unstable in
  /// discrete time and chatters at the |Mz| clamp (docs/quadcopter.md "Gain sets").
  static ControllerGains Thesis();
  /// Table D.2 with the yaw loop retuned to be stable at dt = 0.03 with about the same slow yaw
  /// time constant (≈ 2.2 s); see the derivation next to its definition.
  static ControllerGains Smooth();
};

/// The named gain set: "thesis" or "smooth" (CLI and configuration spelling).
/// @throws std::invalid_argument for any other name.
ControllerGains GainsNamed(std::string_view name);

/// The shortest-arc unit quaternion q with R(q) u ∥ v, same direction: the normalised
/// (‖u‖‖v‖ + u·v, u × v) (docs/quadcopter.md "Demonstrator" step 3; the thesis's Function 1 lost
/// the vector part). For opposite vectors it is a half turn about an axis normal to u (u × e_k, e_k
/// the basis vector least aligned with u, lowest index on ties, so u = e_x gives the z axis).
/// Identity if u or v is 0.
Eigen::Quaterniond FindQuaternion(const Eigen::Vector3d& u, const Eigen::Vector3d& v);

/// Axis–angle form of a unit quaternion (docs/quadcopter.md "Demonstrator" step 4):
/// angle = 2 acos(w) in [0, 2π] (computed as 2 atan2(‖(x,y,z)‖, w), equal for unit q and exact at
/// small angles), axis = (x,y,z)/‖(x,y,z)‖; both zero when the vector part is zero.
struct AxisAngle {
  Eigen::Vector3d axis = Eigen::Vector3d::Zero();
  double angle_rad = 0.0;
};
AxisAngle AxisAngleOf(const Eigen::Quaterniond& q);

/// The demonstrator (docs/quadcopter.md "Demonstrator", steps 1–8). Immutable; one instance serves
/// many threads.
class TiltPrioritizedController {
 public:
  TiltPrioritizedController(const ControllerGains& gains, const sim::QuadcopterParams& params);

  const ControllerGains& gains() const { return gains_; }
  const sim::QuadcopterParams& params() const { return params_; }

  /// The commanded input [‖F_ref‖ (N), M_ref (N·m, body)] at state x for target position p_ref (m,
  /// inertial), with v_ref = ω_ref = 0 and reference body x-axis gains().reference_x_axis.
  /// Unclamped: the plant clamps.
  sim::Action Compute(const sim::State& x, const Eigen::Vector3d& p_ref) const;

 private:
  ControllerGains gains_;
  sim::QuadcopterParams params_;
  Eigen::Vector3d reference_x_axis_;  ///< gains_.reference_x_axis, unit length
};

}  // namespace gps::control
