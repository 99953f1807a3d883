#include "gps/sim/rotor_quadcopter.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

namespace gps::sim {
namespace {

using Eigen::Vector3d;

// Signed square law shared by thrust (eq. D.10) and propeller drag (eq. D.16).
MotorVector SignedSquare(const MotorVector& alpha) { return alpha.cwiseProduct(alpha.cwiseAbs()); }

void RequirePositive(double value, const char* what) {
  if (!(value > 0.0)) {
    throw std::invalid_argument(std::string("rotor plant: ") + what + " must be > 0, got " +
                                std::to_string(value));
  }
}

}  // namespace

Eigen::Matrix<double, kMotorCount, 2> RotorQuadcopter::MotorSigns() {
  Eigen::Matrix<double, kMotorCount, 2> signs;
  signs << -1, -1,  // motor 1
      +1, -1,       // motor 2
      +1, +1,       // motor 3
      -1, +1;       // motor 4
  return signs;
}

MotorVector RotorQuadcopter::SpinDirections() {
  // s_i = sign(x_i)·sign(y_i): the diagonals share a direction, and {1, sgn x, sgn y, s} are
  // mutually orthogonal, which decouples thrust, Mx, My and Mz in the mixing below.
  return MotorVector(+1, -1, +1, -1);
}

RotorState RotorQuadcopter::Join(const State& body, const MotorVector& prop_rates) {
  RotorState x;
  x.head<kStateDim>() = body;
  x.tail<kMotorCount>() = prop_rates;
  return x;
}

RotorQuadcopter::RotorQuadcopter(const RotorParams& params, double dt_s, double internal_step_s)
    : params_(params), body_(params.body, dt_s), dt_(dt_s), internal_steps_(0) {
  RequirePositive(internal_step_s, "internal step");
  RequirePositive(params.lift_coefficient, "lift_coefficient");
  RequirePositive(params.drag_torque_coefficient, "drag_torque_coefficient");
  RequirePositive(params.propeller_inertia_kgm2, "propeller_inertia_kgm2");
  RequirePositive(params.max_motor_torque_nm, "max_motor_torque_nm");
  RequirePositive(params.arm_x_m, "arm_x_m");
  RequirePositive(params.arm_y_m, "arm_y_m");
  RequirePositive(params.rate_gain, "rate_gain");
  if (internal_step_s > dt_s) throw std::invalid_argument("rotor plant: internal step > dt");
  const double ratio = dt_s / internal_step_s;
  const double steps = std::round(ratio);
  if (std::abs(ratio - steps) > 1e-9 * ratio || steps > 1e9) {
    throw std::invalid_argument("rotor plant: dt must be an integer multiple of the internal step");
  }
  internal_steps_ = static_cast<int>(steps);
}

Action RotorQuadcopter::SimplifiedLimits() const {
  // Thesis eq. D.36 with α_max from eq. D.35.
  const double alpha_max_sq = params_.max_motor_torque_nm / params_.drag_torque_coefficient;
  const double f_max = params_.lift_coefficient * alpha_max_sq;  // one motor
  return Action(4 * f_max, 4 * params_.arm_y_m * f_max, 4 * params_.arm_x_m * f_max,
                4 * params_.max_motor_torque_nm);
}

MotorVector RotorQuadcopter::TiltThrust(const Action& u) const {
  const Eigen::Matrix<double, kMotorCount, 2> signs = MotorSigns();
  // M_th = Σ r_i × (0, 0, f_i) = Σ (y_i f_i, −x_i f_i, 0) (eq. D.14), so a differential thrust
  // a·sgn(y_i) gives Mx = 4 r_y a and b·sgn(x_i) gives My = −4 r_x b (eq. D.32, re-derived).
  MotorVector thrust = MotorVector::Constant(u(0) / 4.0);
  thrust += (u(1) / (4.0 * params_.arm_y_m)) * signs.col(1);
  thrust -= (u(2) / (4.0 * params_.arm_x_m)) * signs.col(0);
  return thrust;
}

MotorVector RotorQuadcopter::RatesOf(const MotorVector& thrust) const {
  // Eq. D.33: β = f/k_l, α = sign(β) √|β|.
  const MotorVector beta = thrust / params_.lift_coefficient;
  return beta.cwiseSign().cwiseProduct(beta.cwiseAbs().cwiseSqrt());
}

MotorVector RotorQuadcopter::SteadyStateRates(const Action& u) const {
  // Steady α: τ_i = τ_d,i = (k_pd/k_l) f_i and the body yaw is −Σ s_i τ_i (eq. D.15), so the
  // thrust pattern c·s_i gives Mz = −4 (k_pd/k_l) c; it adds no thrust, Mx or My ({1, sgn x,
  // sgn y, s} are orthogonal).
  return RatesOf(TiltThrust(u) -
                 (params_.lift_coefficient / params_.drag_torque_coefficient * u(3) / 4.0) *
                     SpinDirections());
}

MotorVector RotorQuadcopter::ReferenceRates(const RotorState& x, const Action& u) const {
  const MotorVector base = TiltThrust(u);
  if (params_.yaw_allocation == YawAllocation::kThesisAsPrinted) return RatesOf(base);
  // Find c with h(c) = Σ s_i α_i(base + c s) − Σ s_i α_i = 0. h is increasing in c (each
  // s_i α_i(f_i) rises with c): Newton from c = 0, keeping a bracket [lo, hi] from the signs seen
  // and bisecting (or doubling outward) when a Newton step leaves it, since α'(f) = 1/(2√(k_l|f|))
  // is unbounded at f = 0. Usually 2–3 iterations.
  const MotorVector s = SpinDirections();
  const double target = s.dot(x.tail<kMotorCount>());
  const double tolerance = 1e-12 * (1.0 + std::abs(target));
  const double scale = std::max(base.cwiseAbs().maxCoeff(), 1e-3);
  const double inv_two_sqrt_k = 0.5 / std::sqrt(params_.lift_coefficient);
  double lo = -std::numeric_limits<double>::infinity();
  double hi = std::numeric_limits<double>::infinity();
  double c = 0.0;
  for (int iteration = 0; iteration < 200; ++iteration) {
    const MotorVector f = base + c * s;
    const double value = s.dot(RatesOf(f)) - target;
    if (std::abs(value) <= tolerance) break;
    if (value > 0)
      hi = c;
    else
      lo = c;
    const double slope = inv_two_sqrt_k * f.cwiseAbs().cwiseSqrt().cwiseInverse().sum();
    double next = c - value / slope;
    if (!(next > lo && next < hi)) {
      if (std::isfinite(lo) && std::isfinite(hi)) {
        next = 0.5 * (lo + hi);
      } else {
        next =
            value > 0 ? c - 2 * std::max(std::abs(c), scale) : c + 2 * std::max(std::abs(c), scale);
      }
    }
    if (std::isfinite(lo) && std::isfinite(hi) && hi - lo <= 1e-15 * scale) break;
    c = next;
  }
  return RatesOf(base + c * s);
}

MotorVector RotorQuadcopter::MotorTorques(const RotorState& x, const Action& u) const {
  const MotorVector alpha = x.tail<kMotorCount>();
  const MotorVector s = SpinDirections();
  const MotorVector drag = params_.drag_torque_coefficient * SignedSquare(alpha);  // eq. D.16
  // Eq. D.34: the τ_d term cancels the propeller drag so that α̇ = K_α (α_ref − α)/I_p.
  MotorVector torque = params_.rate_gain * (ReferenceRates(x, u) - alpha) + drag;
  if (params_.yaw_allocation == YawAllocation::kDirectTorque) {
    // Set the spin mode: −Σ s_i τ_i = Mz exactly (eq. D.15). K_α (α_ref − α) has no spin mode
    // (ReferenceRates keeps Σ s_i α_i), so this replaces the drag's spin mode by −Mz.
    torque -= ((u(3) + s.dot(drag)) / 4.0) * s;
  } else {
    // Eq. D.31, with the sign that makes its reaction −Σ τ_z,i s_i equal +Mz under eq. D.15.
    torque -= (u(3) / 4.0) * s;
  }
  const double limit = params_.max_motor_torque_nm;
  return torque.cwiseMax(-limit).cwiseMin(limit);
}

Action RotorQuadcopter::BodyWrench(const RotorState& x, const MotorVector& torque) const {
  const MotorVector alpha = x.tail<kMotorCount>();
  const double limit = params_.max_motor_torque_nm;
  const MotorVector tau = torque.cwiseMax(-limit).cwiseMin(limit);
  const MotorVector thrust = params_.lift_coefficient * SignedSquare(alpha);  // eq. D.10
  const Eigen::Matrix<double, kMotorCount, 2> signs = MotorSigns();
  Action wrench;
  wrench(0) = thrust.sum();                                 // eq. D.9
  wrench(1) = params_.arm_y_m * signs.col(1).dot(thrust);   // Σ y_i f_i     (eq. D.14)
  wrench(2) = -params_.arm_x_m * signs.col(0).dot(thrust);  // −Σ x_i f_i    (eq. D.14)
  wrench(3) = -SpinDirections().dot(tau);                   // −Σ τ_i u_m,i  (eq. D.15)
  return wrench;
}

RotorState RotorQuadcopter::Derivative(const RotorState& x, const MotorVector& torque) const {
  const double limit = params_.max_motor_torque_nm;
  const MotorVector tau = torque.cwiseMax(-limit).cwiseMin(limit);
  const MotorVector alpha = x.tail<kMotorCount>();
  RotorState xdot;
  xdot.head<kStateDim>() = body_.Derivative(Body(x), BodyWrench(x, tau));
  // Eq. D.6 with the drag torque of eq. D.16.
  xdot.tail<kMotorCount>() = (tau - params_.drag_torque_coefficient * SignedSquare(alpha)) /
                             params_.propeller_inertia_kgm2;
  return xdot;
}

RotorState RotorQuadcopter::Step(const RotorState& x0, const Action& commanded) const {
  const Action u = body_.Clamp(commanded);
  const double h = internal_step();
  RotorState x = x0;
  for (int s = 0; s < internal_steps_; ++s) {
    // The motor controller samples the state once per internal step (zero-order hold): at
    // h = 1e-5 s the discrete rate loop contracts by 1 − h K_α/I_p ≈ 0.70 per step.
    const MotorVector tau = MotorTorques(x, u);
    const RotorState k1 = Derivative(x, tau);
    const RotorState k2 = Derivative(x + 0.5 * h * k1, tau);
    const RotorState k3 = Derivative(x + 0.5 * h * k2, tau);
    const RotorState k4 = Derivative(x + h * k3, tau);
    x += (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
    x.segment<4>(StateIndex::kQuaternion).normalize();
  }
  return x;
}

RotorState RotorQuadcopter::HoverAt(const Vector3d& position) const {
  const QuadcopterParams& body = params_.body;
  const Action hover(body.mass_kg * body.gravity_mps2, 0, 0, 0);
  return Join(StateAtRest(position), SteadyStateRates(hover));
}

}  // namespace gps::sim
