#pragma once

// The coordinator's result ingestion (docs/farm-guide.md, "How far one coordinator goes"): the
// inbox of worker messages waiting to be handled, the result batches waiting for their group
// commit, the commit itself and its cost budget, and the memory of committed iterations that lets
// a re-sent result be acknowledged without being stored again. It writes to the store and tells
// the workers what the store holds (acknowledgements, through a Sender); it owns no socket.

#include <cstddef>
#include <cstdint>
#include <deque>
#include <functional>
#include <optional>
#include <set>
#include <string>
#include <unordered_map>
#include <vector>
#include <zmq.hpp>

#include "gps/scheduler/job_scheduler.h"
#include "gps/store/writer.h"
#include "proto/farm.pb.h"
#include "result_check.h"
#include "sender.h"

namespace gps::server::internal {

// Iterations waiting for the group commit that make it due at once (about 20 kB each at the
// thesis's shape): bounds the memory and the transaction a burst of results makes.
inline constexpr int kMaxPendingIterations = 512;
// A group commit is made due once its measured cost would pass kCommitBudgetMs (from the cost per
// iteration of the commits before it; at least kMinCommitIterations).
inline constexpr double kCommitBudgetMs = 25.0;
inline constexpr int kMinCommitIterations = 16;
// Received worker messages waiting in the inbox, at most: results beyond kMaxInboxBytes are
// dropped unread (their worker sends them again, they are not acknowledged), and any worker
// message beyond kMaxInboxMessages. Client requests, hellos and heartbeats never wait there.
inline constexpr std::size_t kMaxInboxBytes = std::size_t{64} << 20;
inline constexpr std::size_t kMaxInboxMessages = 100'000;
// Jobs whose committed iterations are remembered (for acknowledging re-sent ones at once); the
// memory is forgotten, and re-sent results stored again idempotently, past this.
inline constexpr std::size_t kMaxRememberedJobs = 100'000;

class ResultIngestion {
 public:
  // An attempt whose rows the store refused as invalid (not fenced): the owner ends it.
  using RefuseAttempt =
      std::function<void(const std::string& routing_id, const std::string& job_id, int attempt,
                         const std::string& reason, scheduler::TimeMs now)>;
  // Whether attempt `attempt` of `job_id` is current (and its lease renewed by asking).
  using RenewLease = std::function<bool(const std::string& job_id, int attempt)>;

  // The store, the sender and the clock must outlive the ingestion. A group commit is due once
  // its oldest batch waited `group_commit_ms`; a peer's `max_pending_batches`-th batch commits
  // those before it at once.
  ResultIngestion(const scheduler::Clock& clock, store::StoreWriter& store, Sender& sender,
                  RefuseAttempt refuse, scheduler::TimeMs group_commit_ms, int max_pending_batches)
      : clock_(clock),
        store_(store),
        sender_(sender),
        refuse_(std::move(refuse)),
        group_commit_ms_(group_commit_ms),
        max_pending_batches_(max_pending_batches) {}

  // ---- the inbox ------------------------------------------------------------------------------

  // A received worker message, as libzmq received it (not copied).
  struct Inbound {
    std::string routing_id;
    zmq::message_t frame;
    std::string user_id;
  };
  // Keeps a worker message for later, in the order they came; false if the inbox is full and it
  // is dropped unread (results beyond kMaxInboxBytes, anything beyond kMaxInboxMessages): it is
  // not acknowledged, its worker sends it again. Drops are counted and logged, rate-limited.
  bool Keep(const std::string& routing_id, zmq::message_t frame, const std::string& user_id,
            bool results);
  // The oldest kept message, taken out of the inbox; false if it is empty.
  bool TakeNext(Inbound* out);
  std::size_t inbox_size() const { return inbox_.size(); }
  std::int64_t dropped_results() const { return dropped_results_; }

  // ---- results ----------------------------------------------------------------------------------

  // Whether `iteration` of the attempt is committed (`*committed`) or waiting for the commit.
  bool Accepted(const std::string& job_id, int attempt, int iteration, bool* committed) const;
  // A Results message whose iterations are all committed or waiting for the commit (re-sent),
  // of an attempt `renew` says is current: acknowledged (those waiting after their commit) from
  // the message's header alone (farm::PeekResults), without decoding it. False: nothing was
  // done, the caller handles it in full.
  bool AcknowledgeResent(const std::string& routing_id, const void* frame, std::size_t size,
                         const RenewLease& renew);
  // The decoded results of a current attempt from `routing_id`: its re-sent iterations are
  // acknowledged (at once if committed, after the commit if waiting), the others checked against
  // `expected` and queued for the group commit. Returns the first iteration's problem
  // (RecordProblem) if one cannot be part of the job: then nothing of the message was sent or
  // queued, and the caller ends the attempt. `*last`: the highest iteration queued (0: none).
  std::string Add(const std::string& routing_id, const farm::Results& results,
                  const ExpectedResults& expected, int* last);
  // Whether the waiting batches are due for their group commit: the oldest has waited
  // group_commit_ms, or they hold as many iterations as the commit-cost budget allows.
  bool CommitDue(scheduler::TimeMs now) const;
  // When the waiting batches are due by their age (none waiting: nothing).
  std::optional<scheduler::TimeMs> commit_deadline_ms() const;
  // Commits every waiting batch in one transaction, then acknowledges (never before the commit);
  // fenced batches are answered with a Cancel, invalid ones passed to RefuseAttempt.
  void FlushResults();
  // The attempt of `job_id` ended: its committed iterations are no longer remembered.
  void Forget(const std::string& job_id) { committed_.erase(job_id); }

  // Iterations stored by the commits since `since` (for the throughput status reports).
  std::int64_t StoredSince(scheduler::TimeMs since) const;
  // The same, forgetting the commits before `since` first.
  std::int64_t TakeStoredSince(scheduler::TimeMs since);

 private:
  struct PendingBatch {
    std::string routing_id;
    store::IterationBatch batch;
    std::vector<int> iterations;
  };
  // The iterations of a job's attempt already committed (an acknowledged one re-sent is
  // acknowledged again without being parsed into rows, checked or stored).
  struct CommittedIterations {
    int attempt = 0;
    std::set<int> iterations;
  };
  struct DeferredAck {  // re-sent iterations waiting in pending_: acknowledged after the commit
    std::string routing_id;
    std::string job_id;
    int attempt = 0;
    std::vector<int> iterations;
  };
  struct RateLimit {
    scheduler::TimeMs logged_ms = 0;
    long unlogged = 0;
  };

  const scheduler::Clock& clock_;
  store::StoreWriter& store_;
  Sender& sender_;
  RefuseAttempt refuse_;
  scheduler::TimeMs group_commit_ms_;
  int max_pending_batches_;

  std::deque<Inbound> inbox_;
  std::size_t inbox_bytes_ = 0;
  std::int64_t dropped_results_ = 0;
  RateLimit dropped_log_;

  std::vector<PendingBatch> pending_;
  scheduler::TimeMs pending_since_ms_ = 0;                // when the oldest of pending_ arrived
  int pending_iterations_ = 0;                            // iterations in pending_
  std::unordered_map<std::string, int> pending_by_peer_;  // routing id -> batches in pending_
  std::unordered_map<std::string, CommittedIterations> committed_;       // by job id
  std::unordered_map<std::string, CommittedIterations> pending_by_job_;  // iterations in pending_
  std::vector<DeferredAck> deferred_acks_;
  std::deque<std::pair<scheduler::TimeMs, int>> ingested_;  // (commit time, iterations stored)
  double commit_ms_per_iteration_ = 0;  // measured, smoothed; 0 before the first commit
  int commit_cap_ = kMaxPendingIterations;
};

}  // namespace gps::server::internal
