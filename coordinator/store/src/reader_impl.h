#pragma once

// The reader's state, shared with the writer (which reads through a reader over its own
// connection): the connection, the prepared queries, and the helpers both sides need.

#include <memory>
#include <string>
#include <vector>

#include "gps/store/reader.h"
#include "schema.h"
#include "statement.h"

namespace gps::store {

struct StoreReader::Impl {
  std::unique_ptr<internal::Connection> conn;
  ReadMode mode = ReadMode::kShared;

  internal::Statement find_job, active_jobs, job_details, job_details_by_hex, running_job_details,
      experiment_counts, job_config_text, read_iterations, read_costs, read_conditions, read_phases,
      read_distances, attempts, workers, activity, data_version;

  /// Prepares every query for the file's schema version (a version-2 file has no message column).
  Status PrepareAll();

  Status SqliteError(const std::string& what) const { return conn->SqliteError(what); }
  /// Looks a job up by its hex id; kNotFound if absent.
  Status LoadJob(const std::string& job_hex, internal::JobRow* row);
  /// Rows of the detail query (running jobs only if `running_only`); the job's rowid
  /// goes to `rowids` if given.
  Status Details(const std::string& sweep, const std::string& experiment,
                 const std::string& job_hex, std::vector<JobDetail>* out,
                 std::vector<std::int64_t>* rowids, std::vector<std::string>* paper_codes,
                 bool running_only = false);
  /// The iterations of one attempt (only `iteration` if > 0), by iteration.
  Status ReadAttempt(std::int64_t job_rowid, int attempt, int iteration, bool with_distances,
                     std::vector<StoredIteration>* out);
};

}  // namespace gps::store
