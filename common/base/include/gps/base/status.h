#pragma once

// The outcome of an operation that can fail in an expected way (LevelDB / absl style): a code and a
// one-line message. Expected failures (a stale attempt, a foreign file, a sweep file that does not
// load, a coordinator that does not answer) are values the caller inspects, never exceptions.
// Used by the results store, the farm clients, the sweep loader's non-throwing entry points and the
// subcommands; programmer errors stay GPS_DEMAND (gps/base/check.h). Only app/ turns a Status into
// a process exit status (gps/app/exit_status.h).

#include <string>
#include <utility>

namespace gps {

/// `ok()`, or a code with a human-readable message.
class Status {
 public:
  enum class Code {
    kOk,
    kInvalidArgument,  ///< the caller passed something malformed (bad job id, NaN where none allowed)
    kNotFound,         ///< no such sweep, job or attempt
    kFenced,           ///< the attempt named is not the job's current attempt (a superseded writer)
    kWrongState,  ///< the job is not in a state that allows the operation (e.g. grant a done job)
    kConflict,    ///< the submission contradicts what is stored (changed experiment configuration)
    kNotAStore,   ///< the file is not a gpsfarm results store (foreign or corrupt); left untouched
    kSchemaMismatch,  ///< the store's schema version is not the one this build understands
    kIoError,         ///< SQLite reported an error (disk full, I/O, locked beyond busy_timeout), or
                      ///< a file could not be read or written
    kUnavailable,     ///< a peer (the coordinator) did not answer, or refused the connection
    kVersionMismatch,  ///< the peer speaks another protocol version
    kNumerical,        ///< a numerical failure (NaN, no positive-definite solution of a search)
    kIncomplete,       ///< the work ended, but not all of it succeeded (a run with failed jobs)
    kInterrupted,      ///< stopped by SIGINT or SIGTERM before the work ended (it can be continued)
  };

  Status() = default;
  static Status Ok() { return Status(); }
  static Status Error(Code code, std::string message) { return Status(code, std::move(message)); }
  static Status InvalidArgument(std::string message) {
    return Status(Code::kInvalidArgument, std::move(message));
  }
  static Status NotFound(std::string message) {
    return Status(Code::kNotFound, std::move(message));
  }
  static Status IoError(std::string message) { return Status(Code::kIoError, std::move(message)); }
  static Status Unavailable(std::string message) {
    return Status(Code::kUnavailable, std::move(message));
  }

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

}  // namespace gps
