#pragma once

// The farm's job state machine, pure and in memory: queue order, leases with attempt numbers
// (fencing tokens), expiry and requeue, the attempt budget, and restart from persisted state.
//
// It performs no I/O and never sleeps. Time comes from an injected Clock (tests use a fake one) or,
// for Expire, from the caller. The coordinator drives it: every mutating call returns what changed,
// and the coordinator persists that in the results store (gps::store) before acknowledging. The
// mapping is one call each: a Grant -> StoreWriter::Grant; a requeue -> Requeue; a failure -> Fail;
// Finished -> Complete. A restarted coordinator rebuilds the scheduler with Restore() from
// StoreReader::ActiveJobs().
//
// An attempt stays current until Expire() takes it away (the coordinator calls Expire at every tick
// before handling messages), so a worker slightly past its deadline is not penalised between ticks.
// Not thread-safe; one coordinator thread owns it.

#include <cstdint>
#include <map>
#include <memory>
#include <optional>
#include <set>
#include <string>
#include <unordered_map>
#include <vector>

namespace gps::scheduler {

/// Milliseconds since the Unix epoch (same unit as the store).
using TimeMs = std::int64_t;

/// Source of the current time.
class Clock {
 public:
  virtual ~Clock() = default;
  virtual TimeMs NowMs() const = 0;
};

/// Wall clock (std::chrono::system_clock), so persisted lease times are meaningful to users.
class SystemClock final : public Clock {
 public:
  TimeMs NowMs() const override;
};

/// Queue order: sweep submission order, then experiment (file order), then seed.
struct QueueKey {
  std::int64_t sweep_seq = 0;
  std::int64_t experiment_seq = 0;
  std::int64_t seed = 0;
  auto operator<=>(const QueueKey&) const = default;
};

/// A job as submitted.
struct JobSpec {
  std::string job_id;  ///< hex job id (the store's jobs.job_hex)
  QueueKey key;
  int max_attempts = 3;  ///< attempt budget, >= 1
  /// The compute level the job runs at (its configuration's compute.level, e.g. "x86_64_v3"):
  /// only a worker that lists it in Lease() is granted the job. Empty: any worker.
  std::string compute_level;
};

enum class JobPhase { kQueued, kRunning, kDone, kFailed, kCancelled };
const char* ToString(JobPhase phase);

/// A queued or running job as persisted, for Restore().
struct RestoredJob {
  JobSpec spec;
  JobPhase phase = JobPhase::kQueued;  ///< kQueued or kRunning
  int current_attempt = 0;             ///< last granted attempt, 0 if never
  int attempts_used = 0;               ///< attempts charged against the budget
  std::string worker;                  ///< holder of the running attempt
};

struct SchedulerOptions {
  /// A running attempt without progress (Heartbeat) for this long loses the job.
  TimeMs lease_ms = 60'000;
  /// After Restore, running jobs get lease = restore time + this: the worker that holds one can
  /// reconnect and continue; otherwise the job is re-leased after it passes. Default: one lease.
  std::optional<TimeMs> restart_grace_ms;
  /// True if usable; otherwise `why` says what is wrong.
  bool IsValid(std::string* why) const;
};

/// A job handed to a worker.
struct Grant {
  std::string job_id;
  int attempt = 0;  ///< 1, 2, ...: the fencing token every message of this run carries
  std::string worker;
  TimeMs lease_deadline_ms = 0;
};

/// Answer to a message about one attempt.
enum class Verdict {
  kAccepted,
  kUnknownJob,  ///< no such job
  kStale,       ///< not the job's running attempt (superseded, expired, finished or cancelled)
};

/// What a message or a cancellation did.
struct Decision {
  Verdict verdict = Verdict::kAccepted;
  JobPhase phase = JobPhase::kQueued;  ///< the job's phase afterwards
  int attempt = 0;                     ///< the attempt concerned
  std::string worker;                  ///< holder of that attempt
  TimeMs lease_deadline_ms = 0;        ///< Heartbeat: the renewed deadline
  /// When the job is failed: the reasons of all attempts ("attempt 1 on w1: lease expired; ...").
  std::string reasons;
  bool accepted() const { return verdict == Verdict::kAccepted; }
};

/// A lease that ran out in Expire().
struct LostLease {
  std::string job_id;
  int attempt = 0;
  std::string worker;
  JobPhase phase =
      JobPhase::kQueued;  ///< kQueued (will get the next attempt) or kFailed (budget spent)
  std::string reason;     ///< this attempt's reason
  std::string reasons;    ///< all attempts' reasons, when failed
};

/// Whether a reported failure is worth another attempt.
enum class FailureKind {
  kDeterministic,  ///< same configuration and seed give the same failure (NaN, no PD solution): fail now
  kTransient,  ///< environment (out of memory, a worker bug): retry while the budget lasts
};

/// One job's state, for queries.
struct JobView {
  JobSpec spec;
  JobPhase phase = JobPhase::kQueued;
  int current_attempt = 0;
  int attempts_used = 0;
  std::string worker;
  TimeMs lease_deadline_ms = 0;  ///< meaningful while running
  std::vector<std::string> reasons;
};

class JobScheduler {
 public:
  /// REQUIRES options.IsValid(). `clock` must outlive the scheduler.
  JobScheduler(const Clock& clock, SchedulerOptions options);

  /// Adds a queued job. Returns false (and changes nothing) if the job id is already known.
  bool Enqueue(const JobSpec& spec);
  /// Rebuilds state after a coordinator restart. Queued jobs join the queue; running jobs keep
  /// their attempt and worker with lease deadline = now + restart grace. Returns how many jobs were
  /// restored (known ids are skipped).
  int Restore(const std::vector<RestoredJob>& jobs);

  /// Grants up to `free_slots` queued jobs, in queue order, to `worker`. Each grant charges one
  /// attempt of the job's budget and gets the next attempt number. With `compute_levels`, only
  /// jobs whose compute_level is empty or one of them are granted (the others stay queued, in
  /// order, for workers that can run them).
  std::vector<Grant> Lease(const std::string& worker, int free_slots,
                           const std::set<std::string>* compute_levels = nullptr);
  /// Progress from the running attempt: renews its lease to now + lease_ms.
  Decision Heartbeat(const std::string& job_id, int attempt);
  /// Takes away every lease whose deadline is at or before `now`: the job is queued for its next
  /// attempt, or failed with all reasons once attempts_used reached max_attempts. In deadline order.
  std::vector<LostLease> Expire(TimeMs now);
  /// The running attempt completed: the job is done.
  Decision Finished(const std::string& job_id, int attempt);
  /// The running attempt failed. kDeterministic fails the job; kTransient requeues it while the
  /// budget lasts.
  Decision Failed(const std::string& job_id, int attempt, const std::string& reason,
                  FailureKind kind);
  /// The worker returns the job unfinished (draining): requeued, and the attempt is refunded.
  Decision HandBack(const std::string& job_id, int attempt, const std::string& reason);
  /// Cancels a queued or running job (kStale if it already ended). `worker`/`attempt` of the
  /// decision name the run to stop, if it was running.
  Decision Cancel(const std::string& job_id);

  std::optional<JobView> Find(const std::string& job_id) const;
  /// Running attempts held by `worker` (e.g. to re-adopt after it reconnects), by job id.
  std::vector<Grant> RunningOn(const std::string& worker) const;
  /// How many attempts `worker` holds: RunningOn(worker).size() without building the list (the
  /// coordinator asks for every connected worker at every pass).
  int RunningCountOn(const std::string& worker) const;
  /// Every running attempt (its lease), earliest deadline first: what the dashboard shows.
  std::vector<Grant> Running() const;
  int queued_count() const { return static_cast<int>(queue_.size()); }
  int running_count() const { return static_cast<int>(deadlines_.size()); }
  /// Earliest lease deadline, if any job runs (for the coordinator's poll timeout).
  std::optional<TimeMs> next_deadline_ms() const;

 private:
  struct Entry {
    JobSpec spec;
    JobPhase phase = JobPhase::kQueued;
    int current_attempt = 0;
    int attempts_used = 0;
    std::string worker;
    TimeMs deadline = 0;
    std::vector<std::string> reasons;
  };

  // The entry if `attempt` is its running attempt; otherwise fills `refusal`.
  Entry* RunningAttempt(const std::string& job_id, int attempt, Decision* refusal);
  void ToQueue(Entry& e);
  void StopRunning(Entry& e);
  std::string JoinReasons(const Entry& e) const;
  Decision Describe(const Entry& e, int attempt, const std::string& worker) const;

  const Clock& clock_;
  SchedulerOptions options_;
  std::unordered_map<std::string, Entry> jobs_;
  std::set<std::pair<QueueKey, std::string>> queue_;    // queued jobs in queue order
  std::set<std::pair<TimeMs, std::string>> deadlines_;  // running jobs by lease deadline
  // Running jobs by worker: RunningOn and RunningCountOn need not scan every running job.
  std::unordered_map<std::string, std::set<std::string>> running_by_worker_;
};

}  // namespace gps::scheduler
