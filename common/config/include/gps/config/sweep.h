#pragma once

// Sweep files: a named set of experiments × seeds, and the figure groups drawn from them.
// Format (docs in sweeps/README.md):
//
//   name: thesis                  # [A-Za-z0-9_.-]+
//   seeds: 5                      # a count N (seeds 0..N-1) or a list [0, 3, 7]
//   defaults: {...}               # partial configuration applied to every experiment
//   overrides: {...}              # optional: applied after every experiment's set and grid
//   experiments:                  # ordered as written
//     RQ7:                        # name: [A-Za-z0-9_.-]+
//       paper: E2                 # optional paper code(s): E<number>, or a list [E1, E8]
//       label: "..."              # optional one-line label, description: optional text
//       set: {...}                # partial configuration on top of defaults
//       grid:                     # optional: one experiment per point of the product
//         step.adaptation_factor: [1.15, 1.5]
//   figures:
//     fig2: {title: "...", kind: cost, experiments: [RQ-CTRL, RQ2-A], iterations: [1, 16, 50]}
//
// Configuration keys mirror proto/experiment.proto as nested maps; a key may also be a dotted path
// (`step.adaptation_factor: 1.5`). A grid experiment `X` expands to experiments named
// `X@key=value` (several keys: `X@k1=v1,k2=v2`, the last key varying fastest; values as
// ResolvedConfigText writes them); a figure may list `X` for all its points.

#include <cstdint>
#include <iosfwd>
#include <string>
#include <vector>

#include "gps/base/status.h"
#include "gps/config/diagnostics.h"
#include "gps/config/experiment.h"

namespace gps::config {

/// Bounds on a sweep file, each checked before the work or memory it implies is spent: the file
/// is measured before it is read, its YAML tree before it is walked, a grid's points and the
/// sweep's jobs are counted before anything is expanded. Every command that reads sweep files and
/// the coordinator (which reads submitted ones) take them as options (gps::app::AddSweepLimitOptions); the
/// defaults are generous for real studies (the thesis sweep is 10 kB, 19 experiments, 95 jobs).
/// The largest file costs its reader about 0.6 s and 80 MB to parse (yaml-cpp keeps ~300 bytes per
/// byte of a list of numbers); 10,000 experiments about 3 s and 50 MB to expand and identify.
/// docs/farm-guide.md "Limits" lists them with every other limit of the farm.
struct SweepLimits {
  std::int64_t file_bytes = 256 << 10;  ///< --max-sweep-bytes: size of the file
  int yaml_depth = 32;                  ///< --max-yaml-depth: nesting of maps and lists
  std::int64_t yaml_nodes = 1'000'000;  ///< --max-yaml-nodes: nodes, an alias counted per use
  std::int64_t experiments = 10'000;    ///< --max-experiments: after grids are expanded
  std::int64_t grid_points = 10'000;    ///< --max-grid-points: points of one grid (the product)
  std::int64_t jobs = 100'000;          ///< --max-jobs: expanded experiments × seeds
  /// No bound (for texts a coordinator already accepted, e.g. the report's stored sweeps).
  static SweepLimits Unbounded();
};

/// One experiment of a sweep (a grid expands into several).
struct SweepExperiment {
  std::string name;                      ///< unique in the sweep; `base@k=v` for grid points
  std::string base_name;                 ///< the name in the file (== name without a grid)
  std::vector<std::string> paper_codes;  ///< e.g. {"E1", "E8"}; empty when the thesis has none
  std::string label;
  std::string description;
  /// Grid coordinates of this point as (dotted key, value text); empty without a grid.
  std::vector<std::pair<std::string, std::string>> grid_point;
  ExperimentConfig config;  ///< resolved: defaults, then `set`, then the grid point
};

enum class FigureKind {
  kCost,      ///< cost against iteration
  kDistance,  ///< target distance against time at chosen iterations
  kUnstable,  ///< percentage of unstable sampled trajectories per iteration
};

/// "cost" | "distance" | "unstable".
const char* FigureKindName(FigureKind kind);

/// A named figure group.
struct SweepFigure {
  std::string name;
  std::string title;
  std::vector<FigureKind> kinds;         ///< default: all three
  std::vector<std::string> experiments;  ///< expanded experiment names, in the order listed
  /// 1-based iterations of the distance plots; default {1, (K+1)/2, K}, K = the fewest iterations
  /// of the figure's experiments.
  std::vector<int> iterations;
};

/// One (experiment, seed) run.
struct Job {
  int experiment_index = 0;  ///< into Sweep::experiments
  std::string experiment;
  std::uint64_t seed = 0;
  std::string job_id;  ///< JobId(config, seed), 32 hex digits
};

struct Sweep {
  std::string name;
  std::string description;  ///< the file's top-level `description`, may be empty
  std::vector<std::uint64_t> seeds;
  std::vector<SweepExperiment> experiments;  ///< as ordered in the file
  std::vector<SweepFigure> figures;          ///< as ordered in the file
  std::string source_path;
  std::string source_text;  ///< the file's bytes, to store next to results

  /// experiments × seeds, experiment-major, in file order.
  std::vector<Job> Jobs() const;
  /// The experiment called `name`, or nullptr.
  const SweepExperiment* FindExperiment(const std::string& name) const;
};

/// Reads and validates a sweep file. Strict: unknown keys (with a nearest-key suggestion), wrong
/// types, out-of-range values, inconsistent windows, bad seeds, unknown figure experiments,
/// experiments with identical resolved configurations and YAML syntax errors are all reported.
/// Text that is not UTF-8 is refused first ("FILE: not UTF-8 at byte N (line L): ..."), and an
/// input beyond `limits` before the work it implies. Messages quote the input only as short,
/// escaped excerpts (gps::Excerpt).
/// @throws SweepError with every problem found (at most kMaxDiagnostics are kept).
Sweep LoadSweepFile(const std::string& path, const SweepLimits& limits = {});

/// LoadSweepFile on text already in memory; `source_name` appears in the diagnostics.
Sweep LoadSweepText(const std::string& text, const std::string& source_name,
                    const SweepLimits& limits = {});

/// A sweep derived from a file on the command line (`gpsfarm run/submit --name N --set k=v`).
struct SweepDerivation {
  std::string name;                    ///< new sweep name; empty keeps the file's
  std::vector<std::string> overrides;  ///< "key.path=value", applied to every experiment last
  bool empty() const { return name.empty() && overrides.empty(); }
};

/// The text of `derivation` applied to a sweep file's `text`: the file byte for byte (comments
/// kept) with its top-level `name:` line replaced and an `overrides:` block appended, so the
/// derived sweep is itself a complete sweep file that the store keeps verbatim. Each override is
/// validated as `train --set` does ("--set:1:<column>: key.path: message"). @throws SweepError
/// for a bad override, a bad name, a file that already has `overrides`, or a derived text that
/// does not load.
std::string DeriveSweepText(const std::string& text, const std::string& source_name,
                            const SweepDerivation& derivation, const SweepLimits& limits = {});

/// LoadSweepFile, then DeriveSweepText when `derivation` is not empty.
Sweep LoadSweepFile(const std::string& path, const SweepDerivation& derivation,
                    const SweepLimits& limits = {});

/// LoadSweepFile(path, derivation) for the commands: ok, or kInvalidArgument whose message is the
/// SweepError's text (every diagnostic, one per line).
Status LoadSweep(const std::string& path, const SweepDerivation& derivation, Sweep* out,
                 const SweepLimits& limits = {});

/// The experiments of `sweep` called `name`, or whose base name (a grid's name in the file) is
/// `name`; every experiment for an empty `name`. kNotFound when none matches, with an "unknown
/// experiment 'X'" message that suggests the nearest name.
Status SelectExperiments(const Sweep& sweep, const std::string& name,
                         std::vector<const SweepExperiment*>* out);

}  // namespace gps::config
