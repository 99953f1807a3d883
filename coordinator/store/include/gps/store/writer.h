#pragma once

// The results store's writer: one SQLite file, written only by the coordinator through one
// connection. The schema (every table and column) is documented in docs/store-schema.md.
//
// Durability: WAL journal, synchronous=FULL, every mutating call is one BEGIN IMMEDIATE transaction
// that is committed before the call returns, so the coordinator may acknowledge a worker's message
// as soon as the call returned ok(). A crash (even SIGKILL or power loss on honest storage) leaves
// every call either fully applied or not applied at all.
//
// Errors are values: every operation returns a `Status`; nothing throws. Not thread-safe: the
// coordinator's one thread uses it (docs/farm-guide.md "How the farm works"). Everything else reads
// through gps/store/reader.h; the writer's own queries go through reader(), over its connection.

#include <memory>
#include <string>
#include <vector>

#include "gps/store/reader.h"
#include "gps/store/types.h"

namespace gps::store {

class StoreWriter {
 public:
  /// Opens `path`, creating the schema if the file is new or empty and upgrading a schema-1/2 store
  /// in place (one transaction; its rows stay as they are). Refuses (and leaves the file
  /// byte-for-byte untouched) a file that is not SQLite, a SQLite file of another application
  /// (kNotAStore), or a store of a newer schema version (kSchemaMismatch). Reopening a store
  /// resumes everything: all state lives in the file.
  static Status Open(const std::string& path, const StoreOptions& options,
                     std::unique_ptr<StoreWriter>* store);

  ~StoreWriter();
  StoreWriter(const StoreWriter&) = delete;
  StoreWriter& operator=(const StoreWriter&) = delete;

  /// The queries, over the writer's connection (they see its commits at once).
  StoreReader& reader();

  /// Records a submission. Idempotent by job id: jobs already present are counted, not added;
  /// new (experiment, seed) pairs become queued jobs. An experiment whose configuration hash differs
  /// from the stored one for the same sweep and name is refused (kConflict) and nothing is written.
  Status AddSweep(const SweepSubmission& sweep, TimeMs now_ms, AddSweepResult* result);

  /// Registers a worker or refreshes its host, slots and last-seen time.
  Status TouchWorker(const std::string& name, const std::string& host, int slots, TimeMs now_ms,
                     const std::string& software_version = "");

  /// Hands `attempt` of a queued job to `worker`. REQUIRES attempt > current attempt (attempt numbers
  /// only grow, the fencing token) and attempts_used < max_attempts. Charges one attempt.
  /// `compute_level`: the level the attempt runs at (column attempts.compute_level; empty: unknown).
  Status Grant(const std::string& job_id, int attempt, const std::string& worker,
               TimeMs lease_expiry_ms, TimeMs now_ms, const std::string& compute_level = "");

  /// Stores iterations, every batch of the call in ONE transaction (group commit): per iteration
  /// one row holding the message and the columns derived from it. Each batch is checked
  /// separately: a batch whose attempt is not the job's current running attempt is refused
  /// (kFenced) without affecting the others. Iterations already stored for that (job, attempt) are
  /// skipped (replays are idempotent). `outcomes` gets one entry per batch. The returned Status is
  /// not ok only if the transaction as a whole failed (then nothing was stored).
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

 private:
  struct Impl;
  explicit StoreWriter(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace gps::store
