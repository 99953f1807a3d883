#pragma once

// The store's one schema module: the file's identity and version checks, the DDL and its upgrades
// (schema.sql.h), and the two ways to open a connection — the writer's (create, upgrade, WAL,
// synchronous=FULL) and the reader's (read-only; immutable or from a private copy where the file
// system takes no `-shm`). docs/store-schema.md describes the tables.

#include <sqlite3.h>

#include <string>

#include "gps/store/types.h"

namespace gps::store::internal {

/// One SQLite connection. Closing is deferred until its prepared statements are finalized
/// (sqlite3_close_v2), so statements may be destroyed after it.
struct Connection {
  sqlite3* db = nullptr;
  std::string path;  ///< the store as the caller named it (for messages)
  std::string
      snapshot_dir;        ///< ReadMode::kSnapshot: the private copy's directory, removed on close
  int schema_version = 0;  ///< the file's version after opening
  Connection() = default;
  Connection(const Connection&) = delete;
  Connection& operator=(const Connection&) = delete;
  ~Connection();

  Status SqliteError(const std::string& what) const;
  /// Runs SQL that returns no rows.
  Status Exec(const char* sql);
};

/// Opens (creating or upgrading) for the writer.
Status OpenForWriting(const std::string& path, const StoreOptions& options, Connection* conn);
/// Opens read-only; `mode` says how (ReadMode).
Status OpenForReading(const std::string& path, const ReaderOptions& options, Connection* conn,
                      ReadMode* mode);

}  // namespace gps::store::internal
