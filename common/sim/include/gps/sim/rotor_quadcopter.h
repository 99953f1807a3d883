#pragma once

// The full rotor quadcopter (docs/quadcopter.md "Rotor model", thesis app. D.1, eqs. D.1–D.16) and
// the motor-level controller of eqs. D.31–D.34 that lets it be driven by the simplified model's
// input [F, Mx, My, Mz]. It exists to check the simplification of thesis D.2.1: driven this way,
// the rotor plant must follow the simplified one. Fixed-size types throughout; no allocation.
//
// Motor numbering and geometry (body frame, z up, viewed from above; counter-clockwise order):
//
//        4 (−r_x, +r_y) s=−1      3 (+r_x, +r_y) s=+1
//                     ↖          ↗
//                          [body]  → +x   (+y up the page)
//                     ↙          ↘
//        1 (−r_x, −r_y) s=+1      2 (+r_x, −r_y) s=−1
//
// s_i is the direction of positive motor torque/rate about body z (u_m,i = s_i e_z, alternating
// (+, −, +, −), so diagonal motors share a direction). This numbering reproduces the printed sign
// vectors of eq. D.32 (Mx: (−1, −1, +1, ·), My: (+1, −1, −1, +1)); the element it lost is +1.

#include <Eigen/Core>

#include "gps/sim/quadcopter.h"

namespace gps::sim {

inline constexpr int kMotorCount = 4;
inline constexpr int kRotorStateDim = kStateDim + kMotorCount;

/// 17 states: the 13 body states of State (same order), then the propeller rates α (rad/s).
using RotorState = Eigen::Matrix<double, kRotorStateDim, 1>;
/// One value per motor, in the numbering above (torques N·m, rates rad/s, thrusts N).
using MotorVector = Eigen::Matrix<double, kMotorCount, 1>;

/// Offset of the propeller rates in RotorState (the body block starts at 0).
inline constexpr int kPropRateIndex = kStateDim;

/// How the motor controller realises the commanded yaw moment Mz.
///
/// The body feels the motor torques' reaction −Σ τ_i u_m,i (eq. D.15) at once, whereas a yaw from
/// the propeller drag differential builds up with the propellers' open-loop time constant
/// I_p/(2 k_pd ᾱ) ≈ 0.24 s and swaps ~I_p Σ|Δα| of angular momentum with the body on the way (eight
/// times Mz·dt at dt = 0.03 for a drag-differential step: enough to destabilise the demonstrator's
/// yaw loop). So yaw goes through the motor torques directly, as eq. D.31 intends.
enum class YawAllocation {
  /// Default. The spin-direction mode of the torques is set to realise Mz exactly at every instant,
  /// τ_z = −s (Mz + s·τ_d)/4, and the rate loop acts only on the other three modes (thrust, Mx, My):
  /// its target rates keep the current spin-mode Σ s_i α_i, which then drifts (≈ 0.24 s) toward the
  /// drag-differential equilibrium Σ s_i τ_d,i = −Mz. Thrust, Mx, My follow the command after the
  /// rate loop's lag; Mz follows it exactly while no motor torque saturates.
  kDirectTorque,
  /// Eqs. D.31–D.34 as printed (D.31's sign corrected so its reaction is +Mz under eq. D.15): the
  /// rate loop also acts on the spin mode and undoes the feed-forward within ~I_p/K_α; at steady
  /// state it realises only ≈ 2 k_pd ᾱ/K_α ≈ 1.4e-4 of Mz. Kept to show why the default differs.
  kThesisAsPrinted,
};

/// Rotor-model parameters (thesis table D.1, table D.2 for K_α). MKS units.
struct RotorParams {
  QuadcopterParams body;              ///< mass, inertia, drag, and the command clamp (eq. D.36)
  double lift_coefficient = 2.98e-6;  ///< N·s²: thrust per motor k_l α|α| along body +z (eq. D.10)
  double drag_torque_coefficient =
      1.140e-7;  ///< N·m·s²: propeller drag torque k_pd α|α| (eq. D.16)
  double propeller_inertia_kgm2 = 3.357e-5;  ///< kg·m²: I_p in α̇ = (τ − τ_d)/I_p (eq. D.6)
  double max_motor_torque_nm = 0.8;          ///< N·m: motor torques are clamped to ±τ_max
  double arm_x_m = 0.225;                    ///< m: motors at (±r_x, ±r_y, 0)
  double arm_y_m = 0.225;                    ///< m
  double rate_gain = 1.0;                    ///< N·m·s: motor-rate feedback gain (eq. D.34)
  YawAllocation yaw_allocation = YawAllocation::kDirectTorque;
};

/// The rotor plant with its motor controller. Immutable after construction (thread-safe const use).
class RotorQuadcopter {
 public:
  /// dt_s: control period over which a command is held; internal_step_s: the RK4 step of the
  /// rotor dynamics, at which the motor controller also runs (zero-order hold over each step).
  /// REQUIRES: dt_s > 0, 0 < internal_step_s ≤ dt_s, dt_s an integer multiple of internal_step_s
  /// (to 1e-9 relative), positive physical parameters. Throws std::invalid_argument otherwise.
  explicit RotorQuadcopter(const RotorParams& params = {}, double dt_s = 0.03,
                           double internal_step_s = 1e-5);

  const RotorParams& params() const { return params_; }
  double dt() const { return dt_; }
  /// The internal step actually used: dt / internal_steps().
  double internal_step() const { return dt_ / internal_steps_; }
  int internal_steps() const { return internal_steps_; }

  /// Input limits of the simplified model implied by the rotor parameters (thesis eq. D.36):
  /// F_max = 4 k_l α_max², Mx_max = 4 r_y k_l α_max², My_max = 4 r_x k_l α_max², Mz_max = 4 τ_max,
  /// with α_max = √(τ_max / k_pd) (the rate at which drag uses the whole motor torque).
  Action SimplifiedLimits() const;

  /// The propeller rates of the steady state (α̇ = 0, τ = τ_d) at which the rotors exert exactly
  /// u = [F, Mx, My, Mz]: per-motor thrust f = F/4 + Δf (eq. D.32, re-derived) plus the yaw pattern
  /// −s (k_l/k_pd) Mz/4 of the drag differential, α = sign(β)√|β|, β = f/k_l (eq. D.33).
  MotorVector SteadyStateRates(const Action& u) const;

  /// Target rates of the rate loop at state x: thrust f = F/4 + Δf + c s with c such that
  /// Σ s_i α_ref,i = Σ s_i α_i (kDirectTorque; safeguarded Newton on c), or c = 0 (kThesisAsPrinted).
  MotorVector ReferenceRates(const RotorState& x, const Action& u) const;

  /// Motor controller (eq. D.34): τ = K_α (α_ref − α) + τ_z + τ_d(α), clamped to ±τ_max, with τ_z
  /// per yaw_allocation. `u` is used as given (Step() clamps it first).
  MotorVector MotorTorques(const RotorState& x, const Action& u) const;

  /// The thrust and moments the rotors exert on the body for motor torques τ (clamped):
  /// [Σ k_l α_i|α_i|, M_th + M_τ] with M_th = Σ r_i × f_i (eq. D.14), M_τ = −Σ τ_i u_m,i (eq. D.15).
  /// Aerodynamic body drag is not included (it depends on the velocity; Derivative adds it).
  Action BodyWrench(const RotorState& x, const MotorVector& torque) const;

  /// Continuous-time derivative for motor torques τ (clamped inside): the body equations of the
  /// simplified model with BodyWrench as input, and α̇ = (τ − k_pd α|α|)/I_p (eq. D.6).
  RotorState Derivative(const RotorState& x, const MotorVector& torque) const;

  /// One control period: clamp `commanded` element-wise to params().body.action_limit (the same
  /// clamp the simplified plant applies, so both see one command), then internal_steps() times:
  /// τ = MotorTorques(x, u) held over one RK4 step, quaternion renormalised.
  RotorState Step(const RotorState& x, const Action& commanded) const;

  /// The 13 body states of a rotor state.
  static State Body(const RotorState& x) { return x.head<kStateDim>(); }
  /// A rotor state from body states and propeller rates.
  static RotorState Join(const State& body, const MotorVector& prop_rates);

  /// At rest, level, at p, with every propeller at the rate that carries the weight (m g / 4 each).
  RotorState HoverAt(const Eigen::Vector3d& position) const;

  /// Motor positions r_i (rows, body frame, m) and torque directions s_i, in the numbering above.
  static Eigen::Matrix<double, kMotorCount, 2> MotorSigns();  // (sign x_i, sign y_i)
  static MotorVector SpinDirections();                        // s_i = (+1, −1, +1, −1)

 private:
  MotorVector TiltThrust(const Action& u) const;         // F/4 + Δf (thrust, Mx, My)
  MotorVector RatesOf(const MotorVector& thrust) const;  // eq. D.33

  RotorParams params_;
  SimplifiedQuadcopter body_;  // body equations of motion (its clamp is not used here)
  double dt_;
  int internal_steps_;
};

}  // namespace gps::sim
