#pragma once

// The results store read-only: what the report, the dashboard, `gpsfarm run`'s summary and status
// queries use. It can only be opened read-only (SQLITE_OPEN_READONLY, `PRAGMA query_only`); it
// creates, upgrades and writes nothing, so it reads a store beside a running coordinator (WAL lets
// a reader read while the writer writes), and an archived store on a read-only file system
// (docs/store-schema.md, "Reading a store").
//
// Errors are values: every operation returns a `Status`; nothing throws. Not thread-safe: one
// thread per reader.

#include <cstdint>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "gps/store/types.h"

namespace gps::store {

class StoreWriter;

class StoreReader {
 public:
  /// Opens an existing store read-only. A file that is not SQLite, an SQLite file of another
  /// application (kNotAStore), a store of a version this build does not read (kSchemaMismatch) or a
  /// path without a file (kNotFound) is refused. Where SQLite cannot create the `-wal`/`-shm` files
  /// it needs (a read-only file system), the file is read `immutable` — or, when a write-ahead log
  /// was left beside it (a coordinator that did not close), from a private copy of both, so that
  /// committed iterations in the log are not lost (mode()).
  static Status Open(const std::string& path, const ReaderOptions& options,
                     std::unique_ptr<StoreReader>* reader);
  static Status Open(const std::string& path, std::unique_ptr<StoreReader>* reader) {
    return Open(path, ReaderOptions(), reader);
  }

  ~StoreReader();
  StoreReader(const StoreReader&) = delete;
  StoreReader& operator=(const StoreReader&) = delete;

  /// How the file was opened.
  ReadMode mode() const;
  /// The file's schema version (2 for a store the landed schema-2 gpsfarm wrote and no coordinator
  /// of this version has opened since).
  int schema_version() const;

  /// Queued and running jobs in queue order (the scheduler's restart input).
  Status ActiveJobs(std::vector<ActiveJob>* jobs);
  /// Counts per experiment of `sweep` (all sweeps if empty), in sweep then file order; the detail
  /// of its running jobs goes to `running` if given (in the order of JobDetails). Reads the
  /// iterations of running jobs only, so that it stays fast for a long sweep.
  Status ExperimentStatuses(const std::string& sweep, std::vector<ExperimentStatus>* out,
                            std::vector<JobDetail>* running = nullptr);
  /// Per-seed detail of `sweep` (all if empty), optionally one experiment.
  Status JobDetails(const std::string& sweep, const std::string& experiment,
                    std::vector<JobDetail>* out);
  /// One job's detail.
  Status FindJob(const std::string& job_id, JobDetail* out);
  /// The curves of done jobs of `sweep` (optionally one experiment): completed attempts only.
  /// Distance curves are kept only if `with_distances` (they are the bulk of the file).
  Status CompletedRuns(const std::string& sweep, const std::string& experiment, bool with_distances,
                       std::vector<CompletedRun>* out);
  /// All iterations stored for one attempt, complete or not, by iteration.
  Status AttemptIterations(const std::string& job_id, int attempt, bool with_distances,
                           std::vector<StoredIteration>* out);
  /// One iteration of one attempt with its distance curves (kNotFound if not stored): what a figure
  /// at a chosen iteration needs, without reading the attempt's other iterations.
  Status Iteration(const std::string& job_id, int attempt, int iteration, StoredIteration* out);

  /// (name, submitted file text) of `sweep`, or of every sweep if empty, in creation order: the
  /// report rebuilds each sweep's figure groups from the text exactly as it was submitted.
  Status SweepTexts(const std::string& sweep,
                    std::vector<std::pair<std::string, std::string>>* out);
  /// The stored configuration text (experiments.config_text) of the experiment job `job_id`
  /// belongs to; kNotFound if there is no such job.
  Status JobConfigText(const std::string& job_id, std::string* text);
  /// PRAGMA values in force on this connection.
  Status Settings(ConnectionSettings* out);

  /// Every attempt of `job_id` in attempt order, with the iterations each streamed.
  Status Attempts(const std::string& job_id, std::vector<AttemptRecord>* out);
  /// Every worker that ever connected, by name.
  Status Workers(std::vector<WorkerRecord>* out);
  /// Iterations of `sweep`'s jobs stored at or after `since_ms`, and the latest one ever stored.
  Status Activity(const std::string& sweep, TimeMs since_ms, SweepActivity* out);
  /// SQLite's `PRAGMA data_version`: changes whenever another connection (the coordinator) has
  /// committed since this connection last looked, so a reader can tell cheaply that nothing changed.
  Status DataVersion(std::int64_t* out);

  struct Impl;

 private:
  friend class StoreWriter;
  explicit StoreReader(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace gps::store
