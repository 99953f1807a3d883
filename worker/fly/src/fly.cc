#include "gps/fly/fly.h"

#include <charconv>
#include <cmath>
#include <cstdio>
#include <ostream>
#include <vector>

#include "gps/base/random.h"
#include "gps/control/tilt_controller.h"
#include "gps/sim/rotor_quadcopter.h"

namespace gps::fly {
namespace {

std::vector<std::string> SplitCommas(const std::string& text) {
  std::vector<std::string> parts;
  std::string::size_type start = 0;
  while (true) {
    const auto comma = text.find(',', start);
    parts.push_back(text.substr(start, comma - start));
    if (comma == std::string::npos) break;
    start = comma + 1;
  }
  return parts;
}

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

double ParseNumber(const std::string& text, const std::string& what) {
  double value = 0.0;
  const char* first = text.data();
  const char* last = text.data() + text.size();
  if (!text.empty() && *first == '+') ++first;  // from_chars rejects a leading '+'
  const auto [end, error] = std::from_chars(first, last, value);
  if (text.empty() || error != std::errc() || end != last || !std::isfinite(value)) {
    throw UsageError(what + ": '" + text + "' is not a finite number");
  }
  return value;
}

std::int64_t ParseCount(const std::string& text, const std::string& what, bool allow_zero) {
  std::int64_t value = 0;
  const auto [end, error] = std::from_chars(text.data(), text.data() + text.size(), value);
  if (text.empty() || error != std::errc() || end != text.data() + text.size()) {
    throw UsageError(what + ": '" + text + "' is not a whole number");
  }
  if (value < 0 || (!allow_zero && value == 0)) {
    throw UsageError(what + ": must be " + (allow_zero ? "non-negative" : "positive") + ", got " +
                     text);
  }
  return value;
}

sim::State ParseInitialState(const std::string& text) {
  const std::vector<std::string> parts = SplitCommas(text);
  const auto n = parts.size();
  if (n != 3 && n != 6 && n != 10 && n != 13) {
    throw UsageError("--x0: expected 3, 6, 10 or 13 comma-separated numbers "
                     "(position[, velocity[, quaternion w,x,y,z[, body rates]]]), got " +
                     std::to_string(n));
  }
  sim::State x = sim::StateAtRest(Eigen::Vector3d::Zero());
  for (std::size_t i = 0; i < n; ++i) {
    x(static_cast<int>(i)) = ParseNumber(parts[i], "--x0 element " + std::to_string(i + 1));
  }
  if (n >= 10) {
    auto q = x.segment<4>(sim::StateIndex::kQuaternion);
    const double norm = q.norm();
    // Accept quaternions typed to a few digits (e.g. 0.7071), renormalise them exactly.
    if (std::abs(norm - 1.0) > 1e-3) {
      char buffer[64];
      std::snprintf(buffer, sizeof buffer, "%.6g", norm);
      throw UsageError(std::string("--x0: the quaternion (elements 7-10) must be unit, its norm is ") +
                       buffer);
    }
    q /= norm;
  }
  return x;
}

void ValidateFlyOptions(const FlyOptions& options) {
  if (options.steps < 0) throw UsageError("--steps: must be non-negative");
  if (!(options.dt_s > 0.0)) throw UsageError("--dt: must be positive");
  if (options.substeps < 1) throw UsageError("--substeps: must be positive");
  if (!(options.noise_variance >= 0.0)) throw UsageError("--noise-var: must be non-negative");
  if (options.gains != "thesis" && options.gains != "smooth") {
    throw UsageError("--gains: expected 'thesis' or 'smooth', got '" + options.gains + "'");
  }
}

void RunFly(const FlyOptions& options, std::ostream& out) {
  ValidateFlyOptions(options);
  const sim::QuadcopterParams params;
  const control::ControllerGains gains = options.gains == "smooth"
                                             ? control::ControllerGains::Smooth()
                                             : control::ControllerGains::Thesis();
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
    sim::RotorParams rotor_params;
    rotor_params.body = params;
    const sim::RotorQuadcopter plant(rotor_params, options.dt_s);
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
}

}  // namespace gps::fly
