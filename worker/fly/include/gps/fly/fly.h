#pragma once

// `gpsfarm fly`: fly one trajectory of the quadcopter and write it as CSV (issue 2, item 5).
// The command-line front end parses strings into FlyOptions with the Parse* functions below, which
// throw UsageError with a one-line message; RunFly then writes the CSV.

#include <cstdint>
#include <iosfwd>
#include <stdexcept>
#include <string>

#include "gps/sim/quadcopter.h"

namespace gps::fly {

/// Bad user input on the command line; what() is one line saying what is wrong.
class UsageError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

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
};

/// `px,py,pz[,vx,vy,vz[,qw,qx,qy,qz[,wx,wy,wz]]]` → state; omitted parts: zero velocity, identity
/// attitude, zero rates. Throws UsageError for a wrong count, a non-number or a non-unit quaternion.
sim::State ParseInitialState(const std::string& text);
/// A finite double; `what` names the option in the message.
double ParseNumber(const std::string& text, const std::string& what);
/// A non-negative integer (`allow_zero` false: positive).
std::int64_t ParseCount(const std::string& text, const std::string& what, bool allow_zero);

/// Checks the option combination (positive dt, non-negative variance, known gain set, ...).
/// Throws UsageError.
void ValidateFlyOptions(const FlyOptions& options);

/// Writes the CSV: header `t,px,py,pz,vx,vy,vz,qw,qx,qy,qz,wx,wy,wz,F,Mx,My,Mz,dist`, one row per
/// step with the state at t and the action the policy commanded at t (before the plant's clamp),
/// and a last row with the final state and empty action cells. dist = ‖p − p*‖ (target p* = 0).
void RunFly(const FlyOptions& options, std::ostream& out);

}  // namespace gps::fly
