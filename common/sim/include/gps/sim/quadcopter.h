#pragma once

// The simplified quadcopter body model every experiment uses (docs/quadcopter.md, thesis
// appendix D.2.1): 13 states, input [F, Mx, My, Mz] clamped by magnitude, RK4 with the input held
// over the control period. Everything here is a pure function of (state, input); no allocation.

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace gps::sim {

inline constexpr int kStateDim = 13;
inline constexpr int kActionDim = 4;

using State = Eigen::Matrix<double, kStateDim, 1>;
using Action = Eigen::Matrix<double, kActionDim, 1>;

/// Index of each block of the state vector: p (3), v (3), q = (w, x, y, z) (4), ω (3).
struct StateIndex {
  static constexpr int kPosition = 0;
  static constexpr int kVelocity = 3;
  static constexpr int kQuaternion = 6;  // w, x, y, z
  static constexpr int kRate = 10;
};

/// Physical parameters of the body (thesis table D.1). MKS units.
struct QuadcopterParams {
  double mass_kg = 0.468;
  double gravity_mps2 = 9.81;
  Eigen::Vector3d inertia_kgm2{4.856e-3, 4.856e-3, 8.801e-3};  // diagonal of I
  Eigen::Vector3d drag_Ns2pm2{4.33e-3, 4.33e-3, 4.33e-3};      // k_d, body axes
  /// |F| ≤ 83.6 N, |Mx|,|My| ≤ 18.8 N·m, |Mz| ≤ 3.2 N·m (thesis eq. D.36; symmetric clamp, eq. 22).
  Action action_limit{83.6, 18.8, 18.8, 3.2};
};

/// The state at position p, at rest, level (identity attitude).
State StateAtRest(const Eigen::Vector3d& position);

/// Attitude of a state as an Eigen quaternion (w, x, y, z order in the state vector).
Eigen::Quaterniond AttitudeOf(const State& x);

/// The body model. Immutable after construction, so one instance serves many threads.
class SimplifiedQuadcopter {
 public:
  /// REQUIRES: dt_s > 0, substeps ≥ 1. Throws std::invalid_argument otherwise.
  explicit SimplifiedQuadcopter(const QuadcopterParams& params = {}, double dt_s = 0.03,
                                int substeps = 1);

  const QuadcopterParams& params() const { return params_; }
  double dt() const { return dt_; }
  int substeps() const { return substeps_; }

  /// Element-wise symmetric clamp of the commanded input to the plant's limits.
  Action Clamp(const Action& u) const;

  /// Continuous-time state derivative ẋ = f(x, u) for an input that is already clamped.
  State Derivative(const State& x, const Action& u) const;

  /// Analytic Jacobians of Derivative(): A = ∂f/∂x (13×13), B = ∂f/∂u (13×4).
  void DerivativeJacobians(const State& x, const Action& u, Eigen::Matrix<double, 13, 13>* A,
                           Eigen::Matrix<double, 13, 4>* B) const;

  /// One control period: clamp u, then `substeps` RK4 steps of dt/substeps with u held, the
  /// quaternion renormalised after each RK4 step. A step whose body rate makes |ω|·h > 1 (a
  /// tumbling, already unstable trajectory) is split into equal RK4 pieces with |ω|·h ≤ 1, so that
  /// the integration stays bounded instead of diverging (plain RK4 diverges near |ω|·h ≈ 6, about
  /// 200 rad/s at dt = 0.03); ordinary flight (|ω| < 33 rad/s at the defaults) is unaffected.
  State Step(const State& x, const Action& u) const;

 private:
  State Rk4(const State& x, const Action& u, double h) const;

  QuadcopterParams params_;
  double dt_;
  int substeps_;
};

/// Thesis fig. 3: a trajectory is unstable if at any step ‖p − p*‖ > threshold (6 m).
inline constexpr double kUnstableDistance_m = 6.0;

}  // namespace gps::sim
