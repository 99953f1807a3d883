#include "schema.h"

#include <stdlib.h>
#include <sys/stat.h>

#include <bit>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <system_error>
#include <utility>

#include "schema.sql.h"
#include "statement.h"

namespace gps::store {

const char* ToString(JobState state) {
  switch (state) {
    case JobState::kQueued: return "queued";
    case JobState::kRunning: return "running";
    case JobState::kDone: return "done";
    case JobState::kFailed: return "failed";
    case JobState::kCancelled: return "cancelled";
  }
  return "?";
}

const char* ToString(AttemptOutcome outcome) {
  switch (outcome) {
    case AttemptOutcome::kRunning: return "running";
    case AttemptOutcome::kCompleted: return "completed";
    case AttemptOutcome::kLost: return "lost";
    case AttemptOutcome::kFailed: return "failed";
    case AttemptOutcome::kHandedBack: return "handed_back";
    case AttemptOutcome::kCancelled: return "cancelled";
  }
  return "?";
}

const char* ToString(TrajectoryKind kind) {
  switch (kind) {
    case TrajectoryKind::kSample: return "sample";
    case TrajectoryKind::kPolicy: return "policy";
    case TrajectoryKind::kTest: return "test";
  }
  return "?";
}

std::string EncodeDistances(const std::vector<double>& distances_m) {
  std::string bytes(distances_m.size() * 8, '\0');
  for (size_t i = 0; i < distances_m.size(); ++i) {
    std::uint64_t bits = std::bit_cast<std::uint64_t>(distances_m[i]);
    for (int b = 0; b < 8; ++b) bytes[i * 8 + b] = static_cast<char>((bits >> (8 * b)) & 0xFF);
  }
  return bytes;
}

std::vector<double> DecodeDistances(const void* data, int bytes) {
  const auto* p = static_cast<const unsigned char*>(data);
  std::vector<double> out(static_cast<size_t>(bytes / 8));
  for (size_t i = 0; i < out.size(); ++i) {
    std::uint64_t bits = 0;
    for (int b = 0; b < 8; ++b) bits |= static_cast<std::uint64_t>(p[i * 8 + b]) << (8 * b);
    out[i] = std::bit_cast<double>(bits);
  }
  return out;
}

namespace internal {

Connection::~Connection() {
  if (db != nullptr) sqlite3_close_v2(db);
  if (!snapshot_dir.empty()) {
    std::error_code ignored;
    std::filesystem::remove_all(snapshot_dir, ignored);
  }
}

Status Connection::SqliteError(const std::string& what) const {
  return Status::Error(Code::kIoError, path + ": " + what + ": " + sqlite3_errmsg(db));
}

Status Connection::Exec(const char* sql) {
  char* err = nullptr;
  if (sqlite3_exec(db, sql, nullptr, nullptr, &err) != SQLITE_OK) {
    std::string message = err != nullptr ? err : sqlite3_errmsg(db);
    sqlite3_free(err);
    return Status::Error(Code::kIoError, path + ": " + sql + ": " + message);
  }
  return Status::Ok();
}

namespace {

// What the file is, read without writing anything: `fresh` (no schema, no application id), or a
// gpsfarm store of `version`. `rc` is SQLite's code when the file cannot be read at all.
struct Identity {
  bool fresh = false;
  int version = 0;
};

Status OpenRaw(const std::string& filename, int flags, int busy_timeout_ms, Connection* conn) {
  if (conn->db != nullptr) {
    sqlite3_close_v2(conn->db);
    conn->db = nullptr;
  }
  const int rc = sqlite3_open_v2(filename.c_str(), &conn->db, flags | SQLITE_OPEN_NOMUTEX, nullptr);
  if (rc != SQLITE_OK) {
    return Status::Error(
        Code::kIoError,
        conn->path + ": cannot open: " + (conn->db ? sqlite3_errmsg(conn->db) : "out of memory"));
  }
  sqlite3_extended_result_codes(conn->db, 1);
  sqlite3_busy_timeout(conn->db, busy_timeout_ms);
  return Status::Ok();
}

// Reads the application id and the number of schema objects; `*sqlite_rc` gets SQLite's code of a
// failure (SQLITE_CANTOPEN where the -shm cannot be created, SQLITE_NOTADB, ...).
Status Probe(Connection* conn, std::int64_t* application_id, std::int64_t* table_count,
             int* sqlite_rc) {
  *sqlite_rc = SQLITE_OK;
  for (const auto& [query, value] :
       {std::pair<const char*, std::int64_t*>{"PRAGMA application_id", application_id},
        {"SELECT count(*) FROM sqlite_schema", table_count}}) {
    Statement probe;
    int rc = probe.Prepare(conn->db, query);
    if (rc == SQLITE_OK) rc = probe.Step();
    if (rc != SQLITE_ROW) {
      *sqlite_rc = sqlite3_extended_errcode(conn->db);
      return Status::Error(
          Code::kNotAStore,
          conn->path + ": not a gpsfarm results store (SQLite: " + sqlite3_errmsg(conn->db) + ")");
    }
    *value = probe.Int(0);
  }
  return Status::Ok();
}

Status Identify(Connection* conn, std::int64_t application_id, std::int64_t table_count,
                Identity* id) {
  const std::string& path = conn->path;
  id->fresh = application_id == 0 && table_count == 0;
  if (id->fresh) return Status::Ok();
  if (application_id != kApplicationId) {
    char text[16];
    std::snprintf(text, sizeof text, "0x%08llx", static_cast<unsigned long long>(application_id));
    return Status::Error(Code::kNotAStore,
                         path +
                             ": not a gpsfarm results store (an SQLite database of another "
                             "application: application_id " +
                             text + ", " + std::to_string(table_count) +
                             " schema objects); refusing to touch it");
  }
  Statement version;
  if (version.Prepare(conn->db, "SELECT value FROM schema_info WHERE key = 'schema_version'") !=
          SQLITE_OK ||
      version.Step() != SQLITE_ROW) {
    return Status::Error(Code::kNotAStore, path +
                                               ": gpsfarm store without a readable schema "
                                               "version (damaged?): " +
                                               sqlite3_errmsg(conn->db));
  }
  const std::string text = version.Text(0);
  id->version = std::atoi(text.c_str());
  if (text != std::to_string(id->version) || id->version < 1 || id->version > kSchemaVersion) {
    return Status::Error(
        Code::kSchemaMismatch,
        path + ": store schema version " + text + " is not a version (1 to " +
            std::to_string(kSchemaVersion) + ") this gpsfarm understands" +
            (id->version > kSchemaVersion ? " (written by a newer gpsfarm; upgrade to read it)"
                                          : "") +
            "; the file was not modified");
  }
  return Status::Ok();
}

// Copies the store and the write-ahead log left beside it into a fresh private directory.
Status CopyToSnapshot(const std::string& path, const ReaderOptions& options, Connection* conn,
                      std::string* copy) {
  std::string base = options.snapshot_dir;
  if (base.empty()) {
    const char* tmp = std::getenv("TMPDIR");
    base = tmp != nullptr && *tmp != '\0' ? tmp : "/tmp";
  }
  std::string pattern = base + "/gpsfarm-store-XXXXXX";
  if (mkdtemp(pattern.data()) == nullptr) {
    return Status::Error(Code::kIoError, path +
                                             ": a write-ahead log is beside the store and the "
                                             "directory takes no -shm; cannot make a private copy "
                                             "in " +
                                             base);
  }
  conn->snapshot_dir = pattern;
  *copy = pattern + "/store.db";
  std::error_code error;
  for (const char* suffix : {"", "-wal"}) {
    std::filesystem::copy_file(path + suffix, *copy + suffix, error);
    if (error) {
      return Status::Error(Code::kIoError, path +
                                               ": copying the store and its write-ahead log to " +
                                               pattern + ": " + error.message());
    }
  }
  return Status::Ok();
}

// Widens the iterations table's constraints of a file upgraded from version 1 or 2
// (kLegacyIterationConstraints) in one transaction; nothing if they are version 3's already.
Status WidenLegacyIterationConstraints(Connection* conn) {
  std::string sql;
  {
    Statement table;
    if (table.Prepare(
            conn->db,
            "SELECT sql FROM sqlite_schema WHERE type = 'table' AND name = 'iterations'") !=
            SQLITE_OK ||
        table.Step() != SQLITE_ROW) {
      return conn->SqliteError("reading the iterations table's schema");
    }
    sql = table.Text(0);
  }
  std::string widened = sql;
  for (const ConstraintText& c : kLegacyIterationConstraints) {
    if (const std::size_t at = widened.find(c.legacy); at != std::string::npos)
      widened.replace(at, std::string(c.legacy).size(), c.current);
  }
  if (widened == sql) return Status::Ok();
  std::int64_t schema_version = 0;
  {
    Statement version;
    if (version.Prepare(conn->db, "PRAGMA schema_version") != SQLITE_OK ||
        version.Step() != SQLITE_ROW) {
      return conn->SqliteError("reading the schema version");
    }
    schema_version = version.Int(0);
  }
  Status s = conn->Exec("BEGIN IMMEDIATE; PRAGMA writable_schema = ON");
  if (s.ok()) {
    Statement update;
    if (update.Prepare(conn->db,
                       "UPDATE sqlite_schema SET sql = ? WHERE type = 'table' AND "
                       "name = 'iterations'") != SQLITE_OK) {
      s = conn->SqliteError("widening the iterations table's constraints");
    } else {
      update.Bind(1, widened);
      if (update.Step() != SQLITE_DONE)
        s = conn->SqliteError("widening the iterations table's constraints");
    }
  }
  // A new schema version makes every connection read the edited schema again.
  if (s.ok()) {
    s = conn->Exec(("PRAGMA schema_version = " + std::to_string(schema_version + 1) +
                    "; PRAGMA writable_schema = OFF; COMMIT")
                       .c_str());
  }
  if (!s.ok()) {
    conn->Exec("PRAGMA writable_schema = OFF; ROLLBACK");
    return Status::Error(Code::kSchemaMismatch,
                         conn->path +
                             ": widening the constraints of the iterations table of an "
                             "upgraded store failed (file unchanged): " +
                             s.message());
  }
  return Status::Ok();
}

}  // namespace

Status OpenForWriting(const std::string& path, const StoreOptions& options, Connection* conn) {
  conn->path = path;
  Status s =
      OpenRaw(path, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE, options.busy_timeout_ms, conn);
  if (!s.ok()) return s;
  // Identify the file by reading only: nothing is written until we know it is ours (or empty).
  std::int64_t application_id = 0, table_count = 0;
  int rc = SQLITE_OK;
  if (s = Probe(conn, &application_id, &table_count, &rc); !s.ok()) return s;
  Identity id;
  if (s = Identify(conn, application_id, table_count, &id); !s.ok()) return s;
  // Each upgrade only adds nullable columns: one transaction (all or nothing) per step.
  const std::pair<int, const char*> upgrades[] = {{1, kUpgradeV1ToV2Sql}, {2, kUpgradeV2ToV3Sql}};
  for (const auto& [from, sql] : upgrades) {
    if (id.fresh || id.version != from) continue;
    Status up = conn->Exec((std::string("BEGIN IMMEDIATE;") + sql + "COMMIT;").c_str());
    if (!up.ok()) {
      conn->Exec("ROLLBACK");
      return Status::Error(Code::kSchemaMismatch, path + ": upgrading store schema " +
                                                      std::to_string(from) + " to " +
                                                      std::to_string(from + 1) +
                                                      " failed (file unchanged): " + up.message());
    }
    id.version = from + 1;
  }
  if (!id.fresh) {
    if (s = WidenLegacyIterationConstraints(conn); !s.ok()) return s;
  }
  s = conn->Exec("PRAGMA journal_mode = WAL");
  if (s.ok()) s = conn->Exec("PRAGMA synchronous = FULL");
  if (s.ok()) s = conn->Exec("PRAGMA foreign_keys = ON");
  if (s.ok()) s = conn->Exec("PRAGMA cache_size = -16000");
  if (!s.ok()) return s;
  if (id.fresh) {
    const std::string create =
        std::string("BEGIN IMMEDIATE;") + kSchemaSql +
        "INSERT INTO schema_info VALUES('application', 'gpsfarm results store');"
        "INSERT INTO schema_info VALUES('schema_version', '" +
        std::to_string(kSchemaVersion) +
        "');PRAGMA application_id = " + std::to_string(kApplicationId) +
        ";PRAGMA user_version = " + std::to_string(kSchemaVersion) + ";COMMIT;";
    s = conn->Exec(create.c_str());
    if (!s.ok()) {
      conn->Exec("ROLLBACK");
      return s;
    }
  }
  conn->schema_version = kSchemaVersion;
  return Status::Ok();
}

Status OpenForReading(const std::string& path, const ReaderOptions& options, Connection* conn,
                      ReadMode* mode) {
  conn->path = path;
  if (struct stat info{}; ::stat(path.c_str(), &info) != 0) {
    return Status::Error(Code::kNotFound, path + ": no store at this path");
  }
  Status s = OpenRaw(path, SQLITE_OPEN_READONLY, options.busy_timeout_ms, conn);
  if (!s.ok()) return s;
  *mode = ReadMode::kShared;
  std::int64_t application_id = 0, table_count = 0;
  int rc = SQLITE_OK;
  s = Probe(conn, &application_id, &table_count, &rc);
  if (!s.ok() && ((rc & 0xff) == SQLITE_CANTOPEN || (rc & 0xff) == SQLITE_READONLY)) {
    // A WAL store where SQLite can create neither the -shm nor the -wal (a read-only file system,
    // a directory we may not write). Without a log beside it the file alone is the store: read it
    // immutable. With one (a writer that did not close cleanly), the committed transactions in the
    // log are part of the store: read a private copy of both, which SQLite recovers.
    struct stat wal {};
    const bool has_wal = ::stat((path + "-wal").c_str(), &wal) == 0 && wal.st_size > 0;
    std::string filename;
    if (has_wal) {
      if (s = CopyToSnapshot(path, options, conn, &filename); !s.ok()) return s;
      *mode = ReadMode::kSnapshot;
      s = OpenRaw(filename, SQLITE_OPEN_READONLY, options.busy_timeout_ms, conn);
    } else {
      // The URI form of the path: '?' and '#' in a file name would end it, '%' starts an escape.
      filename = "file:";
      for (char c : path) {
        if (c == '?' || c == '#' || c == '%') {
          char escaped[4];
          std::snprintf(escaped, sizeof escaped, "%%%02X", static_cast<unsigned char>(c));
          filename += escaped;
        } else {
          filename += c;
        }
      }
      filename += "?immutable=1";
      *mode = ReadMode::kImmutable;
      s = OpenRaw(filename, SQLITE_OPEN_READONLY | SQLITE_OPEN_URI, options.busy_timeout_ms, conn);
    }
    if (s.ok()) s = Probe(conn, &application_id, &table_count, &rc);
  }
  if (!s.ok()) return s;
  Identity id;
  if (s = Identify(conn, application_id, table_count, &id); !s.ok()) return s;
  if (id.fresh) {
    return Status::Error(Code::kNotAStore, path +
                                               ": an empty file, not a gpsfarm results store "
                                               "(a read-only open creates nothing)");
  }
  if (id.version < kOldestReadableSchemaVersion) {
    return Status::Error(Code::kSchemaMismatch,
                         path + ": a version-" + std::to_string(id.version) +
                             " store; a read-only open does not upgrade it (opening it once with "
                             "the coordinator does)");
  }
  conn->schema_version = id.version;
  // Journal mode and durability are the writer's settings; a reader only refuses to write. It
  // maps the file (reads without a copy per page: the dashboard reads whole curves).
  s = conn->Exec("PRAGMA query_only = ON");
  if (s.ok()) s = conn->Exec("PRAGMA mmap_size = 1073741824");
  if (s.ok()) s = conn->Exec("PRAGMA cache_size = -16000");
  return s;
}

}  // namespace internal
}  // namespace gps::store
