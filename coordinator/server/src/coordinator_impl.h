#pragma once

// The coordinator process's internals (private to gps::server), split by concern:
//   coordinator.cc    the process: options, signals, the poll loop, sending, peers, the command
//   admission.h/.cc   ZAP/CURVE admission: the server keys, the ZAP handler, failed handshakes,
//                     the allow-list reload on SIGHUP
//   handlers.cc       the message handlers (hello, heartbeat, results; submit, status, cancel)
//   job_lifecycle.cc  a job attempt's lifecycle: grant, store results, finish, fail, hand back,
//                     lease expiry
//   result_check.h/.cc  what stored results must hold for a job's configuration
//   live_state.cc     the snapshot of workers and leases published to a LiveStateSink
// One thread owns everything (see gps/server/coordinator.h).

#include <cstddef>
#include <deque>
#include <map>
#include <memory>
#include <set>
#include <string>
#include <unordered_map>
#include <vector>
#include <zmq.hpp>

#include "admission.h"
#include "gps/base/status.h"
#include "gps/config/experiment.h"
#include "gps/farm/curve.h"
#include "gps/farm/wire.h"
#include "gps/scheduler/job_scheduler.h"
#include "gps/server/coordinator.h"
#include "gps/server/live_state.h"
#include "gps/store/writer.h"
#include "ingestion.h"
#include "log.h"
#include "peers.h"
#include "result_check.h"
#include "sender.h"

namespace gps::server::internal {

using scheduler::TimeMs;

// Longest name, host or version a worker may give (they go into the log and the store).
inline constexpr std::size_t kMaxPeerText = 200;
// A worker's failure or hand-back reason is kept (log, store) as an excerpt of this many characters.
inline constexpr std::size_t kMaxPeerReason = 1000;
// The loop's time slices (docs/farm-guide.md "How far one coordinator goes"): the inbox is worked
// off for at most kSliceMs before the loop reads the socket again (and answers clients); a group
// commit's budget is ResultIngestion's (ingestion.h).
inline constexpr TimeMs kSliceMs = 20;
// The socket is read for at most this long at a time (reading is cheap: frames are kept as
// received; a drain bounded by one slice left a client's request behind the fair queue's rounds
// of a thousand busy workers for several passes).
inline constexpr TimeMs kDrainMs = 250;

class Coordinator final : public Sender {
 public:
  // `live` (may be null: nothing is published) must outlive the coordinator.
  Coordinator(const CoordinatorOptions& options, std::unique_ptr<store::StoreWriter> results,
              CurveServerKeys curve, LiveStateSink* live = nullptr)
      : options_(options),
        live_(live),
        store_(std::move(results)),
        scheduler_(clock_, SchedulerOptionsFrom(options)),
        socket_(context_, zmq::socket_type::router),
        admission_(std::move(curve), options.allow_path),
        peers_(options.heartbeat_ms),
        ingestion_(
            clock_, *store_, *this,
            [this](const std::string& routing_id, const std::string& job_id, int attempt,
                   const std::string& reason, TimeMs now) {
              FailUnbelievedAttempt(routing_id, job_id, attempt, reason, now);
            },
            options.group_commit_ms, options.max_pending_batches) {}

  // Restores the scheduler from the store, binds, and serves until a stop signal. A failure to
  // start is logged (Logged) and returned.
  Status Run();

  // ---- one pass of the loop, also driven without a socket -------------------------------------
  // tests/fuzz/coordinator_fuzz.cc and tests/server/coordinator_inbox_test.cc run the handlers
  // in-process through these: Receive for each message of their simulated peers, Pass after them,
  // the replies collected in an outbox.

  // One message from the socket, sorted by its body before anything is decoded: client requests
  // (submit, status, cancel), hellos, heartbeats and anything malformed are handled at once;
  // results, finished, failed and hand-backs wait in the inbox, in the order they came, for Pass
  // to work them off in slices (or are dropped unread when the inbox is full).
  void Receive(const std::string& routing_id, std::size_t frame_count, zmq::message_t frame,
               const std::string& user_id);
  // Messages waiting in the inbox, and result messages dropped unread so far.
  std::size_t inbox_size() const { return ingestion_.inbox_size(); }
  std::int64_t dropped_results() const { return ingestion_.dropped_results(); }
  // One received message: `frame_count` frames followed the routing id, `frame` is the first.
  void HandleMessage(const std::string& routing_id, std::size_t frame_count, const void* frame,
                     std::size_t size, const std::string& user_id);
  // After the poll: leases, silent peers, the waiting messages (if `readable`: read into the
  // inbox, see Receive), one slice of the inbox, the group commit, the grants.
  void Pass(TimeMs now, bool readable);
  using Outbox = std::vector<std::pair<std::string, std::string>>;  // (routing id, frame)
  // While set, messages go to `outbox` instead of the socket.
  void SetOutboxForTesting(Outbox* outbox) { outbox_ = outbox; }
  // Once listening on `endpoint` (Run calls it after the bind): publishes the first snapshot and
  // opens the live-state sink, if there is one; its error (logged) if the sink does not open.
  // Pass then publishes at most every kLivePeriodMs (live_state.cc).
  Status StartLiveState(const std::string& endpoint);

 private:
  // ---- the loop (coordinator.cc) ------------------------------------------------------------

  static scheduler::SchedulerOptions SchedulerOptionsFrom(const CoordinatorOptions& o);
  int PollTimeoutMs() const;
  // Reads what waits in the socket for at most kDrainMs; true if it read all of it.
  bool DrainSocket();
  // DrainSocket if anything waits: between the steps of a pass, so that a client's request that
  // came during a slice or a commit does not also wait for the rest of the pass.
  void ReadSocketIfReadable();
  // Handles inbox messages until kSliceMs passed or the group commit is due.
  void ProcessInbox();
  // A Results message of a known worker's current attempt whose iterations are all committed or
  // waiting for the commit (re-sent): acknowledged by the ingestion from its header alone (and
  // the worker heard from). False: handle it in full.
  bool AcknowledgeResent(const std::string& routing_id, const void* frame, std::size_t size);

  // ---- sending (coordinator.cc) -------------------------------------------------------------

  bool SendRaw(const std::string& routing_id, const std::string& bytes);
  bool Send(const std::string& routing_id, farm::Envelope envelope) override;
  void SendCancelToWorker(const std::string& worker, const std::string& job_id, int attempt,
                          const std::string& reason);
  void Refuse(const std::string& routing_id, farm::Error::Code code, const std::string& message);
  static std::string Hex(const std::string& bytes);

  // ---- message handlers (handlers.cc) -------------------------------------------------------

  void Handle(const std::string& routing_id, const farm::Envelope& envelope);
  void OnHello(const std::string& routing_id, const farm::Hello& hello, TimeMs now);
  void OnHeartbeat(Peer& peer, const farm::Heartbeat& heartbeat);
  void OnResults(Peer& peer, const farm::Results& results);
  void OnSubmit(const std::string& routing_id, const farm::SubmitRequest& request, TimeMs now);
  // Iterations per job of an experiment (from the stored configuration; cached by name).
  int IterationsOf(const std::string& sweep, const std::string& experiment,
                   const std::string& job_id);
  void OnStatus(const std::string& routing_id, const farm::StatusRequest& request, TimeMs now);
  void OnCancel(const std::string& routing_id, const farm::CancelRequest& request, TimeMs now);

  // ---- the live state (live_state.cc) -------------------------------------------------------

  // Publishes workers and leases to the sink (if any), at most every kLivePeriodMs.
  void PublishLiveState(TimeMs now);

  // ---- job lifecycle (job_lifecycle.cc) -----------------------------------------------------

  // The resolved configuration of a job, read from the store (StoreReader::JobConfigText) and
  // parsed once per distinct text.
  Status ConfigOfJob(const std::string& job_id, config::ExperimentConfig* out);
  // The scheduler's JobSpec of a stored job, with its compute level (from its configuration).
  scheduler::JobSpec SpecOf(const std::string& job_id, const store::QueuePosition& position,
                            int max_attempts);
  // What every stored iteration of the job must hold (from its configuration; cached by job id,
  // which names the configuration).
  Status ExpectedResultsOf(const std::string& job_id, ExpectedResults* out);
  // Whether a done job's completing attempt is `attempt` (a replay after a lost acknowledgement).
  bool AlreadyFinished(const std::string& job_id, int attempt);
  // Ends a running attempt whose results cannot be believed: failed (transient, so the job is
  // requeued while attempts remain), persisted, and the worker told to stop with the reason.
  void FailUnbelievedAttempt(const std::string& routing_id, const std::string& job_id, int attempt,
                             const std::string& reason, TimeMs now);
  void AckClosed(const std::string& routing_id, const std::string& job_id, int attempt,
                 bool finished);
  void OnFinished(Peer& peer, const farm::Finished& finished, TimeMs now);
  // A lease lost, failure or hand-back the scheduler decided: persist it. One the store refuses
  // for a passing reason (a full disk) is kept in unpersisted_ends_ and written again later.
  void PersistEnd(const std::string& job_id, int attempt, scheduler::JobPhase phase,
                  store::AttemptOutcome outcome, const std::string& reason, TimeMs now);
  // Writes the kept ends again; true when none is left. Until then nothing is granted: the store
  // still calls those jobs running, so a grant would be refused and retried at every tick.
  bool PersistUnpersistedEnds();
  void OnFailed(Peer& peer, const farm::Failed& failed, TimeMs now);
  void OnHandBack(Peer& peer, const farm::HandBack& hand_back, TimeMs now);
  void ExpireLeases(TimeMs now);
  void GrantAll();
  // False when the store refused a grant (the job went back to the queue): stop granting for now.
  bool Grant(Peer& peer);

  struct UnpersistedEnd {
    int attempt = 0;
    scheduler::JobPhase phase = scheduler::JobPhase::kQueued;
    store::AttemptOutcome outcome = store::AttemptOutcome::kLost;
    std::string reason;
    TimeMs at_ms = 0;
  };
  CoordinatorOptions options_;
  LiveStateSink* live_ = nullptr;  // not owned; null: nothing is published
  bool live_open_ = false;         // live_->Open() succeeded: Close() at shutdown
  scheduler::SystemClock clock_;
  std::unique_ptr<store::StoreWriter> store_;
  scheduler::JobScheduler scheduler_;
  std::map<std::string, config::ExperimentConfig> configs_by_text_;  // ConfigOfJob's cache
  zmq::context_t context_{1};
  zmq::socket_t socket_;
  Admission admission_;  // after the context and the socket: closed before them
  std::string user_id_;                                  // ZAP User-Id of the message being handled
  PeerTable peers_;
  ResultIngestion ingestion_;  // acknowledges through this (Sender)
  std::unordered_map<std::string, ExpectedResults> expected_by_job_;  // ExpectedResultsOf's cache
  std::unordered_map<std::string, int> progress_;           // job id -> iteration reported
  std::map<std::string, UnpersistedEnd> unpersisted_ends_;  // by job id
  std::map<std::string, int> iterations_per_job_;
  TimeMs started_ms_ = scheduler::SystemClock().NowMs();
  Outbox* outbox_ = nullptr;
  std::string endpoint_;
  TimeMs live_published_ms_ = 0;
  TimeMs timers_checked_ms_ = 0;        // leases and silent peers, see Pass
};

}  // namespace gps::server::internal
