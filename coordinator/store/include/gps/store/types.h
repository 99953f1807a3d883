#pragma once

// The results store's plain types, shared by its writer (gps/store/writer.h, the coordinator) and
// its reader (gps/store/reader.h, everything else). The schema, every table and column, is
// documented in docs/store-schema.md. Times are milliseconds since the Unix epoch (UTC) supplied by
// the caller; the store never reads a clock, so tests are exact.

#include <cmath>
#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "gps/base/status.h"
#include "proto/farm.pb.h"

namespace gps::store {

/// The store's operations return the project's one Status (gps/base/status.h).
using Status = ::gps::Status;

/// Milliseconds since the Unix epoch, UTC.
using TimeMs = std::int64_t;

/// The schema version this build writes. A version-1 or -2 file is upgraded in place when the writer
/// opens it (version 2 and 3 only add nullable columns; the rows stay as they are) and read as it is
/// by the reader; a newer version is refused untouched.
inline constexpr int kSchemaVersion = 3;
/// The oldest schema version the reader reads.
inline constexpr int kOldestReadableSchemaVersion = 2;

/// Lifecycle of a job (column `jobs.state`).
enum class JobState { kQueued, kRunning, kDone, kFailed, kCancelled };
/// How one attempt of a job ended (column `attempts.outcome`).
enum class AttemptOutcome { kRunning, kCompleted, kLost, kFailed, kHandedBack, kCancelled };
/// Which trajectories a per-trajectory row describes (column `kind`).
enum class TrajectoryKind { kSample, kPolicy, kTest };

/// Database spelling of the enums ("queued", "handed_back", "sample", ...).
const char* ToString(JobState state);
const char* ToString(AttemptOutcome outcome);
const char* ToString(TrajectoryKind kind);

/// Options of the writer (gps/store/writer.h).
struct StoreOptions {
  /// How long a statement waits for a lock held by an external reader (sqlite3 shell, backup).
  int busy_timeout_ms = 5000;
  /// Test seam for crash-safety tests: called inside every write transaction of AppendBatches just
  /// before COMMIT. Production code leaves it empty.
  std::function<void()> before_commit_for_testing;
};

/// How a reader (gps/store/reader.h) got at the file.
enum class ReadMode {
  kShared,     ///< SQLITE_OPEN_READONLY beside a writer: sees every commit (WAL)
  kImmutable,  ///< `immutable=1`: the file sits where nothing can be created (a read-only file
               ///< system) and no write-ahead log was left beside it; nothing is locked or mapped
  kSnapshot,   ///< a write-ahead log was left beside a file that cannot take a `-shm`: the store
               ///< and its log were copied to a private temporary directory and read there
};

/// Options of a reader.
struct ReaderOptions {
  int busy_timeout_ms = 5000;
  /// A directory for ReadMode::kSnapshot copies; empty: $TMPDIR or /tmp.
  std::string snapshot_dir;
};

// ---- Submission --------------------------------------------------------------------------------

/// One (experiment, seed) job of a submitted sweep.
struct JobSubmission {
  std::string job_id;  ///< hexadecimal job identity, >= 12 digits (stored in lower case)
  std::int64_t seed = 0;
};

/// One experiment of a submitted sweep, with its resolved configuration.
struct ExperimentSubmission {
  std::string name;         ///< report code, e.g. "RQ2-A"; unique within the sweep
  std::string paper_code;   ///< the thesis's label, empty if none (stored as NULL)
  std::string config_text;  ///< canonical resolved configuration text
  std::string config_hash;  ///< hash of config_text (the loader's choice of hash)
  std::vector<JobSubmission> jobs;
};

/// A whole sweep file as submitted.
struct SweepSubmission {
  std::string name;       ///< sweep name, unique in the store
  std::string file_text;  ///< the submitted file, verbatim
  std::string spec_hash;  ///< hash of the file (or of its canonical form)
  int max_attempts = 3;   ///< attempt budget of every job this submission adds (>= 1)
  std::vector<ExperimentSubmission> experiments;  ///< in file order (the queue order)
};

/// Where a job sits in the queue: sweep submission order, then experiment (file order), then seed.
struct QueuePosition {
  std::int64_t sweep_seq = 0;       ///< sweeps.sweep_id (grows with first submission)
  std::int64_t experiment_seq = 0;  ///< experiments.experiment_id (grows in file order)
  std::int64_t seed = 0;
};

/// A job the store added in AddSweep, for the scheduler's queue.
struct AddedJob {
  std::string job_id;
  QueuePosition position;
  int max_attempts = 0;
};

struct AddSweepResult {
  std::int64_t sweep_id = 0;
  int new_jobs = 0;  ///< jobs that did not exist anywhere in the store
  int existing_jobs =
      0;  ///< jobs already present (from an earlier submission of this or another sweep)
  std::vector<AddedJob> added;  ///< the new jobs, in queue order
};

// ---- Iteration results -------------------------------------------------------------------------

/// Iterations of one attempt of one job, appended atomically: the wire's messages as the worker
/// sent them (proto/farm.proto). The store keeps each message and the columns derived from it.
struct IterationBatch {
  std::string job_id;
  int attempt = 0;
  std::vector<farm::IterationResult> iterations;
};

/// The columns of one stored iteration row (docs/store-schema.md, table `iterations`). For an
/// iteration stored by this version they are derived from its message (gps/farm/iteration.h); for
/// one stored by gpsfarm before the message was kept (schema 1 and 2) they are the only record of
/// what its rows did not keep per trajectory (the unstable counts; the mean step multiplier of a
/// version-1 row).
struct IterationColumns {
  int sample_unstable = 0;           ///< sampled trajectories that were unstable
  int policy_unstable = 0;           ///< unstable global-policy runs from the training conditions
  std::optional<int> test_unstable;  ///< unstable held-out runs; absent if not reported
  double step_mult = std::nan("");   ///< mean over conditions; NaN = none
  double predicted_improvement = std::nan("");  ///< mean of the finite values; NaN = none
  double actual_improvement = std::nan("");
  double seconds = 0.0;  ///< wall time of the iteration [s]
  TimeMs received_ms = 0;
};

/// One stored iteration: the message and its row's columns.
struct StoredIteration {
  /// As the worker sent it, or, for an iteration of a schema-1/2 file, rebuilt from its rows: then
  /// the per-trajectory unstable flags, the policy variance and catch_up_s_step are absent (those
  /// files never held them) and the counts are in `columns`.
  farm::IterationResult result;
  IterationColumns columns;
  bool from_legacy_rows = false;  ///< rebuilt from the rows of a schema-1/2 file
};

/// What happened to one batch of AppendBatches.
struct BatchOutcome {
  Status status;       ///< kFenced if the attempt is superseded or the job not running
  int inserted = 0;    ///< iterations newly stored
  int duplicates = 0;  ///< iterations already stored for that attempt (replays), ignored
};

// ---- Queries -----------------------------------------------------------------------------------

/// A queued or running job as the scheduler needs it after a restart.
struct ActiveJob {
  std::string job_id;
  QueuePosition position;
  JobState state = JobState::kQueued;  ///< kQueued or kRunning
  int current_attempt = 0;             ///< last granted attempt (0 if never granted)
  int attempts_used = 0;               ///< attempts charged against max_attempts
  int max_attempts = 0;
  std::string worker;  ///< holder of the running attempt, empty if queued
};

/// One job as `gpsfarm status --seeds` shows it.
struct JobDetail {
  std::string sweep;
  std::string experiment;
  std::int64_t seed = 0;
  std::string job_id;
  JobState state = JobState::kQueued;
  int current_attempt = 0;
  int attempts_used = 0;
  int max_attempts = 0;
  std::string worker;                     ///< empty unless running
  int last_iteration = 0;                 ///< highest iteration stored for the current attempt
  std::optional<TimeMs> lease_expiry_ms;  ///< as last persisted (at grant)
  std::optional<TimeMs> started_ms;
  std::optional<TimeMs> finished_ms;
  std::string error;  ///< reasons, for failed and cancelled jobs
};

/// Per-experiment counts (`gpsfarm status`).
struct ExperimentStatus {
  std::string sweep;
  std::string experiment;
  std::string paper_code;
  int done = 0, running = 0, queued = 0, failed = 0, cancelled = 0;
  /// (seed, iteration reached by its current attempt) for each running job, by seed.
  std::vector<std::pair<std::int64_t, int>> running_iterations;
  std::string any_job_id;  ///< the least id of its jobs: a key to the experiment's configuration
};

/// One completed job's curve: the iterations of its completing attempt only.
struct CompletedRun {
  std::string sweep;
  std::string experiment;
  std::string paper_code;
  std::int64_t seed = 0;
  std::string job_id;
  int attempt = 0;
  std::vector<StoredIteration> iterations;  ///< by iteration
};

/// A job a cancellation stopped. If it was running, `attempt` and `worker` name the run to stop
/// (the coordinator tells that worker); for a queued job they are 0 and empty.
struct CancelledJob {
  std::string job_id;
  int attempt = 0;
  std::string worker;
  bool was_running() const { return attempt != 0; }
};

/// The connection settings in force, read back from SQLite (for tests and `gpsfarm status`).
struct ConnectionSettings {
  std::string journal_mode;  ///< "wal"
  int synchronous = 0;       ///< 2 = FULL
  int busy_timeout_ms = 0;
  bool foreign_keys = false;
  int schema_version = 0;
};

/// One attempt of a job (table `attempts`), for the dashboard's job page.
struct AttemptRecord {
  int attempt = 0;
  std::string worker;
  std::string host;  ///< empty if unknown
  TimeMs started_ms = 0;
  std::optional<TimeMs> ended_ms;  ///< absent while running
  AttemptOutcome outcome = AttemptOutcome::kRunning;
  std::string error;             ///< why it did not complete; empty otherwise
  std::string software_version;  ///< the build that ran it; empty if unknown
  int iterations = 0;            ///< iterations it streamed into the store
  std::string compute_level;     ///< compute.level it ran at; empty if unknown (older stores)
};

/// A worker as last recorded (table `workers`).
struct WorkerRecord {
  std::string name;
  std::string host;
  int slots = 0;
  TimeMs first_seen_ms = 0;
  TimeMs last_seen_ms = 0;
  std::string software_version;  ///< empty if unknown
};

/// Recent ingestion of one sweep: iterations its jobs stored (any attempt) since a time.
struct SweepActivity {
  std::int64_t iterations_since = 0;     ///< stored at or after the `since_ms` asked for
  std::optional<TimeMs> first_since_ms;  ///< the earliest of those
  std::optional<TimeMs> last_ms;         ///< the latest iteration of the sweep ever stored
};

/// Distance curves of iterations stored by schema versions 1 and 2 are BLOBs of little-endian
/// IEEE-754 binary64 values, 8 bytes each, in time order (docs/store-schema.md,
/// `trajectory_distances`). These two functions are that encoding.
std::string EncodeDistances(const std::vector<double>& distances_m);
/// REQUIRES blob.size() % 8 == 0.
std::vector<double> DecodeDistances(const void* data, int bytes);

}  // namespace gps::store
