#pragma once

// The farm's results store: one SQLite file, written only by the coordinator through one connection.
// The schema (every table and column) is documented in docs/store-schema.md.
//
// Durability: WAL journal, synchronous=FULL, every mutating call is one BEGIN IMMEDIATE transaction
// that is committed before the call returns, so the coordinator may acknowledge a worker's message
// as soon as the call returned ok(). A crash (even SIGKILL or power loss on honest storage) leaves
// every call either fully applied or not applied at all.
//
// Errors are values: every operation returns a `Status`; nothing throws. Times are milliseconds since
// the Unix epoch (UTC) supplied by the caller; the store never reads a clock, so tests are exact.
//
// Not thread-safe: the coordinator's one thread uses it (docs/farm-guide.md "How the farm works").
// Readers (the report, the dashboard) open the file read-only (StoreOptions::read_only): a second
// connection that cannot write, which WAL lets read while the coordinator writes.

#include <cmath>
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "gps/base/status.h"

namespace gps::store {

/// The store's operations return the project's one Status (gps/base/status.h).
using Status = ::gps::Status;

/// Milliseconds since the Unix epoch, UTC.
using TimeMs = std::int64_t;

/// The schema version this build writes and reads. A version-1 file is upgraded in place when
/// opened (version 2 only adds nullable columns); any other version is refused untouched.
inline constexpr int kSchemaVersion = 2;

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

struct StoreOptions {
  /// How long a statement waits for a lock held by an external reader (sqlite3 shell, backup).
  int busy_timeout_ms = 5000;
  /// Open for reading only (SQLITE_OPEN_READONLY, `PRAGMA query_only`): nothing is created or
  /// upgraded, and every mutating call returns kWrongState. The file must be an existing store of
  /// this schema version. SQLite may create the empty `-wal` and `-shm` files beside it when no
  /// writer has it open (WAL readers need them); the store file itself is never written.
  bool read_only = false;
  /// Test seam for crash-safety tests: called inside every write transaction of AppendBatches just
  /// before COMMIT. Production code leaves it empty.
  std::function<void()> before_commit_for_testing;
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

/// One trajectory's distance to the target at each stored time step.
struct DistanceCurve {
  TrajectoryKind kind = TrajectoryKind::kSample;
  int index = 0;                    ///< same index as in the matching cost array
  std::vector<double> distances_m;  ///< distance to the target [m] at t = 0, 1, ..., size-1
};

/// One training condition's KL step in one iteration (docs/store-schema.md, table condition_stats).
/// NaN doubles and absent optionals are stored as NULL and read back the same way.
struct ConditionRecord {
  double epsilon = 0.0;             ///< KL bound ε (nats)
  double eta = 0.0;                 ///< final dual variable η
  double kl = 0.0;                  ///< achieved KL (nats)
  double step_mult = std::nan("");  ///< the multiplier this condition's C-step used
  double predicted_improvement =
      std::nan("");  ///< step rule, summed cost units; NaN at iteration 1
  double actual_improvement = std::nan("");
  double predicted_cost = std::nan("");  ///< the C-step's E[Σ ℓ] of the new sub-policy
  std::optional<bool> dual_converged;
  std::optional<int> dual_iterations;
  std::optional<int> pd_fixes;          ///< η increases forced by a non-PD Q_uu
  std::optional<int> dynamics_repairs;  ///< jitter retries of the dynamics fit
  std::string c_step_status;            ///< e.g. "converged", "anchor_fallback"; empty = unknown
};

/// Everything one MD-GPS iteration reports (the keys of `gpsfarm train --jsonl`), plus distance
/// curves. NaN costs and improvements are stored as NULL (SQLite has no NaN) and read back as NaN.
struct IterationRecord {
  int iteration = 0;  ///< 1-based
  /// "sub" or "global": which policy drew the samples ("demonstrator" or "mixture": the
  /// imitation baselines)
  std::string sampler;
  std::string anchor;  ///< "sub" or "global": what anchored the KL constraint; "none": no C-step
  std::vector<double> sample_cost;  ///< M*N trajectory costs, index = condition*N + sample
  int sample_unstable = 0;          ///< how many sampled trajectories left kUnstableDistance_m
  std::vector<double> policy_cost;  ///< global policy, one per training condition
  int policy_unstable = 0;
  std::vector<double> test_cost;     ///< global policy, one per held-out condition
  std::optional<int> test_unstable;  ///< absent if the worker does not report it
  bool demonstration_cost = false;   ///< the optimiser used the demonstration-based cost
  /// Means over conditions of the per-condition values (kept as columns for one-line queries).
  double step_mult = 0.0;
  double predicted_improvement = 0.0;        ///< NaN allowed (stored NULL)
  double actual_improvement = 0.0;           ///< NaN allowed (stored NULL)
  std::vector<ConditionRecord> conditions;   ///< one per training condition
  bool s_step = false;                       ///< an S-step ran
  double s_step_loss_before = std::nan("");  ///< NaN when no S-step ran
  double s_step_loss_after = std::nan("");
  double seconds_total = 0.0;  ///< wall time of the iteration [s]
  /// Per phase [s], in reporting order (kept); names unique.
  std::vector<std::pair<std::string, double>> phase_seconds;
  std::vector<DistanceCurve> distances;  ///< any subset of the trajectories; (kind, index) unique
};

/// Iterations of one attempt of one job, appended atomically.
struct IterationBatch {
  std::string job_id;
  int attempt = 0;
  std::vector<IterationRecord> records;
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
};

/// One completed job's curve: the iterations of its completing attempt only.
struct CompletedRun {
  std::string sweep;
  std::string experiment;
  std::string paper_code;
  std::int64_t seed = 0;
  std::string job_id;
  int attempt = 0;
  std::vector<IterationRecord> iterations;  ///< by iteration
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

/// The SQLite results store (pimpl over one write connection with reused prepared statements).
class ResultsStore {
 public:
  /// Opens `path`, creating the schema if the file is new or empty. Refuses (and leaves the file
  /// byte-for-byte untouched) a file that is not SQLite, a SQLite file of another application
  /// (kNotAStore), or a store of another schema version (kSchemaMismatch). Reopening a store
  /// resumes everything: all state lives in the file.
  static Status Open(const std::string& path, const StoreOptions& options,
                     std::unique_ptr<ResultsStore>* store);

  ~ResultsStore();
  ResultsStore(const ResultsStore&) = delete;
  ResultsStore& operator=(const ResultsStore&) = delete;

  /// Records a submission. Idempotent by job id: jobs already present are counted, not added;
  /// new (experiment, seed) pairs become queued jobs. An experiment whose configuration hash differs
  /// from the stored one for the same sweep and name is refused (kConflict) and nothing is written.
  Status AddSweep(const SweepSubmission& sweep, TimeMs now_ms, AddSweepResult* result);

  /// Registers a worker or refreshes its host, slots and last-seen time.
  Status TouchWorker(const std::string& name, const std::string& host, int slots, TimeMs now_ms,
                     const std::string& software_version = "");

  /// Hands `attempt` of a queued job to `worker`. REQUIRES attempt > current attempt (attempt numbers
  /// only grow, the fencing token) and attempts_used < max_attempts. Charges one attempt.
  Status Grant(const std::string& job_id, int attempt, const std::string& worker,
               TimeMs lease_expiry_ms, TimeMs now_ms);

  /// Stores iteration rows, every batch of the call in ONE transaction (group commit). Each batch is
  /// checked separately: a batch whose attempt is not the job's current running attempt is refused
  /// (kFenced) without affecting the others. Rows already stored for that (job, attempt, iteration)
  /// are skipped (replays are idempotent). `outcomes` gets one entry per batch. The returned Status
  /// is not ok only if the transaction as a whole failed (then nothing was stored).
  Status AppendBatches(const std::vector<IterationBatch>& batches, TimeMs now_ms,
                       std::vector<BatchOutcome>* outcomes);
  /// One batch; a fenced batch is reported through the returned Status.
  Status AppendIterations(const IterationBatch& batch, TimeMs now_ms,
                          BatchOutcome* outcome = nullptr);

  /// The running attempt finished: the job is done and its curve is this attempt's rows. Repeating
  /// the call for the same attempt of a done job is ok (a replayed completion).
  Status Complete(const std::string& job_id, int attempt, TimeMs now_ms);
  /// The running attempt ended without result (`outcome` kLost, kFailed for a transient failure, or
  /// kHandedBack); the job is queued again. A hand-back refunds the attempt it was charged.
  Status Requeue(const std::string& job_id, int attempt, AttemptOutcome outcome,
                 const std::string& reason, TimeMs now_ms);
  /// The running attempt ended (`outcome` kLost or kFailed) and the job is given up: failed, with the
  /// reasons of all its attempts in `jobs.error`.
  Status Fail(const std::string& job_id, int attempt, AttemptOutcome outcome,
              const std::string& reason, TimeMs now_ms);
  /// Cancels every queued or running job of the sweep; `cancelled` lists them (by job id) so the
  /// coordinator can drop them from the scheduler and stop the running ones.
  Status CancelSweep(const std::string& sweep, TimeMs now_ms, std::vector<CancelledJob>* cancelled);
  /// Cancels one queued or running job (kWrongState if it already ended).
  Status CancelJob(const std::string& job_id, TimeMs now_ms, CancelledJob* cancelled);

  /// Queued and running jobs in queue order (the scheduler's restart input).
  Status ActiveJobs(std::vector<ActiveJob>* jobs);
  /// Counts per experiment of `sweep` (all sweeps if empty), in sweep then file order.
  Status ExperimentStatuses(const std::string& sweep, std::vector<ExperimentStatus>* out);
  /// Per-seed detail of `sweep` (all if empty), optionally one experiment.
  Status JobDetails(const std::string& sweep, const std::string& experiment,
                    std::vector<JobDetail>* out);
  /// One job's detail.
  Status FindJob(const std::string& job_id, JobDetail* out);
  /// The curves of done jobs of `sweep` (optionally one experiment): completed attempts only.
  /// Distance curves are read only if `with_distances` (they are the bulk of the file).
  Status CompletedRuns(const std::string& sweep, const std::string& experiment, bool with_distances,
                       std::vector<CompletedRun>* out);
  /// All iterations stored for one attempt, complete or not (debugging lost attempts).
  Status AttemptIterations(const std::string& job_id, int attempt, bool with_distances,
                           std::vector<IterationRecord>* out);

  /// (name, submitted file text) of `sweep`, or of every sweep if empty, in creation order: the
  /// report rebuilds each sweep's figure groups from the text exactly as it was submitted.
  Status SweepTexts(const std::string& sweep,
                    std::vector<std::pair<std::string, std::string>>* out);

  /// The stored configuration text (experiments.config_text) of the experiment job `job_id`
  /// belongs to; kNotFound if there is no such job.
  Status JobConfigText(const std::string& job_id, std::string* text);

  /// PRAGMA values in force on the write connection.
  Status Settings(ConnectionSettings* out);

  // ---- Reads for the dashboard -----------------------------------------------------------------

  /// Every attempt of `job_id` in attempt order, with the iterations each streamed.
  Status Attempts(const std::string& job_id, std::vector<AttemptRecord>* out);
  /// AttemptIterations without distance curves, per-condition statistics and phase times: the
  /// iteration scalars and the cost arrays, what curves are computed from (a third fewer rows).
  Status AttemptCosts(const std::string& job_id, int attempt, std::vector<IterationRecord>* out);
  /// The distance curves stored for one iteration of one attempt, by (kind, index): the few a
  /// figure at a chosen iteration needs, without reading the attempt's other iterations.
  Status DistanceCurves(const std::string& job_id, int attempt, int iteration,
                        std::vector<DistanceCurve>* out);
  /// Every worker that ever connected, by name.
  Status Workers(std::vector<WorkerRecord>* out);
  /// Iterations of `sweep`'s jobs stored at or after `since_ms`, and the latest one ever stored.
  Status Activity(const std::string& sweep, TimeMs since_ms, SweepActivity* out);
  /// SQLite's `PRAGMA data_version`: changes whenever another connection (the coordinator) has
  /// committed since this connection last looked, so a reader can tell cheaply that nothing changed.
  Status DataVersion(std::int64_t* out);

 private:
  struct Impl;
  explicit ResultsStore(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

/// Distance curves are stored as BLOBs of little-endian IEEE-754 binary64 values, 8 bytes each, in
/// time order (docs/store-schema.md). These two functions are that encoding.
std::string EncodeDistances(const std::vector<double>& distances_m);
/// REQUIRES blob.size() % 8 == 0.
std::vector<double> DecodeDistances(const void* data, int bytes);

}  // namespace gps::store
