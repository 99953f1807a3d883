#include "gps/control/tilt_controller.h"

#include <cmath>
#include <numbers>
#include <stdexcept>
#include <string>

namespace gps::control {

using Eigen::Quaterniond;
using Eigen::Vector3d;

ControllerGains ControllerGains::Thesis() {
  // Thesis table D.2.
  ControllerGains g;
  g.K_p = Vector3d(4, 4, 4);
  g.K_v = Vector3d(4, 4, 4);
  g.K_omega = Vector3d(17.5, 17.5, 4900);
  g.K_xy = Vector3d(500, 500, 500);
  g.K_z = Vector3d(0, 0, 7000);
  return g;
}

ControllerGains ControllerGains::Smooth() {
  // Near level flight the z-angle loop is ψ̈ = −K_ω,z ψ̇ − (K_z,z/π) ψ (ρ̃_z ≈ ψ/π, eq. D.28).
  // Thesis gains: s² + 4900 s + 2228 has a slow root 0.4548 1/s (τ ≈ 2.20 s) and a fast one that
  // the 0.03 s control period cannot follow (the discrete rate loop multiplies ω_z by 1 − 147 per
  // step). K_ω,z = 20 gives 1 − 20·0.03 = 0.4 per step (stable, no overshoot); K_z,z = 28 puts the
  // slow root of s² + 20 s + 28/π at 0.4560 1/s (τ ≈ 2.19 s), the thesis's yaw time constant.
  ControllerGains g = Thesis();
  g.K_omega.z() = 20.0;
  g.K_z.z() = 28.0;
  return g;
}

ControllerGains GainsNamed(std::string_view name) {
  if (name == "thesis") return ControllerGains::Thesis();
  if (name == "smooth") return ControllerGains::Smooth();
  throw std::invalid_argument("unknown controller gain set '" + std::string(name) +
                              "' (expected thesis or smooth)");
}

Quaterniond FindQuaternion(const Vector3d& u, const Vector3d& v) {
  const double norms = u.norm() * v.norm();
  if (norms == 0.0) return Quaterniond::Identity();
  // Function 1 corrected (docs/quadcopter.md "Demonstrator" step 3): normalise
  // (‖u‖‖v‖ + u·v, u × v).
  const double w = norms + u.dot(v);
  const Vector3d axis = u.cross(v);
  const double length = std::sqrt(w * w + axis.squaredNorm());
  if (length > 1e-12 * norms) {
    return Quaterniond(w / length, axis.x() / length, axis.y() / length, axis.z() / length);
  }
  // Opposite vectors: a half turn about u × e_k, e_k the basis vector least aligned with u.
  int k = 0;
  u.cwiseAbs().minCoeff(&k);
  const Vector3d normal = u.cross(Vector3d::Unit(k)).normalized();
  return Quaterniond(0.0, normal.x(), normal.y(), normal.z());
}

AxisAngle AxisAngleOf(const Quaterniond& q) {
  AxisAngle result;
  const double s = q.vec().norm();
  if (s == 0.0) return result;
  result.axis = q.vec() / s;
  // = 2 acos(w) for unit q; atan2 keeps full precision at small angles, where the gain regression
  // (docs/quadcopter.md "Sub-policies from demonstrations") probes the controller.
  result.angle_rad = 2.0 * std::atan2(s, q.w());
  return result;
}

TiltPrioritizedController::TiltPrioritizedController(const ControllerGains& gains,
                                                     const sim::QuadcopterParams& params)
    : gains_(gains), params_(params), reference_x_axis_(gains.reference_x_axis.normalized()) {}

sim::Action TiltPrioritizedController::Compute(const sim::State& x,
                                               const Eigen::Vector3d& p_ref) const {
  constexpr double kPi = std::numbers::pi;
  const Vector3d p = x.segment<3>(sim::StateIndex::kPosition);
  const Vector3d v = x.segment<3>(sim::StateIndex::kVelocity);
  const Vector3d omega = x.segment<3>(sim::StateIndex::kRate);
  const Eigen::Matrix3d R = sim::AttitudeOf(x).normalized().toRotationMatrix();  // body → inertial

  // 1. Desired acceleration and thrust vector (eqs. D.17, D.18), v_ref = 0, inertial frame.
  const Vector3d a_ref = gains_.K_p.cwiseProduct(p_ref - p) - gains_.K_v.cwiseProduct(v);
  const Vector3d F_ref = params_.mass_kg * (a_ref + Vector3d(0, 0, params_.gravity_mps2));
  // 2. In body coordinates (eq. D.19 with the inertial → body rotation Rᵀ).
  const Vector3d F_b = R.transpose() * F_ref;
  // 3–4. Tilt: shortest arc from body z to F_b (eqs. D.20, D.26), ρ_xy = ρ/π.
  const AxisAngle tilt = AxisAngleOf(FindQuaternion(Vector3d::UnitZ(), F_b));
  const Vector3d tilt_error = (tilt.angle_rad / kPi) * tilt.axis;
  // 5. z-angle: reference x-axis in body coordinates projected on the body xy-plane (eqs.
  // D.22–D.24), magnitude scaled by the projection's length (eq. D.28).
  const Vector3d e_b = R.transpose() * reference_x_axis_;
  const Vector3d e_proj(e_b.x(), e_b.y(), 0.0);
  const AxisAngle z_angle = AxisAngleOf(FindQuaternion(Vector3d::UnitX(), e_proj));
  const Vector3d z_error = (z_angle.angle_rad / kPi) * e_proj.norm() * z_angle.axis;
  // 6. Reference angular acceleration (eq. D.29 with the attitude terms added;
  // docs/quadcopter.md "Corrections to the thesis").
  const Vector3d omega_dot_ref = -gains_.K_omega.cwiseProduct(omega) +
                                 gains_.K_xy.cwiseProduct(tilt_error) +
                                 gains_.K_z.cwiseProduct(z_error);
  // 7. Inverse rigid-body dynamics (eq. D.30 with one I; docs/quadcopter.md
  // "Corrections to the thesis").
  const Vector3d& inertia = params_.inertia_kgm2;
  const Vector3d M_ref =
      inertia.cwiseProduct(omega_dot_ref) + omega.cross(inertia.cwiseProduct(omega));
  // 8. u = (‖F_ref‖, M_ref).
  sim::Action u;
  u << F_ref.norm(), M_ref;
  return u;
}

}  // namespace gps::control
