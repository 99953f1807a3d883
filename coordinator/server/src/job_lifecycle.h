#pragma once

// A job attempt's lifecycle in the coordinator: restored from the store, granted to a worker
// (with its stored configuration), renewed while it reports, and its end: finished (checked
// against what the store holds), failed, handed back, cancelled or its lease expired. Every step
// is persisted before it is acknowledged; an end the store refuses for a passing reason (a full
// disk) is kept and written again before anything more is granted. Over the coordinator's
// scheduler and store writer (not owned); it tells the workers through a Sender.

#include <map>
#include <string>
#include <unordered_map>
#include <vector>

#include "gps/base/status.h"
#include "gps/config/experiment.h"
#include "gps/scheduler/job_scheduler.h"
#include "gps/store/writer.h"
#include "ingestion.h"
#include "peers.h"
#include "proto/farm.pb.h"
#include "result_check.h"
#include "sender.h"

namespace gps::server::internal {

// A worker's failure or hand-back reason is kept (log, store) as an excerpt of this many characters.
inline constexpr std::size_t kMaxPeerReason = 1000;

class JobLifecycle {
 public:
  // Everything given must outlive the lifecycle. Grants carry `lease_ms`.
  JobLifecycle(const scheduler::Clock& clock, scheduler::TimeMs lease_ms,
               scheduler::JobScheduler& scheduler, store::StoreWriter& store, PeerTable& peers,
               ResultIngestion& ingestion, Sender& sender)
      : clock_(clock),
        lease_ms_(lease_ms),
        scheduler_(scheduler),
        store_(store),
        peers_(peers),
        ingestion_(ingestion),
        sender_(sender) {}

  // ---- jobs in, and their configurations ------------------------------------------------------

  // The scheduler's jobs from the store's active ones (queued and running), at start.
  Status Restore();
  // Jobs a submission added to the store, queued.
  void Enqueue(const std::vector<store::AddedJob>& added);
  // The resolved configuration of a job, read from the store (StoreReader::JobConfigText) and
  // parsed once per distinct text.
  Status ConfigOfJob(const std::string& job_id, config::ExperimentConfig* out);
  // What every stored iteration of the job must hold (from its configuration; cached by job id,
  // which names the configuration).
  Status ExpectedResultsOf(const std::string& job_id, ExpectedResults* out);
  // Iterations per job of an experiment (from the stored configuration; cached by name).
  int IterationsOf(const std::string& sweep, const std::string& experiment,
                   const std::string& job_id);

  // ---- a running attempt ------------------------------------------------------------------------

  // Whether the attempt is current; its lease is renewed if so.
  bool Renew(const std::string& job_id, int attempt);
  // Whether `worker` (reconnected) still holds the attempt: it runs there and its lease stands
  // (renewed).
  bool Resumes(const std::string& worker, const std::string& job_id, int attempt);
  // Whether a done job's completing attempt is `attempt` (a replay after a lost acknowledgement).
  bool AlreadyFinished(const std::string& job_id, int attempt);
  // The iteration a running job reported last (heartbeats, results), for status and the live
  // state; a grant starts it at 0.
  void Progress(const std::string& job_id, int iteration) { progress_[job_id] = iteration; }
  void ProgressAtLeast(const std::string& job_id, int iteration);
  const std::unordered_map<std::string, int>& progress() const { return progress_; }

  // ---- an attempt's end -------------------------------------------------------------------------

  // Ends a running attempt whose results cannot be believed: failed (transient, so the job is
  // requeued while attempts remain), persisted, and the worker told to stop with the reason.
  void FailUnbelievedAttempt(const std::string& routing_id, const std::string& job_id, int attempt,
                             const std::string& reason, scheduler::TimeMs now);
  void OnFinished(Peer& peer, const farm::Finished& finished, scheduler::TimeMs now);
  void OnFailed(Peer& peer, const farm::Failed& failed, scheduler::TimeMs now);
  void OnHandBack(Peer& peer, const farm::HandBack& hand_back, scheduler::TimeMs now);
  // A job the store cancelled: out of the scheduler, and its worker told to stop.
  void Cancelled(const store::CancelledJob& job);
  // Leases past their deadline: the attempts end as lost (persisted), their workers are told and
  // get no grant until heard from again.
  void ExpireLeases(scheduler::TimeMs now);

  // ---- grants -----------------------------------------------------------------------------------

  // Queued jobs to the connected workers with free slots (none while an end is unpersisted).
  void GrantAll();

 private:
  struct UnpersistedEnd {
    int attempt = 0;
    scheduler::JobPhase phase = scheduler::JobPhase::kQueued;
    store::AttemptOutcome outcome = store::AttemptOutcome::kLost;
    std::string reason;
    scheduler::TimeMs at_ms = 0;
  };

  // The scheduler's JobSpec of a stored job, with its compute level (from its configuration).
  scheduler::JobSpec SpecOf(const std::string& job_id, const store::QueuePosition& position,
                            int max_attempts);
  void AckClosed(const std::string& routing_id, const std::string& job_id, int attempt,
                 bool finished);
  void SendCancelToWorker(const std::string& worker, const std::string& job_id, int attempt,
                          const std::string& reason);
  // A lease lost, failure or hand-back the scheduler decided: persist it. One the store refuses
  // for a passing reason (a full disk) is kept in unpersisted_ends_ and written again later.
  void PersistEnd(const std::string& job_id, int attempt, scheduler::JobPhase phase,
                  store::AttemptOutcome outcome, const std::string& reason, scheduler::TimeMs now);
  // Writes the kept ends again; true when none is left. Until then nothing is granted: the store
  // still calls those jobs running, so a grant would be refused and retried at every tick.
  bool PersistUnpersistedEnds();
  // False when the store refused a grant (the job went back to the queue): stop granting for now.
  bool Grant(Peer& peer);

  const scheduler::Clock& clock_;
  scheduler::TimeMs lease_ms_;
  scheduler::JobScheduler& scheduler_;
  store::StoreWriter& store_;
  PeerTable& peers_;
  ResultIngestion& ingestion_;
  Sender& sender_;

  std::map<std::string, config::ExperimentConfig> configs_by_text_;   // ConfigOfJob's cache
  std::unordered_map<std::string, ExpectedResults> expected_by_job_;  // ExpectedResultsOf's cache
  std::map<std::string, int> iterations_per_job_;                     // IterationsOf's cache
  std::unordered_map<std::string, int> progress_;           // job id -> iteration reported
  std::map<std::string, UnpersistedEnd> unpersisted_ends_;  // by job id
};

}  // namespace gps::server::internal
