#pragma once

// Errors in user-written configuration (sweep files, `--set` overrides), each pinned to the place
// in its source where it was found. Loading collects every error (up to kMaxDiagnostics) before it
// throws.

#include <cstddef>
#include <stdexcept>
#include <string>
#include <vector>

namespace gps::config {

/// At most this many diagnostics are collected: a file of garbage can hold a problem per byte, and
/// a screenful says what is wrong as well as a million lines.
inline constexpr std::size_t kMaxDiagnostics = 100;

/// One problem in a configuration source.
struct Diagnostic {
  std::string source;  ///< file path, or "--set" for a command-line override
  int line = 0;        ///< 1-based; 0 when the problem has no position (unreadable file)
  int column = 0;      ///< 1-based
  std::string
      key_path;  ///< dotted path of the offending key, e.g. "experiments.E2.set.step.rule"; may be empty
  std::string message;

  /// "source:line:column: key.path: message" (the key path part is left out when empty).
  std::string ToString() const;
};

/// Thrown by the loaders when a source has one or more errors. what() is every diagnostic's
/// ToString(), one per line, sorted by position; `truncated` adds a last line saying that loading
/// stopped at kMaxDiagnostics.
class SweepError : public std::runtime_error {
 public:
  explicit SweepError(std::vector<Diagnostic> diagnostics, bool truncated = false);
  const std::vector<Diagnostic>& diagnostics() const { return diagnostics_; }

 private:
  std::vector<Diagnostic> diagnostics_;
};

}  // namespace gps::config
