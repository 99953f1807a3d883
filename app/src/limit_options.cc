// The command-line options of SweepLimits, shared by every command that reads sweep files
// (`sweep show`, `train`, `submit`, `run`) and by the coordinator, which reads submitted ones.

#include <CLI/CLI.hpp>

#include "gps/app/args.h"
#include "gps/config/sweep.h"

namespace gps::app {

void AddSweepLimitOptions(CLI::App* command, config::SweepLimits* limits) {
  CLI::Option_group* group = command->add_option_group(
      "Limits",
      "Bounds on inputs, checked before the work they imply (docs/farm-guide.md, Limits)");
  group->add_option("--max-sweep-bytes", limits->file_bytes, "Size of a sweep file [bytes]")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  group->add_option("--max-yaml-depth", limits->yaml_depth, "Nesting of maps and lists")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  group
      ->add_option("--max-yaml-nodes", limits->yaml_nodes,
                   "YAML nodes of a sweep file, an alias counted once per use")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  group
      ->add_option("--max-experiments", limits->experiments,
                   "Experiments of one sweep, grids expanded")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  group->add_option("--max-grid-points", limits->grid_points, "Points of one grid (the product)")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  group->add_option("--max-jobs", limits->jobs, "Jobs of one sweep (experiments x seeds)")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
}

}  // namespace gps::app
