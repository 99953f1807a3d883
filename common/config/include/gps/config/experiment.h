#pragma once

// The experiment configuration (proto/experiment.proto): defaults, canonical text, job identity,
// command-line overrides. Every ExperimentConfig this library returns is *resolved*: every field is
// set, to the value the user gave or to the default the .proto file states.

#include <cstdint>
#include <string>
#include <vector>

#include "gps/base/status.h"
#include "proto/experiment.pb.h"

namespace gps::config {

/// Format-version tag hashed into every job id; bump it when CanonicalText's format changes.
inline constexpr const char* kJobIdFormatVersion = "gpsfarm-job-v1";

/// The configuration with every field set to its .proto default (`[default = ...]` or
/// `(default_text)`). The project's defaults: thesis table 4 and appendix C
/// where the thesis gives a value (docs/experiments.md "Defaults"), docs/algorithm.md otherwise.
const ExperimentConfig& DefaultExperimentConfig();

/// `config` with every unset field filled in from the defaults (a set repeated field is kept whole).
ExperimentConfig Resolved(const ExperimentConfig& config);

/// Whether the 1-based `iteration` lies in `window`: first = 0 means never; last = 0 means through
/// the final iteration; otherwise first ≤ iteration ≤ last.
bool InWindow(const IterationWindow& window, int iteration);

/// Every field of Resolved(config), one `dotted.path=value` line each, in .proto declaration order:
/// doubles as %.17g, enums by lower-case name, bools true/false, repeated as [a,b]. Exact: equal
/// text ⇔ equal configuration. Adding a field to the .proto changes the text of every config.
/// One exception keeps the ids of the sweeps from before the imitation baselines: an experiment
/// with `algorithm: mdgps` leaves out `algorithm`, `bc.*` and `dagger.*`, which MD-GPS never reads
/// (two MD-GPS configurations that differ only there are the same job).
std::string CanonicalText(const ExperimentConfig& config);

/// BLAKE2b-128 (gps::Blake2b128Hex, gps/base/hash.h) of kJobIdFormatVersion, CanonicalText(config)
/// and the seed, as 32 lower-case hex digits. Equal ids ⇔ equal (resolved configuration, seed).
std::string JobId(const ExperimentConfig& config, std::uint64_t seed);
/// JobId for the CanonicalText of a configuration, so that the seeds of one experiment share
/// one text (writing it is most of the cost of a job id).
std::string JobIdOfCanonicalText(const std::string& canonical_text, std::uint64_t seed);

/// The full resolved configuration as YAML, nested like the .proto, one key per line with its
/// `(help)` text as a comment; doubles in the shortest form that reads back exactly. Valid as the
/// `defaults:`/`set:` block of a sweep file and reproduces `config` when read back.
std::string ResolvedConfigText(const ExperimentConfig& config);

/// The name of a compute level as sweep files write it ("baseline", "x86_64_v3", "x86_64_v4"):
/// what a worker advertises (farm.proto Hello.compute_levels) and the store keeps per attempt.
std::string ComputeLevelText(ComputeConfig::Level level);
/// Every compute level this build's configuration knows, in order.
std::vector<ComputeConfig::Level> AllComputeLevels();

/// Environment rollouts one run of `config` flies before its first iteration, per kind, summed over
/// the M training conditions: the sample-efficiency figure counts these too. Zero for the
/// imitation baselines (`algorithm: bc | dagger`), whose rollouts all fall in iterations.
struct RolloutsBeforeIteration1 {
  std::int64_t demonstration = 0;  ///< nominal demonstration + regression rollouts (paper III.C)
  std::int64_t dynamics = 0;       ///< dynamics pre-training (paper III.D, thesis C.4)
  std::int64_t policy = 0;         ///< global-policy pre-training (thesis C.5)
  std::int64_t total() const { return demonstration + dynamics + policy; }
};
RolloutsBeforeIteration1 CountRolloutsBeforeIteration1(const ExperimentConfig& config);

/// Range, count and cross-field checks (windows in order, min ≤ max pairs, demonstration kinds that
/// need a value) of a resolved configuration. Returns "key.path: message" strings; empty = valid.
std::vector<std::string> CheckConfig(const ExperimentConfig& config);

/// Applies one `key.path=value` assignment (`train --set`): the key is a dotted path of the .proto
/// field names, the value a YAML scalar or flow list (`policy.network.hidden_sizes=[64, 64]`,
/// `step.rule=classic`). The same validation as a sweep file; then the cross-field checks on the
/// result. @throws SweepError with diagnostics "<source>:1:<column>: key.path: message"; `*config`
/// is unchanged on error.
void ApplyOverride(ExperimentConfig* config, const std::string& assignment,
                   const std::string& source = "--set");

/// Reads ResolvedConfigText (or any such YAML map of configuration keys) back, with the checks of
/// a sweep file's `defaults:` block; unset keys keep their defaults. An invalid text gives
/// kInvalidArgument with "<source_name>:line:column: key.path: message" diagnostics.
Status ParseResolvedConfigText(const std::string& text, const std::string& source_name,
                               ExperimentConfig* out);

/// Applies several assignments in order, collecting the errors of all before throwing.
void ApplyOverrides(ExperimentConfig* config, const std::vector<std::string>& assignments,
                    const std::string& source = "--set");

}  // namespace gps::config
