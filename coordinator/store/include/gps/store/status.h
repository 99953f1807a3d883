#pragma once

// Outcome of a store operation (LevelDB-style): expected failures (a stale attempt, a foreign file, a
// job in the wrong state) are values the coordinator inspects, never exceptions.

#include <string>
#include <utility>

namespace gps::store {

/// Result of a `ResultsStore` operation: `ok()` or a code with a human-readable message.
class Status {
 public:
  enum class Code {
    kOk,
    kInvalidArgument,  ///< the caller passed something malformed (bad job id, NaN where none allowed)
    kNotFound,         ///< no such sweep, job or attempt
    kFenced,           ///< the attempt named is not the job's current attempt (a superseded writer)
    kWrongState,       ///< the job is not in a state that allows the operation (e.g. grant a done job)
    kConflict,         ///< the submission contradicts what is stored (changed experiment configuration)
    kNotAStore,        ///< the file is not a gpsfarm results store (foreign or corrupt); left untouched
    kSchemaMismatch,   ///< the store's schema version is not the one this build understands
    kIoError,          ///< SQLite reported an error (disk full, I/O, locked beyond busy_timeout)
  };

  Status() = default;
  static Status Ok() { return Status(); }
  static Status Error(Code code, std::string message) { return Status(code, std::move(message)); }

  bool ok() const { return code_ == Code::kOk; }
  Code code() const { return code_; }
  const std::string& message() const { return message_; }
  /// "OK" or "<code name>: <message>".
  std::string ToString() const;

 private:
  Status(Code code, std::string message) : code_(code), message_(std::move(message)) {}

  Code code_ = Code::kOk;
  std::string message_;
};

/// Name of a code ("fenced", "not a store", ...).
const char* CodeName(Status::Code code);

}  // namespace gps::store
