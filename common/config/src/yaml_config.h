#pragma once

// Internal: writes YAML nodes into protobuf messages through reflection, with diagnostics.
// Used by the sweep loader (sweep.cc) and the `--set` overrides (experiment.cc).

#include <yaml-cpp/yaml.h>

#include <map>
#include <set>
#include <string>
#include <string_view>
#include <vector>

#include <google/protobuf/descriptor.h>
#include <google/protobuf/message.h>

#include "gps/config/diagnostics.h"
#include "proto/experiment.pb.h"

namespace gps::config::internal {

/// Collects diagnostics, dropping exact duplicates (a bad `defaults:` entry shows once), up to
/// kMaxDiagnostics. A source name or key path that is not short printable text (it comes from the
/// input) is kept as an Excerpt; messages quote input through Excerpt where they are built.
class DiagnosticSink {
 public:
  void Add(const std::string& source, int line, int column, const std::string& key_path,
           const std::string& message);
  bool empty() const { return diagnostics_.empty(); }
  /// Diagnostics added so far, those beyond kMaxDiagnostics included (callers compare sizes to
  /// tell whether a step failed).
  std::size_t size() const { return diagnostics_.size() + dropped_; }
  /// kMaxDiagnostics were collected: loops over the input stop, so that garbage costs no more
  /// than a bounded number of messages.
  bool full() const { return diagnostics_.size() >= kMaxDiagnostics; }
  /// Throws SweepError with everything collected, if anything was.
  void ThrowIfAny() const;

 private:
  std::vector<Diagnostic> diagnostics_;
  std::set<std::string> seen_;
  std::size_t dropped_ = 0;
};

/// Maps a yaml-cpp mark (0-based) to a source position (1-based). `column_offset` shifts marks on
/// the first line (a `--set` value parsed on its own starts mid-string).
struct SourceMap {
  std::string source;
  int line = 1;                // the line of mark.line == 0
  int column_offset = 0;       // added to columns on mark.line == 0
  int shift_from_column = -1;  // on mark.line == 0, 0-based columns ≥ this get shift_by added
  int shift_by = 0;
  void Position(const YAML::Mark& mark, int* line_out, int* column_out) const;
};

/// Where a configuration leaf was last assigned.
struct Origin {
  std::string source;
  int line = 0;
  int column = 0;
  std::string key_path;  // the path as the user wrote it (yaml path)
  int order = 0;         // assignment counter: later assignments have larger values
};

/// Config path ("step.adaptation_factor") → where it was set.
using Origins = std::map<std::string, Origin>;

/// Levenshtein edit distance.
int EditDistance(std::string_view a, std::string_view b);

/// The candidate nearest to `word` if it is close enough to be a plausible typo, else "". No
/// suggestion for a word longer than kMaxSuggestedWord or among more than kMaxSuggestionCandidates
/// candidates: the search is quadratic in the word and linear in the candidates, and its input may
/// be hostile.
std::string NearestWord(std::string_view word, const std::vector<std::string>& candidates);
inline constexpr std::size_t kMaxSuggestedWord = 64;
inline constexpr std::size_t kMaxSuggestionCandidates = 500;

/// "unknown key 'x'; did you mean 'y'?" or "unknown key 'x'; valid: a, b, c" (the first 20
/// candidates, then how many there are); `word` is quoted as an Excerpt.
std::string UnknownKeyMessage(std::string_view what, std::string_view word,
                              const std::vector<std::string>& candidates);

/// Applies YAML onto a message, recording diagnostics and origins.
class ConfigWriter {
 public:
  ConfigWriter(const SourceMap* source_map, DiagnosticSink* sink, Origins* origins);

  /// Applies every entry of the YAML map `node` onto `message`. `yaml_prefix` is the user-visible
  /// path of `node` ("experiments.E2.set"), `config_prefix` its config path ("" at the root).
  void ApplyMap(const YAML::Node& node, google::protobuf::Message* message,
                const std::string& yaml_prefix, const std::string& config_prefix);

  /// Applies `value` at the dotted `key` (relative to `message`); `key_mark` is where the key text
  /// starts. Returns false if anything was wrong.
  bool ApplyKey(const std::string& key, const YAML::Mark& key_mark, const YAML::Node& value,
                google::protobuf::Message* message, const std::string& yaml_prefix,
                const std::string& config_prefix);

  /// Starts a new assignment block: duplicate keys are errors within one block only.
  void BeginBlock() { assigned_.clear(); }

  /// Skip, instead of refusing, a key the .proto lists as `reserved` (a removed setting that
  /// configured nothing). For text gpsfarm wrote itself (stored resolved configurations, which
  /// name every key of their day); a user's sweep file or --set gets an error naming the key.
  void SkipRemovedKeys() { skip_removed_keys_ = true; }

 private:
  bool ApplyField(const YAML::Node& value, const google::protobuf::FieldDescriptor* field,
                  google::protobuf::Message* message, const std::string& yaml_path,
                  const std::string& config_path, const YAML::Mark& fallback_mark);
  bool SetScalar(const YAML::Node& value, const google::protobuf::FieldDescriptor* field,
                 google::protobuf::Message* message, bool repeated, const std::string& yaml_path,
                 const YAML::Mark& fallback_mark);
  void Error(const YAML::Mark& mark, const std::string& key_path, const std::string& message);
  void Record(const std::string& config_path, const YAML::Mark& mark, const std::string& yaml_path);

  const SourceMap* source_map_;
  DiagnosticSink* sink_;
  Origins* origins_;
  bool skip_removed_keys_ = false;
  std::map<std::string, std::pair<int, int>>
      assigned_;  // config path → (line, column) in this block
  int next_order_ = 1;
};

/// Cross-field rules of a resolved ExperimentConfig. Each problem is reported at the origin of the
/// most recently assigned key involved (from `origins`), or at `fallback` when none was assigned.
void CheckConsistency(const ExperimentConfig& config, const Origins& origins,
                      const Origin& fallback, DiagnosticSink* sink);

/// Each cross-field problem: the config paths involved (the first is the main one) and a message.
std::vector<std::pair<std::vector<std::string>, std::string>> ConsistencyProblems(
    const ExperimentConfig& config);

/// Value text of a scalar field (element `index` for repeated fields, -1 for singular):
/// `exact` → %.17g doubles (canonical); otherwise the shortest exact form (resolved text).
std::string ScalarText(const google::protobuf::Message& message,
                       const google::protobuf::FieldDescriptor* field, int index, bool exact);

/// Value text of a whole field (a scalar, or "[a, b]" / "[a,b]" for repeated).
std::string FieldText(const google::protobuf::Message& message,
                      const google::protobuf::FieldDescriptor* field, bool exact);

}  // namespace gps::config::internal
