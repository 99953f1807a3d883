// gpsfarm: one binary, one subcommand per task. Parsing lives here; each subcommand's work lives in
// its library (worker/fly, common/config, ...), so the libraries stay testable without a process.
//
// Exit status: 0 success, 2 bad usage or invalid input (one line on stderr, nothing on stdout),
// 3 a numerical failure during training.

#include <CLI/CLI.hpp>

#include <iostream>
#include <sstream>
#include <string>
#include <vector>

#include "gps/base/version.h"
#include "gps/client/client.h"
#include "gps/client/curve.h"
#include "gps/config/sweep.h"
#include "gps/embedded/run.h"
#include "gps/farm_worker/worker.h"
#include "gps/fly/fly.h"
#include "gps/server/coordinator.h"
#include "gps/train/train.h"
#include "report_command.h"

namespace {

constexpr int kExitUsage = 2;

// All option values are taken as strings and converted by our own parsers, so that every bad value
// gives one precise line (CLI11's own conversion messages are multi-line).
struct FlyArgs {
  std::string x0 = "0,0,0", steps = "80", dt = "0.03", substeps = "1", policy = "controller",
              gains = "smooth", target_offset = "0", noise_var = "0", seed = "0", plant = "simple";
};

void AddFly(CLI::App& app, FlyArgs& args, int& exit_code) {
  CLI::App* fly = app.add_subcommand("fly", "Fly one trajectory and write it as CSV to stdout");
  fly->add_option("--x0", args.x0, "px,py,pz[,vx,vy,vz[,qw,qx,qy,qz[,wx,wy,wz]]]")
      ->capture_default_str();
  fly->add_option("--steps", args.steps, "Number of control steps")->capture_default_str();
  fly->add_option("--dt", args.dt, "Control period [s]")->capture_default_str();
  fly->add_option("--substeps", args.substeps, "RK4 steps per control period")
      ->capture_default_str();
  fly->add_option("--policy", args.policy, "controller | hover | zero")->capture_default_str();
  fly->add_option("--gains", args.gains, "Demonstrator gain set: smooth | thesis")
      ->capture_default_str();
  fly->add_option("--target-offset", args.target_offset,
                  "Controller reference p_ref = D*(1,1,1) [m]")
      ->capture_default_str();
  fly->add_option("--noise-var", args.noise_var,
                  "Variance of Gaussian noise added to the commanded input (squiggly)")
      ->capture_default_str();
  fly->add_option("--seed", args.seed, "Seed of the noise stream")->capture_default_str();
  fly->add_option("--plant", args.plant, "simple | rotor")->capture_default_str();
  fly->callback([&args, &exit_code] {
    using namespace gps::fly;
    FlyOptions options;
    options.x0 = ParseInitialState(args.x0);
    options.steps = static_cast<int>(ParseCount(args.steps, "--steps", /*allow_zero=*/true));
    options.dt_s = ParseNumber(args.dt, "--dt");
    options.substeps = static_cast<int>(ParseCount(args.substeps, "--substeps", false));
    if (args.policy == "controller") options.policy = FlyPolicy::kController;
    else if (args.policy == "hover") options.policy = FlyPolicy::kHover;
    else if (args.policy == "zero") options.policy = FlyPolicy::kZero;
    else throw UsageError("--policy: expected controller, hover or zero, got '" + args.policy + "'");
    options.gains = args.gains;
    options.target_offset_m = ParseNumber(args.target_offset, "--target-offset");
    options.noise_variance = ParseNumber(args.noise_var, "--noise-var");
    options.seed = static_cast<std::uint64_t>(ParseCount(args.seed, "--seed", true));
    if (args.plant == "simple") options.plant = PlantKind::kSimple;
    else if (args.plant == "rotor") options.plant = PlantKind::kRotor;
    else throw UsageError("--plant: expected simple or rotor, got '" + args.plant + "'");
    ValidateFlyOptions(options);
    // Buffer the whole CSV so that a failure part-way prints nothing on stdout.
    std::ostringstream csv;
    RunFly(options, csv);
    std::cout << csv.str();
    exit_code = 0;
  });
}

struct SweepArgs {
  std::string file, experiment;
  bool resolved = false;
};

void AddSweep(CLI::App& app, SweepArgs& args, int& exit_code) {
  CLI::App* sweep = app.add_subcommand("sweep", "Inspect sweep files");
  sweep->require_subcommand(1);
  CLI::App* show = sweep->add_subcommand("show", "List a sweep's jobs, or one experiment's configuration");
  show->add_option("file", args.file, "Sweep file (YAML)")->required();
  show->add_option("--experiment", args.experiment, "Only this experiment");
  show->add_flag("--resolved", args.resolved, "Print the experiment's full resolved configuration");
  show->callback([&args, &exit_code] {
    if (args.resolved && args.experiment.empty()) {
      throw gps::fly::UsageError("--resolved needs --experiment NAME");
    }
    exit_code = gps::config::RunSweepShow(args.file, args.experiment, args.resolved, std::cout,
                                          std::cerr);
  });
}

struct TrainArgs {
  std::string file, experiment, seed = "0", iterations = "0", jsonl;
  std::vector<std::string> sets;
  bool quiet = false;
};

void AddTrain(CLI::App& app, TrainArgs& args, int& exit_code) {
  CLI::App* train = app.add_subcommand("train", "Run one (experiment, seed) MD-GPS job in the foreground");
  train->add_option("file", args.file, "Sweep file (YAML)")->required();
  train->add_option("--experiment", args.experiment, "Experiment of the sweep")->required();
  train->add_option("--seed", args.seed, "Seed")->capture_default_str();
  train->add_option("--iterations", args.iterations, "Override the number of iterations (0: keep)")
      ->capture_default_str();
  train->add_option("--set", args.sets, "key.path=value override (repeatable), as in sweep files");
  train->add_option("--jsonl", args.jsonl, "Write one JSON object per iteration to this file");
  train->add_flag("--quiet", args.quiet, "No table on stdout");
  train->callback([&args, &exit_code] {
    gps::train::TrainOptions options;
    options.sweep_path = args.file;
    options.experiment = args.experiment;
    options.seed = static_cast<std::uint64_t>(gps::fly::ParseCount(args.seed, "--seed", true));
    options.iterations =
        static_cast<int>(gps::fly::ParseCount(args.iterations, "--iterations", true));
    options.sets = args.sets;
    options.jsonl_path = args.jsonl;
    options.quiet = args.quiet;
    exit_code = gps::train::RunTrain(options, std::cout, std::cerr);
  });
}

void AddReport(CLI::App& app, gps::app::ReportCommandOptions& options,
               std::vector<std::string>& levels, int& exit_code) {
  CLI::App* report = app.add_subcommand("report", "Write CSV, figures and index.html from a store");
  report->add_option("--db", options.db_path, "Results store (SQLite)")->required();
  report->add_option("--sweep", options.sweep, "Only this sweep (default: every sweep in the store)");
  report->add_option("--out", options.out_dir, "Output directory")->required();
  report->add_flag("--bootstrap", options.bootstrap,
                   "Also the median over seeds with a bootstrap confidence interval");
  report->add_option("--level", levels, "Mark the first iteration reaching this cost (repeatable)");
  report->add_option("--level-of", options.level_experiments,
                     "Use this experiment's final median cost as a level (repeatable)");
  report->add_flag("--policy-figures", options.policy_figures, "Also draw the global policy's cost");
  report->add_option("--at", options.snapshot_iterations,
                     "Iteration of snapshot.csv and tables.md (repeatable; default first, middle, "
                     "last)")
      ->check(CLI::PositiveNumber);
  report->add_flag("--no-figures{false}", options.figures, "CSV and index.html only (no gnuplot)");
  report->callback([&options, &levels, &exit_code] {
    for (const auto& level : levels) options.levels.push_back(gps::fly::ParseNumber(level, "--level"));
    exit_code = gps::app::RunReportCommand(options, std::cerr);
  });
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"gpsfarm: MD-GPS with demonstrations for quadcopter control, run as sweeps"};
  app.require_subcommand(1);
  app.set_version_flag("--version", std::string("gpsfarm ") + gps::SoftwareVersion());
  int exit_code = 0;
  FlyArgs fly_args;
  SweepArgs sweep_args;
  AddFly(app, fly_args, exit_code);
  AddSweep(app, sweep_args, exit_code);
  TrainArgs train_args;
  AddTrain(app, train_args, exit_code);
  gps::app::ReportCommandOptions report_options;
  std::vector<std::string> report_levels;
  AddReport(app, report_options, report_levels, exit_code);
  gps::server::AddCoordinatorCommand(app, &exit_code);
  gps::farm_worker::AddWorkerCommand(app, &exit_code);
  gps::client::AddClientCommands(app, &exit_code);
  gps::client::AddKeysCommand(app, &exit_code);
  gps::embedded::AddRunCommand(app, &exit_code);

  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForVersion& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    std::cerr << "gpsfarm: " << e.what() << "\n";
    return kExitUsage;
  } catch (const gps::fly::UsageError& e) {
    std::cerr << "gpsfarm: " << e.what() << "\n";
    return kExitUsage;
  } catch (const std::invalid_argument& e) {
    std::cerr << "gpsfarm: " << e.what() << "\n";
    return kExitUsage;
  }
  return exit_code;
}
