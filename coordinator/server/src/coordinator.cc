// The coordinator process: options, signals, the poll loop and sending (its command line is
// app/'s). The message handlers and the components they dispatch to (peers, admission, result
// ingestion, the job lifecycle) are beside it (coordinator_impl.h lists the files).

#include "gps/server/coordinator.h"

#include <sys/resource.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <fstream>
#include <limits>

#include "coordinator_impl.h"
#include "gps/base/hash.h"
#include "gps/base/log.h"
#include "gps/config/sweep.h"
#include "gps/farm/poll.h"

namespace gps::server {

namespace {

std::atomic<int> g_stop_signal{0};
std::atomic<bool> g_reload_signal{false};  // SIGHUP: re-read the CURVE allow-list
// C linkage puts the name in the global symbol table despite the unnamed namespace: keep it unique.
extern "C" void GpsServerOnStopSignal(int signal) { g_stop_signal.store(signal); }
extern "C" void GpsServerOnReloadSignal(int) { g_reload_signal.store(true); }

}  // namespace

namespace internal {

std::shared_ptr<spdlog::logger> Log() {
  static const std::shared_ptr<spdlog::logger> logger = ProcessLogger("coord");
  return logger;
}

Status Logged(Status status) {
  Log()->error("{}", status.message());
  return status;
}

Status Coordinator::Run() {
  if (const Status s = lifecycle_.Restore(); !s.ok()) {
    return Logged(Status::InvalidArgument("cannot read the active jobs: " + s.ToString()));
  }
  Log()->info("store {}: {} queued and {} running jobs restored", options_.db_path,
              scheduler_.queued_count(), scheduler_.running_count());

  socket_.set(zmq::sockopt::router_mandatory, 1);
  socket_.set(zmq::sockopt::linger, 0);
  socket_.set(zmq::sockopt::rcvhwm, 10'000);
  socket_.set(zmq::sockopt::maxmsgsize, options_.max_message_bytes);
  // Dead connections are closed, see
  // docs/farm-guide.md "Across hosts: timeouts and what a network fault costs".
  // A peer whose host crashed or lost its power never sends a FIN, and a connection the
  // coordinator sends nothing on never fails in TCP either, so without this it stayed open for
  // as long as the coordinator ran (a descriptor and a libzmq pipe per crashed host). libzmq pings
  // every heartbeat (ZMTP PING, answered by the peer's libzmq thread itself, however busy its
  // application) and closes a connection from which nothing has come for one lease.
  const auto as_int = [](std::int64_t ms) {
    return static_cast<int>(std::min<std::int64_t>(ms, std::numeric_limits<int>::max()));
  };
  socket_.set(zmq::sockopt::heartbeat_ivl, as_int(options_.heartbeat_ms));
  socket_.set(zmq::sockopt::heartbeat_timeout, as_int(options_.lease_ms));
  try {
    admission_.Secure(context_, socket_);  // CURVE only; before the bind
    socket_.bind(options_.bind);
  } catch (const zmq::error_t& e) {
    return Logged(Status::InvalidArgument("cannot bind " + options_.bind + ": " + e.what()));
  }
  const std::string endpoint = socket_.get(zmq::sockopt::last_endpoint);
  Log()->info("coordinator listening on {} (protocol version {}, lease {} ms)", endpoint,
              farm::kProtocolVersion, options_.lease_ms);
  if (admission_.enabled()) {
    Log()->info("CURVE on: server public key {}; {} admitted client keys from {}",
                admission_.public_key(), admission_.admitted_count(), options_.allow_path);
  }
  if (!options_.endpoint_file.empty()) {
    const std::string tmp = options_.endpoint_file + ".tmp";
    {
      std::ofstream f(tmp, std::ios::trunc);
      f << endpoint << '\n';
    }
    std::rename(tmp.c_str(), options_.endpoint_file.c_str());
  }
  if (const Status s = StartLiveState(endpoint); !s.ok()) return s;

  std::vector<zmq::pollitem_t> items = {{socket_.handle(), 0, ZMQ_POLLIN, 0}};
  admission_.AddPollItems(&items);  // CURVE: the ZAP handler's socket, the handshake watch
  while (g_stop_signal.load() == 0) {
    farm::PollIgnoringSignals(items, std::chrono::milliseconds(PollTimeoutMs()));
    if (g_reload_signal.exchange(false)) admission_.ReloadAllowList();
    const TimeMs now = clock_.NowMs();
    if (items.size() > 1 && (items[1].revents & ZMQ_POLLIN)) admission_.ServeZap(now);
    if (items.size() > 2 && (items[2].revents & ZMQ_POLLIN)) admission_.LogFailedHandshakes(now);
    Pass(now, (items[0].revents & ZMQ_POLLIN) != 0);
  }
  ingestion_.FlushResults();
  if (live_open_) live_->Close();
  Log()->info("stopping on signal {}; the store is consistent", g_stop_signal.load());
  return Status::Ok();
}

void Coordinator::Pass(TimeMs now, bool readable) {
  // The socket first, so that leases and peers are judged on what has arrived. While messages
  // are left unread (overload), a lease or a peer could look silent only because its messages
  // wait there: leases and peers are then checked once a quarter lease only (docs/farm-guide.md,
  // "How far one coordinator goes").
  const bool drained = !readable || DrainSocket();
  if (drained || now - timers_checked_ms_ >= options_.lease_ms / 4) {
    timers_checked_ms_ = now;
    lifecycle_.ExpireLeases(now);
    peers_.DropSilent(now);
  }
  ProcessInbox();
  ReadSocketIfReadable();
  if (ingestion_.CommitDue(clock_.NowMs())) {
    ingestion_.FlushResults();
    ReadSocketIfReadable();
  }
  lifecycle_.GrantAll();
  PublishLiveState(now);
}

void Coordinator::ReadSocketIfReadable() {
  if (outbox_ != nullptr) return;  // in-process tests: the socket is never bound
  if (socket_.get(zmq::sockopt::events) & ZMQ_POLLIN) DrainSocket();
}

scheduler::SchedulerOptions Coordinator::SchedulerOptionsFrom(const CoordinatorOptions& o) {
  scheduler::SchedulerOptions s;
  s.lease_ms = o.lease_ms;
  return s;
}

int Coordinator::PollTimeoutMs() const {
  // Never infinite (zguide): the next lease deadline or a short tick for peer bookkeeping.
  // Messages waiting in the inbox: a look at the socket between slices, then the next slice.
  if (ingestion_.inbox_size() > 0) return 0;
  TimeMs timeout = 200;
  const TimeMs now = clock_.NowMs();
  if (const auto deadline = scheduler_.next_deadline_ms()) {
    timeout = std::clamp<TimeMs>(*deadline - now + 1, 0, timeout);
  }
  if (const auto due = ingestion_.commit_deadline_ms()) {
    timeout = std::clamp<TimeMs>(*due - now, 0, timeout);
  }
  return static_cast<int>(timeout);
}

bool Coordinator::SendRaw(const std::string& routing_id, const std::string& bytes) {
  if (outbox_ != nullptr) {
    outbox_->emplace_back(routing_id, bytes);
    return true;
  }
  try {
    socket_.send(zmq::buffer(routing_id), zmq::send_flags::sndmore | zmq::send_flags::dontwait);
    if (!socket_.send(zmq::buffer(bytes), zmq::send_flags::dontwait)) {
      Log()->warn("send to peer {} would block; dropped", Hex(routing_id));
      return false;
    }
    return true;
  } catch (const zmq::error_t& e) {
    // router_mandatory: the peer's connection is gone (EHOSTUNREACH).
    Log()->warn("cannot send to peer {}: {}", Hex(routing_id), e.what());
    peers_.Forget(routing_id);
    return false;
  }
}

bool Coordinator::Send(const std::string& routing_id, farm::Envelope envelope) {
  return SendRaw(routing_id, farm::Encode(std::move(envelope)));
}

void Coordinator::Refuse(const std::string& routing_id, farm::Error::Code code,
                         const std::string& message) {
  Log()->warn("refused message from peer {}: {}", Hex(routing_id), message);
  SendRaw(routing_id, farm::EncodeError(code, message));
}

std::string Coordinator::Hex(const std::string& bytes) {
  static const char* digits = "0123456789abcdef";
  std::string out;
  for (unsigned char c : bytes) {
    out += digits[c >> 4];
    out += digits[c & 15];
  }
  return out;
}

bool Coordinator::DrainSocket() {
  // What waits is read first (reading costs microseconds; handling results costs a millisecond
  // each): a client's request then waits for at most one slice of the inbox and one commit, not
  // behind a message of every busy worker as libzmq's fair queue would have it. Bounded in time,
  // so that a flood cannot hold the loop in here.
  const TimeMs start = clock_.NowMs();
  for (std::size_t read = 0;; ++read) {
    if (read % 64 == 63 && clock_.NowMs() - start >= kDrainMs) return false;
    std::vector<zmq::message_t> frames;
    std::size_t parts = 0;
    // The routing id and one envelope; any further frames are dropped unread.
    if (!farm::ReceiveMultipart(socket_, frames, 2, &parts)) return true;
    // With CURVE every message carries the name its key was admitted under (ZAP User-Id).
    std::string user_id;
    if (admission_.enabled() && frames.size() == 2) {
      try {
        user_id = frames[1].gets("User-Id");
      } catch (const zmq::error_t&) {
        // libzmq sets no property for an empty user id; our ZAP handler never gives one.
      }
    }
    Receive(frames[0].to_string(), parts - 1,
            frames.size() >= 2 ? std::move(frames[1]) : zmq::message_t(), user_id);
  }
}

void Coordinator::Receive(const std::string& routing_id, std::size_t frame_count,
                          zmq::message_t frame, const std::string& user_id) {
  const farm::Envelope::BodyCase body =
      frame_count == 1 ? farm::PeekBody(frame.data(), frame.size()) : farm::Envelope::BODY_NOT_SET;
  switch (body) {
    case farm::Envelope::kResults:
    case farm::Envelope::kFinished:
    case farm::Envelope::kFailed:
    case farm::Envelope::kHandBack: break;
    default:
      // Clients' requests, hellos (so that the peer's later messages find it known) and
      // heartbeats (they renew leases: a live worker's lease must not expire while its messages
      // wait), and whatever is refused.
      HandleMessage(routing_id, frame_count, frame.data(), frame.size(), user_id);
      return;
  }
  // Kept for ProcessInbox, or dropped unread when the inbox is full (ResultIngestion::Keep).
  ingestion_.Keep(routing_id, std::move(frame), user_id, body == farm::Envelope::kResults);
}

void Coordinator::ProcessInbox() {
  const TimeMs start = clock_.NowMs();
  while (ingestion_.inbox_size() > 0) {
    const TimeMs now = clock_.NowMs();
    if (now - start >= kSliceMs) return;
    // A backlog is worked off in slices of one group commit: results are stored and acknowledged
    // while the rest waits. Handling all of it first would let the acknowledgements fall behind
    // the workers' resend timer, and their resends would grow the backlog further.
    if (options_.group_commit_ms > 0 && ingestion_.CommitDue(now)) return;
    ResultIngestion::Inbound next;
    ingestion_.TakeNext(&next);
    if (AcknowledgeResent(next.routing_id, next.frame.data(), next.frame.size())) continue;
    HandleMessage(next.routing_id, 1, next.frame.data(), next.frame.size(), next.user_id);
  }
}

void Coordinator::HandleMessage(const std::string& routing_id, std::size_t frame_count,
                                const void* frame, std::size_t size, const std::string& user_id) {
  if (frame_count != 1) {
    Refuse(routing_id, farm::Error::MALFORMED,
           "malformed message: expected 1 frame, got " + std::to_string(frame_count));
    return;
  }
  farm::Envelope envelope;
  const farm::DecodeResult decoded = farm::Decode(frame, size, &envelope);
  if (!decoded.ok) {
    Refuse(routing_id, decoded.code, decoded.message);
    return;
  }
  user_id_ = user_id;
  try {
    Handle(routing_id, envelope);
  } catch (const std::exception& e) {
    // Library code never catches; the loop's top does, so one bad message cannot stop the farm.
    Log()->error("internal error handling {} from peer {}: {}", farm::BodyName(envelope),
                 Hex(routing_id), e.what());
    SendRaw(routing_id, farm::EncodeError(farm::Error::INTERNAL, e.what()));
  }
}

}  // namespace internal

using internal::Coordinator;
using internal::CurveServerKeys;
using internal::LoadAdmission;
using internal::Log;
using internal::Logged;

bool CoordinatorOptions::IsValid(std::string* why) const {
  if (db_path.empty())
    *why = "--db: a store path is required";
  else if (lease_ms < 100)
    *why = "--lease-ms: must be >= 100";
  else if (heartbeat_ms < 10 || heartbeat_ms * 3 > lease_ms)
    *why = "--heartbeat-ms: must be >= 10 and at most a third of the lease";
  else if (max_attempts < 1)
    *why = "--max-attempts: must be >= 1";
  else if (max_message_bytes < 4096)
    *why = "--max-message-bytes: must be >= 4096";
  else if (max_pending_batches < 1)
    *why = "--max-pending-batches: must be >= 1";
  else if (group_commit_ms < 0 || group_commit_ms * 3 > lease_ms)
    *why = "--group-commit-ms: must be >= 0 and at most a third of the lease";
  else if (curve_secret_file.empty() != allow_path.empty())
    *why =
        "CURVE needs both --curve-secret (the coordinator's key pair) and --allow (the admitted "
        "public keys): a CURVE server without an allow-list would authenticate nobody";
  else
    return true;
  return false;
}

std::string StoredConfigText(const config::ExperimentConfig& config) {
  return config::ResolvedConfigText(config);
}

Status ParseStoredConfigText(const std::string& text, config::ExperimentConfig* out) {
  return config::ParseResolvedConfigText(text, "stored configuration", out);
}

std::string ConfigHash(const config::ExperimentConfig& config) {
  return Blake2b128Hex(config::CanonicalText(config));
}

namespace {

// Every worker and client connection is a descriptor: the usual soft limit of 1,024 ends a farm
// of about a thousand workers (libzmq then refuses connections), so the soft limit is raised to
// the hard one (docs/farm-guide.md, "How far one coordinator goes").
void RaiseDescriptorLimit() {
  constexpr rlim_t kWanted = 4'096;  // a thousand workers, their clients, the store, headroom
  rlimit limit{};
  if (getrlimit(RLIMIT_NOFILE, &limit) != 0) return;
  const rlim_t before = limit.rlim_cur;
  if (limit.rlim_cur < limit.rlim_max) {
    limit.rlim_cur = limit.rlim_max;
    if (setrlimit(RLIMIT_NOFILE, &limit) != 0) limit.rlim_cur = before;
  }
  if (limit.rlim_cur < kWanted) {
    Log()->warn(
        "open files limit {} (hard limit {}): about that many workers and clients can "
        "connect at once; raise the hard limit (ulimit -Hn, LimitNOFILE=) for a larger "
        "farm",
        limit.rlim_cur, limit.rlim_max);
  } else if (limit.rlim_cur != before) {
    Log()->info("open files limit raised from {} to {}", before, limit.rlim_cur);
  }
}

}  // namespace

Status RunCoordinator(const CoordinatorOptions& options, LiveStateSink* live) {
  std::string why;
  if (!options.IsValid(&why)) {
    return Logged(Status::InvalidArgument(why));
  }
  RaiseDescriptorLimit();
  CurveServerKeys curve;
  if (const Status s = LoadAdmission(options, &curve); !s.ok()) {
    return Logged(Status::InvalidArgument(s.message()));
  }
  std::unique_ptr<store::StoreWriter> results;
  if (const Status s = store::StoreWriter::Open(options.db_path, {}, &results); !s.ok()) {
    return Logged(
        Status::InvalidArgument("cannot open the store " + options.db_path + ": " + s.ToString()));
  }
  g_stop_signal.store(0);
  std::signal(SIGINT, GpsServerOnStopSignal);
  std::signal(SIGTERM, GpsServerOnStopSignal);
  g_reload_signal.store(false);
  std::signal(SIGHUP, GpsServerOnReloadSignal);
  Coordinator coordinator(options, std::move(results), std::move(curve), live);
  return coordinator.Run();
}

}  // namespace gps::server
