#include "gps/sim/quadcopter.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

namespace gps::sim {
namespace {

using Eigen::Matrix3d;
using Eigen::Vector3d;
using Eigen::Vector4d;

Matrix3d Skew(const Vector3d& a) {
  Matrix3d s;
  s << 0, -a.z(), a.y(), a.z(), 0, -a.x(), -a.y(), a.x(), 0;
  return s;
}

// Rotation body → inertial of the quaternion (w, x, y, z) by the unit-quaternion formula. Inside RK4
// stages the quaternion is within O(h^5) of unit length, so the formula is used as is.
Matrix3d RotationOf(const Vector4d& q) {
  const double w = q(0), x = q(1), y = q(2), z = q(3);
  Matrix3d R;
  R << 1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),  //
      2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),   //
      2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y);
  return R;
}

// ∂R/∂q_i for i = w, x, y, z, of the formula above.
void RotationPartials(const Vector4d& q, Matrix3d dR[4]) {
  const double w = q(0), x = q(1), y = q(2), z = q(3);
  dR[0] << 0, -z, y, z, 0, -x, -y, x, 0;
  dR[1] << 0, y, z, y, -2 * x, -w, z, w, -2 * x;
  dR[2] << -2 * y, x, w, x, 0, z, -w, z, -2 * y;
  dR[3] << -2 * z, -w, x, w, -2 * z, y, x, y, 0;
  for (int i = 0; i < 4; ++i) dR[i] *= 2.0;
}

// Largest |ω|·h of one RK4 step before the step is split, and the most pieces a step is split into.
constexpr double kMaxRateStep = 1.0;
constexpr int kMaxPieces = 4096;

}  // namespace

State StateAtRest(const Eigen::Vector3d& position) {
  State x = State::Zero();
  x.segment<3>(StateIndex::kPosition) = position;
  x(StateIndex::kQuaternion) = 1.0;
  return x;
}

Eigen::Quaterniond AttitudeOf(const State& x) {
  const int i = StateIndex::kQuaternion;
  return Eigen::Quaterniond(x(i), x(i + 1), x(i + 2), x(i + 3));
}

SimplifiedQuadcopter::SimplifiedQuadcopter(const QuadcopterParams& params, double dt_s,
                                           int substeps)
    : params_(params), dt_(dt_s), substeps_(substeps) {
  if (!(dt_s > 0.0))
    throw std::invalid_argument("plant: dt must be > 0, got " + std::to_string(dt_s));
  if (substeps < 1)
    throw std::invalid_argument("plant: substeps must be >= 1, got " + std::to_string(substeps));
  if (!(params.mass_kg > 0.0) || !(params.inertia_kgm2.minCoeff() > 0.0))
    throw std::invalid_argument("plant: mass and inertia must be positive");
}

Action SimplifiedQuadcopter::Clamp(const Action& u) const {
  return u.cwiseMax(-params_.action_limit).cwiseMin(params_.action_limit);
}

State SimplifiedQuadcopter::Derivative(const State& x, const Action& u) const {
  const Vector3d v = x.segment<3>(StateIndex::kVelocity);
  const Vector4d q = x.segment<4>(StateIndex::kQuaternion);
  const Vector3d w = x.segment<3>(StateIndex::kRate);
  // The rotation of the *normalised* quaternion: inside an RK4 step the stage quaternions are not
  // unit, and at high body rates the unit-quaternion formula would scale the thrust by about ‖q‖²
  // and feed a runaway (seen as NaN samples of noisy sub-policies).
  const Matrix3d R = RotationOf(q / q.norm());
  const Vector3d& inertia = params_.inertia_kgm2;

  // Body drag F_d = −k_d ⊙ v_b ⊙ |v_b|, v_b = Rᵀ v (thesis eq. D.11).
  const Vector3d v_b = R.transpose() * v;
  const Vector3d drag = -params_.drag_Ns2pm2.cwiseProduct(v_b).cwiseProduct(v_b.cwiseAbs());
  const Vector3d force_b = Vector3d(0, 0, u(0)) + drag;

  State xdot;
  xdot.segment<3>(StateIndex::kPosition) = v;
  xdot.segment<3>(StateIndex::kVelocity) =
      R * force_b / params_.mass_kg + Vector3d(0, 0, -params_.gravity_mps2);
  // q̇ = ½ q ⊗ (0, ω) (thesis eq. D.4).
  xdot(StateIndex::kQuaternion) = -0.5 * q.tail<3>().dot(w);
  xdot.segment<3>(StateIndex::kQuaternion + 1) = 0.5 * (q(0) * w + q.tail<3>().cross(w));
  // ω̇ = I⁻¹ (M − ω × I ω) (thesis eq. D.5).
  const Vector3d Iw = inertia.cwiseProduct(w);
  xdot.segment<3>(StateIndex::kRate) = (u.tail<3>() - w.cross(Iw)).cwiseQuotient(inertia);
  return xdot;
}

void SimplifiedQuadcopter::DerivativeJacobians(const State& x, const Action& u,
                                               Eigen::Matrix<double, 13, 13>* A,
                                               Eigen::Matrix<double, 13, 4>* B) const {
  const Vector3d v = x.segment<3>(StateIndex::kVelocity);
  const Vector4d q = x.segment<4>(StateIndex::kQuaternion);
  const Vector3d w = x.segment<3>(StateIndex::kRate);
  // R(q/‖q‖): ∂R/∂q = Σ_i ∂R/∂q̂_i · ∂q̂_i/∂q with ∂q̂/∂q = (I − q̂ q̂ᵀ)/‖q‖.
  const double q_norm = q.norm();
  const Vector4d q_unit = q / q_norm;
  const Matrix3d R = RotationOf(q_unit);
  Matrix3d dR_unit[4];
  RotationPartials(q_unit, dR_unit);
  const Eigen::Matrix4d projection =
      (Eigen::Matrix4d::Identity() - q_unit * q_unit.transpose()) / q_norm;
  Matrix3d dR[4];
  for (int j = 0; j < 4; ++j) {
    dR[j].setZero();
    for (int i = 0; i < 4; ++i) dR[j] += dR_unit[i] * projection(i, j);
  }
  const Vector3d& inertia = params_.inertia_kgm2;
  const double m = params_.mass_kg;
  constexpr int P = StateIndex::kPosition, V = StateIndex::kVelocity, Q = StateIndex::kQuaternion,
                W = StateIndex::kRate;

  const Vector3d v_b = R.transpose() * v;
  const Vector3d drag = -params_.drag_Ns2pm2.cwiseProduct(v_b).cwiseProduct(v_b.cwiseAbs());
  const Vector3d force_b = Vector3d(0, 0, u(0)) + drag;
  // ∂F_d/∂v_b = diag(−2 k_d |v_b|).
  const Matrix3d ddrag = (-2.0 * params_.drag_Ns2pm2.cwiseProduct(v_b.cwiseAbs())).asDiagonal();

  A->setZero();
  A->block<3, 3>(P, V).setIdentity();
  A->block<3, 3>(V, V) = R * ddrag * R.transpose() / m;
  for (int i = 0; i < 4; ++i) {
    const Vector3d dv_b = dR[i].transpose() * v;
    A->block<3, 1>(V, Q + i) = (dR[i] * force_b + R * ddrag * dv_b) / m;
  }
  // q̇ = ½ [[0, −ωᵀ], [ω, −[ω]×]] q and ∂q̇/∂ω = ½ [[−q_vᵀ], [q_w I + [q_v]×]].
  A->block<1, 3>(Q, Q + 1) = -0.5 * w.transpose();
  A->block<3, 1>(Q + 1, Q) = 0.5 * w;
  A->block<3, 3>(Q + 1, Q + 1) = -0.5 * Skew(w);
  A->block<1, 3>(Q, W) = -0.5 * q.tail<3>().transpose();
  A->block<3, 3>(Q + 1, W) = 0.5 * (q(0) * Matrix3d::Identity() + Skew(q.tail<3>()));
  // ∂/∂ω of −I⁻¹ (ω × Iω) = I⁻¹ ([Iω]× − [ω]× I).
  const Vector3d Iw = inertia.cwiseProduct(w);
  A->block<3, 3>(W, W) = inertia.cwiseInverse().asDiagonal() *
                         (Skew(Iw) - Skew(w) * inertia.asDiagonal().toDenseMatrix());

  B->setZero();
  B->block<3, 1>(V, 0) = R.col(2) / m;
  B->block<3, 3>(W, 1) = inertia.cwiseInverse().asDiagonal();
}

State SimplifiedQuadcopter::Rk4(const State& x, const Action& u, double h) const {
  const State k1 = Derivative(x, u);
  const State k2 = Derivative(x + 0.5 * h * k1, u);
  const State k3 = Derivative(x + 0.5 * h * k2, u);
  const State k4 = Derivative(x + h * k3, u);
  State next = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
  next.segment<4>(StateIndex::kQuaternion).normalize();
  return next;
}

State SimplifiedQuadcopter::Step(const State& x, const Action& u) const {
  const Action clamped = Clamp(u);
  const double h = dt_ / substeps_;
  State next = x;
  for (int s = 0; s < substeps_; ++s) {
    // Stability guard: explicit RK4 on the rotational dynamics diverges once |ω|·h is a few units
    // (an unstable trajectory can spin up to hundreds of rad/s against dt = 0.03). Such a step is
    // split so that |ω|·h ≤ kMaxRateStep; below that (|ω| < 33 rad/s at the defaults, i.e. every
    // flight that is not tumbling) the integration is plain RK4 (docs/quadcopter.md
    // "Integration").
    const double rate = next.segment<3>(StateIndex::kRate).norm();
    int pieces = 1;
    if (rate * h > kMaxRateStep) {
      pieces = static_cast<int>(std::min(std::ceil(rate * h / kMaxRateStep), double{kMaxPieces}));
    }
    const double h_piece = h / pieces;
    for (int p = 0; p < pieces; ++p) next = Rk4(next, clamped, h_piece);
  }
  return next;
}

}  // namespace gps::sim
