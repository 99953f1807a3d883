#pragma once

// The coordinator process's internals (private to gps::server), split by owner: each component
// owns its state and is reached through its own header; the Coordinator keeps the loop, the
// socket and the message handlers, and dispatches to them.
//   coordinator.cc      the process: options, signals, the poll loop, sending (it is the
//                       components' Sender), the command
//   handlers.cc         the message handlers (hello, heartbeat, results; submit, status, cancel)
//   live_state.cc       the snapshot of workers and leases published to a LiveStateSink
//   peers.h/.cc         PeerTable: the connected workers by routing id and name, silence, the
//                       compute levels they may be granted
//   admission.h/.cc     Admission: the CURVE server keys, the ZAP handler, failed handshakes,
//                       the allow-list reload on SIGHUP
//   ingestion.h/.cc     ResultIngestion: the inbox, the pending batches and their group commit,
//                       the committed iterations (acknowledging re-sent results)
//   job_lifecycle.h/.cc JobLifecycle: restore, grant, renew, finish, fail, hand back, cancel,
//                       lease expiry, unpersisted ends, the configuration caches
//   sender.h            Sender: how the components reach a peer
//   result_check.h/.cc  what stored results must hold for a job's configuration
// Dependencies go one way: JobLifecycle over PeerTable, ResultIngestion and a Sender;
// ResultIngestion over the store and a Sender (an attempt it must end goes back through a
// callback). One thread owns everything (see gps/server/coordinator.h).

#include <cstddef>
#include <memory>
#include <string>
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
#include "job_lifecycle.h"
#include "log.h"
#include "peers.h"
#include "result_check.h"
#include "sender.h"

namespace gps::server::internal {

using scheduler::TimeMs;

// Longest name, host or version a worker may give (they go into the log and the store).
inline constexpr std::size_t kMaxPeerText = 200;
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
              lifecycle_.FailUnbelievedAttempt(routing_id, job_id, attempt, reason, now);
            },
            options.group_commit_ms, options.max_pending_batches),
        lifecycle_(clock_, options.lease_ms, scheduler_, *store_, peers_, ingestion_, *this) {}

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
  void Refuse(const std::string& routing_id, farm::Error::Code code, const std::string& message);
  static std::string Hex(const std::string& bytes);

  // ---- message handlers (handlers.cc) -------------------------------------------------------

  void Handle(const std::string& routing_id, const farm::Envelope& envelope);
  void OnHello(const std::string& routing_id, const farm::Hello& hello, TimeMs now);
  void OnHeartbeat(Peer& peer, const farm::Heartbeat& heartbeat);
  void OnResults(Peer& peer, const farm::Results& results);
  void OnSubmit(const std::string& routing_id, const farm::SubmitRequest& request, TimeMs now);
  void OnStatus(const std::string& routing_id, const farm::StatusRequest& request, TimeMs now);
  void OnCancel(const std::string& routing_id, const farm::CancelRequest& request, TimeMs now);

  // ---- the live state (live_state.cc) -------------------------------------------------------

  // Publishes workers and leases to the sink (if any), at most every kLivePeriodMs.
  void PublishLiveState(TimeMs now);

  CoordinatorOptions options_;
  LiveStateSink* live_ = nullptr;  // not owned; null: nothing is published
  bool live_open_ = false;         // live_->Open() succeeded: Close() at shutdown
  scheduler::SystemClock clock_;
  std::unique_ptr<store::StoreWriter> store_;
  scheduler::JobScheduler scheduler_;
  zmq::context_t context_{1};
  zmq::socket_t socket_;
  Admission admission_;  // after the context and the socket: closed before them
  std::string user_id_;  // ZAP User-Id of the message being handled
  PeerTable peers_;
  ResultIngestion ingestion_;  // acknowledges through this (Sender)
  JobLifecycle lifecycle_;     // over the scheduler, the store, the peers and the ingestion
  TimeMs started_ms_ = scheduler::SystemClock().NowMs();
  Outbox* outbox_ = nullptr;
  std::string endpoint_;
  TimeMs live_published_ms_ = 0;
  TimeMs timers_checked_ms_ = 0;  // leases and silent peers, see Pass
};

}  // namespace gps::server::internal
