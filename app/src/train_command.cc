// `gpsfarm train`: the command line of gps::train.

#include <CLI/CLI.hpp>

#include <cstdint>
#include <iostream>
#include <string>
#include <vector>

#include "gps/app/args.h"
#include "gps/app/commands.h"
#include "gps/app/exit_status.h"
#include "gps/train/train.h"

namespace gps::app {

void AddTrainCommand(CLI::App& app, int* exit_code) {
  struct TrainArgs {
    std::string file, experiment, seed = "0", iterations = "0", jsonl;
    std::vector<std::string> sets;
    bool quiet = false;
    config::SweepLimits limits;
  };
  static TrainArgs args;
  args = TrainArgs{};
  CLI::App* train =
      app.add_subcommand("train", "Run one (experiment, seed) MD-GPS job in the foreground");
  train->add_option("file", args.file, "Sweep file (YAML)")->required();
  train->add_option("--experiment", args.experiment, "Experiment of the sweep")->required();
  train->add_option("--seed", args.seed, "Seed")->capture_default_str();
  train->add_option("--iterations", args.iterations, "Override the number of iterations (0: keep)")
      ->capture_default_str();
  train->add_option("--set", args.sets, "key.path=value override (repeatable), as in sweep files");
  train->add_option("--jsonl", args.jsonl, "Write one JSON object per iteration to this file");
  train->add_flag("--quiet", args.quiet, "No table on stdout");
  AddSweepLimitOptions(train, &args.limits);
  train->callback([exit_code] {
    train::TrainOptions options;
    options.sweep_path = args.file;
    options.experiment = args.experiment;
    options.seed = static_cast<std::uint64_t>(ParseCount(args.seed, "--seed", true));
    options.iterations = static_cast<int>(ParseCount(args.iterations, "--iterations", true));
    options.sets = args.sets;
    options.jsonl_path = args.jsonl;
    options.quiet = args.quiet;
    options.limits = args.limits;
    const Status status = train::RunTrain(options, std::cout);
    if (!status.ok()) {
      std::cerr << status.message();
      if (status.message().empty() || status.message().back() != '\n') std::cerr << '\n';
    }
    *exit_code = ExitStatus(status);
  });
}

}  // namespace gps::app
