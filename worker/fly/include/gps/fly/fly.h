#pragma once

// `gpsfarm fly`: fly one trajectory of the quadcopter and write it as CSV.
// The command line (app/fly_command.cc) parses its strings into FlyOptions; RunFly checks the
// combination and writes the CSV.

#include <cstdint>
#include <iosfwd>
#include <string>

#include "gps/base/status.h"
#include "gps/sim/quadcopter.h"
#include "gps/sim/rotor_quadcopter.h"

namespace gps::fly {

enum class FlyPolicy { kController, kHover, kZero };
enum class PlantKind { kSimple, kRotor };

struct FlyOptions {
  sim::State x0 = sim::StateAtRest(Eigen::Vector3d::Zero());
  int steps = 80;
  double dt_s = 0.03;
  int substeps = 1;
  FlyPolicy policy = FlyPolicy::kController;
  std::string gains = "smooth";  // "smooth" (default) | "thesis" (docs/reproduction.md)
  double target_offset_m = 0.0;  // p_ref = d·(1, 1, 1)
  double noise_variance = 0.0;   // squiggly: N(0, V·I4) added to the controller output
  std::uint64_t seed = 0;
  PlantKind plant = PlantKind::kSimple;
  /// The plant's constants: `body` for both plants, the rotor model's for kRotor (the app fills
  /// them from the configuration's plant.* keys, gps::mdgps::RotorPlantFromConfig).
  sim::RotorParams plant_params;
  double rotor_integration_step_s = 1e-5;  ///< RK4 step of the rotor model (plant.rotor)
  /// e_x,ref of the demonstrator (demonstrator.reference_x_axis).
  Eigen::Vector3d reference_x_axis = Eigen::Vector3d::UnitX();
};

/// Checks the option combination (positive dt, non-negative variance, known gain set, ...):
/// kInvalidArgument with a one-line message naming the option.
Status ValidateFlyOptions(const FlyOptions& options);

/// Writes the CSV: header `t,px,py,pz,vx,vy,vz,qw,qx,qy,qz,wx,wy,wz,F,Mx,My,Mz,dist`, one row per
/// step with the state at t and the action the policy commanded at t (before the plant's clamp),
/// and a last row with the final state and empty action cells. dist = ‖p − p*‖ (target p* = 0).
/// Writes nothing for options ValidateFlyOptions refuses, and returns its Status.
Status RunFly(const FlyOptions& options, std::ostream& out);

}  // namespace gps::fly
