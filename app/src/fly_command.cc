// `gpsfarm fly`: the command line of gps::fly.

#include <CLI/CLI.hpp>

#include <cmath>
#include <cstdio>
#include <iostream>
#include <sstream>
#include <string>
#include <vector>

#include "gps/app/args.h"
#include "gps/app/commands.h"
#include "gps/app/exit_codes.h"
#include "gps/config/experiment.h"
#include "gps/config/sweep.h"
#include "gps/fly/fly.h"
#include "gps/mdgps/mdgps.h"

namespace gps::app {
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

// `px,py,pz[,vx,vy,vz[,qw,qx,qy,qz[,wx,wy,wz]]]` → state; omitted parts: zero velocity, identity
// attitude, zero rates. Throws UsageError for a wrong count, a non-number or a non-unit quaternion.
sim::State ParseInitialState(const std::string& text) {
  const std::vector<std::string> parts = SplitCommas(text);
  const auto n = parts.size();
  if (n != 3 && n != 6 && n != 10 && n != 13) {
    throw UsageError(
        "--x0: expected 3, 6, 10 or 13 comma-separated numbers "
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
      throw UsageError(
          std::string("--x0: the quaternion (elements 7-10) must be unit, its norm is ") + buffer);
    }
    q /= norm;
  }
  return x;
}

// All option values are taken as strings and converted by our own parsers (args.h).
// --steps, --dt, --substeps, --gains and --plant default to the configuration's plant.horizon_steps,
// plant.dt_s, plant.substeps, demonstrator.gains and plant.kind (the configuration: the defaults,
// or --sweep FILE --experiment NAME, then --set); given, they win.
struct FlyArgs {
  std::string x0 = "0,0,0", steps, dt, substeps, policy = "controller", gains, target_offset = "0",
              noise_var = "0", seed = "0", plant, sweep, experiment;
  std::vector<std::string> sets;
};

// The configuration fly flies: DefaultExperimentConfig, or one experiment of a sweep file, then
// the --set assignments. Throws UsageError naming the file, line and key of a bad setting.
config::ExperimentConfig FlyConfig(const FlyArgs& args) {
  config::ExperimentConfig config = config::DefaultExperimentConfig();
  if (args.sweep.empty() != args.experiment.empty()) {
    throw UsageError("--sweep and --experiment: give both or neither");
  }
  try {
    if (!args.sweep.empty()) {
      const config::Sweep sweep = config::LoadSweepFile(args.sweep);
      const config::SweepExperiment* experiment = sweep.FindExperiment(args.experiment);
      if (experiment == nullptr) {
        throw UsageError("--experiment: " + args.sweep + " has no experiment '" + args.experiment +
                         "'");
      }
      config = experiment->config;
    }
    config::ApplyOverrides(&config, args.sets);
  } catch (const config::SweepError& e) {
    std::string message = e.what();
    while (!message.empty() && message.back() == '\n') message.pop_back();
    throw UsageError(message);
  }
  return config;
}

}  // namespace

void AddFlyCommand(CLI::App& app, int* exit_code) {
  static FlyArgs args;
  args = FlyArgs{};
  CLI::App* fly = app.add_subcommand("fly", "Fly one trajectory and write it as CSV to stdout");
  fly->add_option("--x0", args.x0, "px,py,pz[,vx,vy,vz[,qw,qx,qy,qz[,wx,wy,wz]]]")
      ->capture_default_str();
  fly->add_option("--steps", args.steps, "Number of control steps (default: plant.horizon_steps)");
  fly->add_option("--dt", args.dt, "Control period [s] (default: plant.dt_s)");
  fly->add_option("--substeps", args.substeps, "RK4 steps per control period (plant.substeps)");
  fly->add_option("--policy", args.policy, "controller | hover | zero")->capture_default_str();
  fly->add_option("--gains", args.gains,
                  "Demonstrator gain set: smooth | thesis (demonstrator.gains)");
  fly->add_option("--target-offset", args.target_offset,
                  "Controller reference p_ref = D*(1,1,1) [m]")
      ->capture_default_str();
  fly->add_option("--noise-var", args.noise_var,
                  "Variance of Gaussian noise added to the commanded input (squiggly)")
      ->capture_default_str();
  fly->add_option("--seed", args.seed, "Seed of the noise stream")->capture_default_str();
  fly->add_option("--plant", args.plant, "simple | rotor (default: plant.kind)");
  fly->add_option("--sweep", args.sweep,
                  "Sweep file whose experiment (--experiment) gives the plant and demonstrator");
  fly->add_option("--experiment", args.experiment, "Experiment of --sweep");
  fly->add_option("--set", args.sets,
                  "key.path=value override (repeatable), as in sweep files: plant.*, "
                  "plant.rotor.*, demonstrator.*");
  fly->callback([exit_code] {
    using namespace gps::fly;
    const config::ExperimentConfig config = FlyConfig(args);
    const mdgps::RotorPlantSettings plant = mdgps::RotorPlantFromConfig(config);
    FlyOptions options;
    options.plant_params = plant.params;
    options.rotor_integration_step_s = plant.integration_step_s;
    options.reference_x_axis = mdgps::DemonstratorFromConfig(config).reference_x_axis;
    options.x0 = ParseInitialState(args.x0);
    options.steps = args.steps.empty()
                        ? config.plant().horizon_steps()
                        : static_cast<int>(ParseCount(args.steps, "--steps", /*allow_zero=*/true));
    options.dt_s = args.dt.empty() ? config.plant().dt_s() : ParseNumber(args.dt, "--dt");
    options.substeps = args.substeps.empty()
                           ? config.plant().substeps()
                           : static_cast<int>(ParseCount(args.substeps, "--substeps", false));
    if (args.policy == "controller")
      options.policy = FlyPolicy::kController;
    else if (args.policy == "hover")
      options.policy = FlyPolicy::kHover;
    else if (args.policy == "zero")
      options.policy = FlyPolicy::kZero;
    else
      throw UsageError("--policy: expected controller, hover or zero, got '" + args.policy + "'");
    if (args.gains.empty()) {
      options.gains =
          config.demonstrator().gains() == config::DemonstratorConfig::THESIS ? "thesis" : "smooth";
    } else {
      options.gains = args.gains;
    }
    options.target_offset_m = ParseNumber(args.target_offset, "--target-offset");
    options.noise_variance = ParseNumber(args.noise_var, "--noise-var");
    options.seed = static_cast<std::uint64_t>(ParseCount(args.seed, "--seed", true));
    if (args.plant.empty())
      options.plant = config.plant().kind() == config::PlantConfig::ROTOR ? PlantKind::kRotor
                                                                          : PlantKind::kSimple;
    else if (args.plant == "simple")
      options.plant = PlantKind::kSimple;
    else if (args.plant == "rotor")
      options.plant = PlantKind::kRotor;
    else
      throw UsageError("--plant: expected simple or rotor, got '" + args.plant + "'");
    ThrowIfUsageError(ValidateFlyOptions(options));
    // Buffer the whole CSV so that a failure part-way prints nothing on stdout.
    std::ostringstream csv;
    ThrowIfUsageError(RunFly(options, csv));
    std::cout << csv.str();
    *exit_code = kExitOk;
  });
}

}  // namespace gps::app
