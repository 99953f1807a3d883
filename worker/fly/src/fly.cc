#include "gps/fly/fly.h"

#include <cmath>
#include <cstdio>
#include <optional>
#include <ostream>
#include <stdexcept>
#include <string>

#include "gps/base/random.h"
#include "gps/control/tilt_controller.h"
#include "gps/sim/rotor_quadcopter.h"

namespace gps::fly {
namespace {

// One CSV cell: %.10g keeps 1e-9 m position changes visible and round-trips the clamp limits.
void Cell(std::ostream& out, double value) {
  char buffer[32];
  std::snprintf(buffer, sizeof buffer, "%.10g", value);
  out << buffer;
}

void WriteRow(std::ostream& out, double t, const sim::State& x, const sim::Action* u) {
  Cell(out, t);
  for (int i = 0; i < sim::kStateDim; ++i) {
    out << ',';
    Cell(out, x(i));
  }
  for (int i = 0; i < sim::kActionDim; ++i) {
    out << ',';
    if (u != nullptr) Cell(out, (*u)(i));
  }
  out << ',';
  Cell(out, x.segment<3>(sim::StateIndex::kPosition).norm());
  out << '\n';
}

}  // namespace

Status ValidateFlyOptions(const FlyOptions& options) {
  if (options.steps < 0) return Status::InvalidArgument("--steps: must be non-negative");
  if (!(options.dt_s > 0.0)) return Status::InvalidArgument("--dt: must be positive");
  if (options.substeps < 1) return Status::InvalidArgument("--substeps: must be positive");
  if (!(options.noise_variance >= 0.0)) {
    return Status::InvalidArgument("--noise-var: must be non-negative");
  }
  if (options.gains != "thesis" && options.gains != "smooth") {
    return Status::InvalidArgument("--gains: expected 'thesis' or 'smooth', got '" + options.gains +
                                   "'");
  }
  return Status::Ok();
}

Status RunFly(const FlyOptions& options, std::ostream& out) {
  if (Status s = ValidateFlyOptions(options); !s.ok()) return s;
  const sim::QuadcopterParams& params = options.plant_params.body;
  control::ControllerGains gains = options.gains == "smooth" ? control::ControllerGains::Smooth()
                                                             : control::ControllerGains::Thesis();
  gains.reference_x_axis = options.reference_x_axis;
  const control::TiltPrioritizedController controller(gains, params);
  const Eigen::Vector3d p_ref = options.target_offset_m * Eigen::Vector3d::Ones();
  RandomStream noise(options.seed, "fly/noise");
  const double noise_sd = std::sqrt(options.noise_variance);

  auto command = [&](const sim::State& x) {
    sim::Action u;
    switch (options.policy) {
      case FlyPolicy::kController: u = controller.Compute(x, p_ref); break;
      case FlyPolicy::kHover: u << params.mass_kg * params.gravity_mps2, 0, 0, 0; break;
      case FlyPolicy::kZero: u.setZero(); break;
    }
    if (noise_sd > 0.0) {
      for (int i = 0; i < sim::kActionDim; ++i) u(i) += noise_sd * noise.Normal();
    }
    return u;
  };

  out << "t,px,py,pz,vx,vy,vz,qw,qx,qy,qz,wx,wy,wz,F,Mx,My,Mz,dist\n";
  sim::State x = options.x0;
  if (options.plant == PlantKind::kSimple) {
    const sim::SimplifiedQuadcopter plant(params, options.dt_s, options.substeps);
    for (int t = 0; t < options.steps; ++t) {
      const sim::Action u = command(x);
      WriteRow(out, t * options.dt_s, x, &u);
      x = plant.Step(x, u);
    }
  } else {
    // The rotor plant integrates its own fine step; --substeps does not apply to it.
    std::optional<sim::RotorQuadcopter> rotor;
    try {
      rotor.emplace(options.plant_params, options.dt_s, options.rotor_integration_step_s);
    } catch (const std::invalid_argument& e) {
      return Status::InvalidArgument(std::string("--plant rotor: ") + e.what());
    }
    const sim::RotorQuadcopter& plant = *rotor;
    sim::RotorState xr = plant.HoverAt(x.segment<3>(sim::StateIndex::kPosition));
    xr.head<sim::kStateDim>() = x;
    for (int t = 0; t < options.steps; ++t) {
      const sim::Action u = command(x);
      WriteRow(out, t * options.dt_s, x, &u);
      xr = plant.Step(xr, u);
      x = sim::RotorQuadcopter::Body(xr);
    }
  }
  WriteRow(out, options.steps * options.dt_s, x, nullptr);
  return Status::Ok();
}

}  // namespace gps::fly
