#pragma once

// Internals shared by the store's reader and writer: one prepared statement, the parsing of the
// enums' database spelling, job-id normalisation.

#include <sqlite3.h>

#include <cmath>
#include <cstdint>
#include <limits>
#include <optional>
#include <string>
#include <string_view>

#include "gps/store/types.h"

namespace gps::store::internal {

using Code = Status::Code;

// One prepared statement, reset after every use so it can be reused (prepared once per connection).
class Statement {
 public:
  Statement() = default;
  Statement(const Statement&) = delete;
  Statement& operator=(const Statement&) = delete;
  ~Statement() { sqlite3_finalize(stmt_); }

  int Prepare(sqlite3* db, const char* sql) {
    return sqlite3_prepare_v3(db, sql, -1, SQLITE_PREPARE_PERSISTENT, &stmt_, nullptr);
  }
  // Binding is 1-based like SQLite's own parameters.
  void Bind(int i, std::int64_t v) { sqlite3_bind_int64(stmt_, i, v); }
  void Bind(int i, int v) { sqlite3_bind_int64(stmt_, i, v); }
  // NaN binds as NULL (SQLite would do the same implicitly; being explicit documents it).
  void Bind(int i, double v) {
    if (std::isnan(v)) {
      sqlite3_bind_null(stmt_, i);
    } else {
      sqlite3_bind_double(stmt_, i, v);
    }
  }
  void Bind(int i, const std::string& v) {
    sqlite3_bind_text(stmt_, i, v.data(), static_cast<int>(v.size()), SQLITE_TRANSIENT);
  }
  void Bind(int i, const char* v) { sqlite3_bind_text(stmt_, i, v, -1, SQLITE_STATIC); }
  void BindOptionalText(int i, const std::string& v) {
    if (v.empty()) {
      sqlite3_bind_null(stmt_, i);
    } else {
      Bind(i, v);
    }
  }
  void BindNull(int i) { sqlite3_bind_null(stmt_, i); }
  void BindOptional(int i, std::optional<int> v) {
    if (v) {
      Bind(i, *v);
    } else {
      BindNull(i);
    }
  }
  void BindBlob(int i, const std::string& bytes) {
    sqlite3_bind_blob(stmt_, i, bytes.data(), static_cast<int>(bytes.size()), SQLITE_TRANSIENT);
  }
  // SQLITE_ROW, SQLITE_DONE or an error code.
  int Step() { return sqlite3_step(stmt_); }
  void Reset() {
    sqlite3_reset(stmt_);
    sqlite3_clear_bindings(stmt_);
  }

  std::int64_t Int(int col) const { return sqlite3_column_int64(stmt_, col); }
  bool IsNull(int col) const { return sqlite3_column_type(stmt_, col) == SQLITE_NULL; }
  double Real(int col) const {
    return IsNull(col) ? std::numeric_limits<double>::quiet_NaN()
                       : sqlite3_column_double(stmt_, col);
  }
  std::optional<std::int64_t> OptInt(int col) const {
    if (IsNull(col)) return std::nullopt;
    return Int(col);
  }
  std::string Text(int col) const {
    const unsigned char* p = sqlite3_column_text(stmt_, col);
    if (p == nullptr) return {};
    return std::string(reinterpret_cast<const char*>(p),
                       static_cast<size_t>(sqlite3_column_bytes(stmt_, col)));
  }
  // The text without a copy; valid until the next Step or Reset.
  std::string_view TextView(int col) const {
    const unsigned char* p = sqlite3_column_text(stmt_, col);
    if (p == nullptr) return {};
    return {reinterpret_cast<const char*>(p),
            static_cast<size_t>(sqlite3_column_bytes(stmt_, col))};
  }
  const void* BlobData(int col) const { return sqlite3_column_blob(stmt_, col); }
  int BlobBytes(int col) const { return sqlite3_column_bytes(stmt_, col); }

 private:
  sqlite3_stmt* stmt_ = nullptr;
};

// Resets a statement on scope exit, so early returns never leave it mid-step.
class ScopedReset {
 public:
  explicit ScopedReset(Statement& s) : s_(s) {}
  ~ScopedReset() { s_.Reset(); }
  ScopedReset(const ScopedReset&) = delete;
  ScopedReset& operator=(const ScopedReset&) = delete;

 private:
  Statement& s_;
};

inline std::optional<JobState> ParseJobState(std::string_view text) {
  for (JobState s : {JobState::kQueued, JobState::kRunning, JobState::kDone, JobState::kFailed,
                     JobState::kCancelled}) {
    if (text == ToString(s)) return s;
  }
  return std::nullopt;
}

inline std::optional<AttemptOutcome> ParseOutcome(std::string_view text) {
  for (AttemptOutcome o :
       {AttemptOutcome::kRunning, AttemptOutcome::kCompleted, AttemptOutcome::kLost,
        AttemptOutcome::kFailed, AttemptOutcome::kHandedBack, AttemptOutcome::kCancelled}) {
    if (text == ToString(o)) return o;
  }
  return std::nullopt;
}

inline std::optional<TrajectoryKind> ParseKind(std::string_view text) {
  for (TrajectoryKind k :
       {TrajectoryKind::kSample, TrajectoryKind::kPolicy, TrajectoryKind::kTest}) {
    if (text == ToString(k)) return k;
  }
  return std::nullopt;
}

// Job ids are compared in lower case so that "AB12.." and "ab12.." are one job.
inline bool NormalizeJobHex(const std::string& in, std::string* out) {
  if (in.size() < 12 || in.size() > 128) return false;
  out->resize(in.size());
  for (size_t i = 0; i < in.size(); ++i) {
    char c = in[i];
    if (c >= 'A' && c <= 'F') c = static_cast<char>(c - 'A' + 'a');
    if (!((c >= '0' && c <= '9') || (c >= 'a' && c <= 'f'))) return false;
    (*out)[i] = c;
  }
  return true;
}

/// A job's row as the fences need it.
struct JobRow {
  std::int64_t rowid = 0;
  JobState state = JobState::kQueued;
  int current_attempt = 0;
  int attempts_used = 0;
  int max_attempts = 0;
};

}  // namespace gps::store::internal
