#include "gps/server/coordinator.h"

#include <CLI/CLI.hpp>
#include <sodium.h>
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>
#include <sqlite3.h>

#include <atomic>
#include <cerrno>
#include <chrono>
#include <csignal>
#include <cstdlib>
#include <cstdio>
#include <deque>
#include <fstream>
#include <map>
#include <memory>
#include <optional>
#include <sstream>
#include <unordered_map>
#include <vector>
#include <zmq.hpp>

#include "gps/client/curve.h"
#include "gps/client/poll.h"
#include "gps/client/wire.h"
#include "gps/config/experiment.h"
#include "gps/config/sweep.h"
#include "gps/scheduler/job_scheduler.h"
#include "gps/store/results_store.h"

namespace gps::server {

namespace {

using client::PollIgnoringSignals;

using scheduler::TimeMs;

std::atomic<int> g_stop_signal{0};
std::atomic<bool> g_reload_signal{false};  // SIGHUP: re-read the CURVE allow-list
// C linkage puts the name in the global symbol table despite the unnamed namespace: keep it unique.
extern "C" void GpsServerOnStopSignal(int signal) { g_stop_signal.store(signal); }
extern "C" void GpsServerOnReloadSignal(int) { g_reload_signal.store(true); }

std::shared_ptr<spdlog::logger> Log() {
  static std::shared_ptr<spdlog::logger> logger = [] {
    auto l = spdlog::stderr_color_mt("coord");
    l->set_pattern("%Y-%m-%dT%H:%M:%S.%e [%n] %l: %v");
    l->flush_on(spdlog::level::info);
    if (const char* level = std::getenv("GPSFARM_LOG")) l->set_level(spdlog::level::from_str(level));
    return l;
  }();
  return logger;
}

// Mean of the finite values; NaN if there are none (the store keeps one value where the report has
// one per condition; the per-condition values travel in the wire message).
double MeanOf(const google::protobuf::RepeatedField<double>& values) {
  double sum = 0;
  int n = 0;
  for (double v : values) {
    if (std::isfinite(v)) {
      sum += v;
      ++n;
    }
  }
  return n == 0 ? std::nan("") : sum / n;
}

std::vector<double> ToVector(const google::protobuf::RepeatedField<double>& values) {
  return std::vector<double>(values.begin(), values.end());
}

// The wire's IterationResult as the store's row (docs/store-schema.md).
store::IterationRecord ToRecord(const farm::IterationResult& r) {
  store::IterationRecord record;
  record.iteration = r.iteration();
  record.sampler = r.sampler();
  record.anchor = r.anchor();
  record.sample_cost = ToVector(r.sample_cost());
  record.sample_unstable = r.sample_unstable();
  record.policy_cost = ToVector(r.policy_cost());
  record.policy_unstable = r.policy_unstable();
  record.test_cost = ToVector(r.test_cost());
  record.test_unstable = r.test_unstable();
  record.demonstration_cost = r.demonstration_cost();
  record.step_mult = MeanOf(r.step_mult());
  record.predicted_improvement = MeanOf(r.predicted_improvement());
  record.actual_improvement = MeanOf(r.actual_improvement());
  // One row per condition; a shorter optional array (an older worker) leaves the field unknown.
  record.conditions.resize(static_cast<size_t>(r.epsilon_size()));
  for (int c = 0; c < r.epsilon_size(); ++c) {
    store::ConditionRecord& cr = record.conditions[static_cast<size_t>(c)];
    auto real = [c](const google::protobuf::RepeatedField<double>& v) {
      return c < v.size() ? v[c] : std::nan("");
    };
    auto count = [c](const google::protobuf::RepeatedField<std::int32_t>& v) -> std::optional<int> {
      if (c < v.size()) return v[c];
      return std::nullopt;
    };
    cr.epsilon = r.epsilon(c);
    cr.eta = real(r.eta());
    cr.kl = real(r.kl());
    cr.step_mult = real(r.step_mult());
    cr.predicted_improvement = real(r.predicted_improvement());
    cr.actual_improvement = real(r.actual_improvement());
    cr.predicted_cost = real(r.predicted_cost());
    if (c < r.dual_converged_size()) cr.dual_converged = r.dual_converged(c);
    cr.dual_iterations = count(r.dual_iterations());
    cr.pd_fixes = count(r.pd_fixes());
    cr.dynamics_repairs = count(r.dynamics_repairs());
    if (c < r.c_step_status_size()) cr.c_step_status = r.c_step_status(c);
  }
  record.s_step = r.s_step();
  if (r.has_s_step_loss_before()) record.s_step_loss_before = r.s_step_loss_before();
  if (r.has_s_step_loss_after()) record.s_step_loss_after = r.s_step_loss_after();
  double total = 0;
  for (const farm::PhaseSeconds& p : r.seconds()) {
    record.phase_seconds.emplace_back(p.phase(), p.seconds());
    total += p.seconds();
  }
  record.seconds_total = total;
  auto add_curves = [&record](store::TrajectoryKind kind,
                              const google::protobuf::RepeatedPtrField<farm::DistanceCurve>& curves) {
    for (int i = 0; i < curves.size(); ++i) {
      store::DistanceCurve curve;
      curve.kind = kind;
      curve.index = i;
      curve.distances_m.assign(curves[i].distance_m().begin(), curves[i].distance_m().end());
      record.distances.push_back(std::move(curve));
    }
  };
  add_curves(store::TrajectoryKind::kSample, r.sample_distance());
  add_curves(store::TrajectoryKind::kPolicy, r.policy_distance());
  add_curves(store::TrajectoryKind::kTest, r.test_distance());
  return record;
}

// The coordinator's CURVE configuration: its own key pair and the admitted public keys.
struct CurveServerKeys {
  client::CurveKeyPair own;
  std::vector<client::AllowedKey> allowed;
  bool enabled() const { return !own.secret_key.empty(); }
};

// The ZAP handler (ZeroMQ RFC 27) of a CURVE ROUTER: answers libzmq's authentication requests on
// inproc://zeromq.zap.01, admitting only allow-listed client keys. Without a handler libzmq would
// accept every client that knows the server's public key, i.e. authenticate nobody. Polled by the
// coordinator's loop (no thread of its own); refusals are logged with the key, rate-limited per
// key because a refused peer keeps retrying.
class ZapHandler {
 public:
  static constexpr const char* kEndpoint = "inproc://zeromq.zap.01";

  ZapHandler(zmq::context_t& context, const std::vector<client::AllowedKey>& allowed)
      : socket_(context, zmq::socket_type::rep) {
    Admit(allowed);
    socket_.set(zmq::sockopt::linger, 0);
    socket_.bind(kEndpoint);  // before any CURVE server socket binds (RFC 27)
  }

  // Replaces the admitted keys (SIGHUP). Only handshakes after this see the new list: a peer
  // already connected keeps its connection until it reconnects.
  void Admit(const std::vector<client::AllowedKey>& allowed) {
    names_.clear();
    for (const client::AllowedKey& key : allowed) {
      std::string binary(32, '\0');
      zmq_z85_decode(reinterpret_cast<std::uint8_t*>(binary.data()), key.public_key.c_str());
      names_.emplace(std::move(binary), key.name);
    }
  }

  zmq::socket_t& socket() { return socket_; }
  std::size_t admitted_count() const { return names_.size(); }

  // Answers every waiting request.
  void Serve(TimeMs now) {
    while (true) {
      std::vector<zmq::message_t> frames;
      zmq::message_t frame;
      if (!socket_.recv(frame, zmq::recv_flags::dontwait)) return;
      frames.push_back(std::move(frame));
      while (frames.back().more()) {
        zmq::message_t part;
        if (!socket_.recv(part, zmq::recv_flags::none)) break;
        frames.push_back(std::move(part));
      }
      Answer(frames, now);
    }
  }

 private:
  // Request: version, request id, domain, address, routing id, mechanism, credentials...
  // Reply: version, request id, status code, status text, user id, metadata.
  void Answer(const std::vector<zmq::message_t>& frames, TimeMs now) {
    const std::string request_id = frames.size() > 1 ? frames[1].to_string() : std::string();
    if (frames.size() < 6 || frames[0].to_string() != "1.0") {
      Log()->error("ZAP: malformed authentication request ({} frames) refused", frames.size());
      Reply(request_id, "500", "malformed ZAP request", "");
      return;
    }
    const std::string address = frames[3].to_string();
    const std::string mechanism = frames[5].to_string();
    if (mechanism != "CURVE" || frames.size() < 7 || frames[6].size() != 32) {
      Log()->warn("refused a {} connection from {}: this coordinator admits CURVE clients only",
                  mechanism, address);
      Reply(request_id, "400", "CURVE required", "");
      return;
    }
    const std::string key = frames[6].to_string();
    auto it = names_.find(key);
    if (it != names_.end()) {
      Log()->debug("ZAP: admitted key '{}' from {}", it->second, address);
      Reply(request_id, "200", "OK", it->second);
      return;
    }
    char z85[client::kZ85KeyLength + 1] = {};
    zmq_z85_encode(z85, reinterpret_cast<const std::uint8_t*>(key.data()), key.size());
    Refusals& r = refusals_[z85];
    if (r.logged_ms == 0 || now - r.logged_ms >= kRefusalLogPeriodMs) {
      const std::string since =
          r.unlogged == 0
              ? std::string()
              : " (" + std::to_string(r.unlogged) + " more attempts since the last log line)";
      Log()->warn("refused CURVE key {} from {}: not on the --allow list{}", z85, address, since);
      r.logged_ms = now;
      r.unlogged = 0;
    } else {
      ++r.unlogged;
    }
    Reply(request_id, "400", "public key not on the allow-list", "");
  }

  void Reply(const std::string& request_id, const char* code, const char* text,
             const std::string& user_id) {
    socket_.send(zmq::str_buffer("1.0"), zmq::send_flags::sndmore);
    socket_.send(zmq::buffer(request_id), zmq::send_flags::sndmore);
    socket_.send(zmq::buffer(std::string_view(code)), zmq::send_flags::sndmore);
    socket_.send(zmq::buffer(std::string_view(text)), zmq::send_flags::sndmore);
    socket_.send(zmq::buffer(user_id), zmq::send_flags::sndmore);
    socket_.send(zmq::str_buffer(""), zmq::send_flags::none);
  }

  static constexpr TimeMs kRefusalLogPeriodMs = 10'000;
  struct Refusals {
    TimeMs logged_ms = 0;
    long unlogged = 0;
  };

  zmq::socket_t socket_;
  std::unordered_map<std::string, std::string> names_;  // 32-byte public key -> name
  std::unordered_map<std::string, Refusals> refusals_;  // by Z85 key
};

// A connected worker (keyed by the ROUTER routing id of its current connection).
struct Peer {
  std::string routing_id;
  std::string name;
  std::string host;
  std::string key_name;  // the ZAP User-Id of its connection (CURVE), else empty
  int slots = 0;
  bool draining = false;
  TimeMs last_seen_ms = 0;
};

// Read-only lookups the store's API does not offer (the configuration text of a job), on a second
// connection (WAL readers never block the writer). See the report: a ResultsStore call would be
// better.
class ConfigLookup {
 public:
  explicit ConfigLookup(const std::string& path) {
    const std::string uri = "file:" + path + "?mode=ro";
    if (sqlite3_open_v2(uri.c_str(), &db_, SQLITE_OPEN_READONLY | SQLITE_OPEN_URI, nullptr) !=
        SQLITE_OK) {
      db_ = nullptr;
    }
    if (db_ != nullptr) sqlite3_busy_timeout(db_, 5000);
  }
  ~ConfigLookup() {
    if (statement_ != nullptr) sqlite3_finalize(statement_);
    if (db_ != nullptr) sqlite3_close(db_);
  }
  ConfigLookup(const ConfigLookup&) = delete;
  ConfigLookup& operator=(const ConfigLookup&) = delete;

  // The resolved configuration of a job, or nullopt with the reason in `why`.
  std::optional<config::ExperimentConfig> ForJob(const std::string& job_id, std::string* why) {
    if (db_ == nullptr) {
      *why = "cannot open the store read-only";
      return std::nullopt;
    }
    if (statement_ == nullptr &&
        sqlite3_prepare_v2(db_,
                           "SELECT e.config_text FROM jobs j JOIN experiments e "
                           "ON e.experiment_id = j.experiment_id WHERE j.job_hex = ?1",
                           -1, &statement_, nullptr) != SQLITE_OK) {
      *why = sqlite3_errmsg(db_);
      statement_ = nullptr;
      return std::nullopt;
    }
    sqlite3_reset(statement_);
    sqlite3_bind_text(statement_, 1, job_id.c_str(), -1, SQLITE_TRANSIENT);
    std::optional<config::ExperimentConfig> result;
    if (sqlite3_step(statement_) == SQLITE_ROW) {
      const std::string text(reinterpret_cast<const char*>(sqlite3_column_text(statement_, 0)),
                             static_cast<std::size_t>(sqlite3_column_bytes(statement_, 0)));
      auto cached = by_text_.find(text);
      if (cached == by_text_.end()) {
        try {
          cached = by_text_.emplace(text, ParseStoredConfigText(text)).first;
        } catch (const std::exception& e) {
          *why = std::string("stored configuration does not parse: ") + e.what();
        }
      }
      if (cached != by_text_.end()) result = cached->second;
    } else {
      *why = "job not in the store";
    }
    sqlite3_reset(statement_);
    return result;
  }

 private:
  sqlite3* db_ = nullptr;
  sqlite3_stmt* statement_ = nullptr;
  std::map<std::string, config::ExperimentConfig> by_text_;
};

class Coordinator {
 public:
  Coordinator(const CoordinatorOptions& options, std::unique_ptr<store::ResultsStore> results,
              CurveServerKeys curve)
      : options_(options),
        curve_(std::move(curve)),
        store_(std::move(results)),
        scheduler_(clock_, SchedulerOptionsFrom(options)),
        configs_(options.db_path),
        socket_(context_, zmq::socket_type::router) {}

  // Restores the scheduler from the store, binds, and serves until a stop signal.
  int Run() {
    std::vector<store::ActiveJob> active;
    if (const store::Status s = store_->ActiveJobs(&active); !s.ok()) {
      Log()->error("cannot read the active jobs: {}", s.ToString());
      return kExitUsage;
    }
    std::vector<scheduler::RestoredJob> restored;
    for (const store::ActiveJob& job : active) {
      scheduler::RestoredJob r;
      r.spec.job_id = job.job_id;
      r.spec.key = {job.position.sweep_seq, job.position.experiment_seq, job.position.seed};
      r.spec.max_attempts = job.max_attempts;
      r.phase = job.state == store::JobState::kRunning ? scheduler::JobPhase::kRunning
                                                       : scheduler::JobPhase::kQueued;
      r.current_attempt = job.current_attempt;
      r.attempts_used = job.attempts_used;
      r.worker = job.worker;
      restored.push_back(std::move(r));
    }
    scheduler_.Restore(restored);
    Log()->info("store {}: {} queued and {} running jobs restored", options_.db_path,
                scheduler_.queued_count(), scheduler_.running_count());

    socket_.set(zmq::sockopt::router_mandatory, 1);
    socket_.set(zmq::sockopt::linger, 0);
    socket_.set(zmq::sockopt::rcvhwm, 10'000);
    socket_.set(zmq::sockopt::maxmsgsize, int64_t{64} << 20);
    try {
      if (curve_.enabled()) {
        zap_ = std::make_unique<ZapHandler>(context_, curve_.allowed);  // before the ROUTER binds
        handshakes_ = std::make_unique<client::HandshakeWatch>(context_.handle(), socket_.handle());
        socket_.set(zmq::sockopt::curve_server, 1);
        socket_.set(zmq::sockopt::curve_secretkey, curve_.own.secret_key);
        socket_.set(zmq::sockopt::zap_domain, "gpsfarm");
      }
      socket_.bind(options_.bind);
    } catch (const zmq::error_t& e) {
      Log()->error("cannot bind {}: {}", options_.bind, e.what());
      return kExitUsage;
    }
    const std::string endpoint = socket_.get(zmq::sockopt::last_endpoint);
    Log()->info("coordinator listening on {} (protocol version {}, lease {} ms)", endpoint,
                client::kProtocolVersion, options_.lease_ms);
    if (curve_.enabled()) {
      Log()->info("CURVE on: server public key {}; {} admitted client keys from {}",
                  curve_.own.public_key, zap_->admitted_count(), options_.allow_path);
    }
    if (!options_.endpoint_file.empty()) {
      const std::string tmp = options_.endpoint_file + ".tmp";
      {
        std::ofstream f(tmp, std::ios::trunc);
        f << endpoint << '\n';
      }
      std::rename(tmp.c_str(), options_.endpoint_file.c_str());
    }

    std::vector<zmq::pollitem_t> items = {{socket_.handle(), 0, ZMQ_POLLIN, 0}};
    if (zap_) {
      items.push_back({zap_->socket().handle(), 0, ZMQ_POLLIN, 0});
      items.push_back({handshakes_->handle(), 0, ZMQ_POLLIN, 0});
    }
    while (g_stop_signal.load() == 0) {
      PollIgnoringSignals(items, std::chrono::milliseconds(PollTimeoutMs()));
      if (g_reload_signal.exchange(false)) ReloadAllowList();
      const TimeMs now = clock_.NowMs();
      if (zap_ && (items[1].revents & ZMQ_POLLIN)) zap_->Serve(now);
      if (zap_ && (items[2].revents & ZMQ_POLLIN)) LogFailedHandshakes(now);
      ExpireLeases(now);
      DropSilentPeers(now);
      if (items[0].revents & ZMQ_POLLIN) DrainSocket();
      FlushResults();
      GrantAll();
    }
    FlushResults();
    Log()->info("stopping on signal {}; the store is consistent", g_stop_signal.load());
    return kExitOk;
  }

 private:
  static scheduler::SchedulerOptions SchedulerOptionsFrom(const CoordinatorOptions& o) {
    scheduler::SchedulerOptions s;
    s.lease_ms = o.lease_ms;
    return s;
  }

  int PollTimeoutMs() const {
    // Never infinite (zguide): the next lease deadline or a short tick for peer bookkeeping.
    TimeMs timeout = 200;
    if (const auto deadline = scheduler_.next_deadline_ms()) {
      timeout = std::clamp<TimeMs>(*deadline - clock_.NowMs() + 1, 0, timeout);
    }
    return static_cast<int>(timeout);
  }

  // ---- sending ------------------------------------------------------------------------------

  bool SendRaw(const std::string& routing_id, const std::string& bytes) {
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
      ForgetPeer(routing_id);
      return false;
    }
  }
  bool Send(const std::string& routing_id, farm::Envelope envelope) {
    return SendRaw(routing_id, client::Encode(std::move(envelope)));
  }
  void SendCancel(const std::string& routing_id, const std::string& job_id, int attempt,
                  const std::string& reason) {
    farm::Envelope e;
    e.mutable_cancel()->set_job_id(job_id);
    e.mutable_cancel()->set_attempt(attempt);
    e.mutable_cancel()->set_reason(reason);
    Send(routing_id, std::move(e));
  }
  void SendCancelToWorker(const std::string& worker, const std::string& job_id, int attempt,
                          const std::string& reason) {
    auto it = by_name_.find(worker);
    if (it != by_name_.end()) SendCancel(it->second, job_id, attempt, reason);
  }
  void Refuse(const std::string& routing_id, farm::Error::Code code, const std::string& message) {
    Log()->warn("refused message from peer {}: {}", Hex(routing_id), message);
    SendRaw(routing_id, client::EncodeError(code, message));
  }

  static std::string Hex(const std::string& bytes) {
    static const char* digits = "0123456789abcdef";
    std::string out;
    for (unsigned char c : bytes) {
      out += digits[c >> 4];
      out += digits[c & 15];
    }
    return out;
  }

  // Handshakes that failed before ZAP was asked (ZAP refusals are logged by the handler): a peer
  // without CURVE, or one holding another server key. Rate-limited per kind of failure: such a
  // peer keeps retrying.
  void LogFailedHandshakes(TimeMs now) {
    for (const client::HandshakeWatch::Failure& f : handshakes_->TakeFailures()) {
      if (f.refused_by_zap()) continue;
      const std::string detail = f.Detail();
      RateLimit& limit = handshake_failures_[detail];
      if (limit.logged_ms != 0 && now - limit.logged_ms < 10'000) {
        ++limit.unlogged;
        continue;
      }
      const std::string since =
          limit.unlogged == 0
              ? std::string()
              : " (" + std::to_string(limit.unlogged) + " more since the last log line)";
      Log()->warn("a peer failed the CURVE handshake on {} ({}): it does not use CURVE, or its "
                  "--server-key is not this coordinator's public key {}{}",
                  f.endpoint, detail, curve_.own.public_key, since);
      limit.logged_ms = now;
      limit.unlogged = 0;
    }
  }

  // ---- peers --------------------------------------------------------------------------------

  Peer* FindPeer(const std::string& routing_id) {
    auto it = peers_.find(routing_id);
    return it == peers_.end() ? nullptr : &it->second;
  }
  void ForgetPeer(const std::string& routing_id) {
    auto it = peers_.find(routing_id);
    if (it == peers_.end()) return;
    auto named = by_name_.find(it->second.name);
    if (named != by_name_.end() && named->second == routing_id) by_name_.erase(named);
    peers_.erase(it);
  }
  void DropSilentPeers(TimeMs now) {
    std::vector<std::string> silent;
    for (const auto& [id, peer] : peers_) {
      if (now - peer.last_seen_ms > 5 * options_.heartbeat_ms) silent.push_back(id);
    }
    for (const std::string& id : silent) {
      // Its jobs keep their leases; they are re-leased only when those expire.
      Log()->info("worker {} silent for {} ms: forgotten", peers_[id].name, 5 * options_.heartbeat_ms);
      ForgetPeer(id);
    }
  }

  // ---- the loop's steps ---------------------------------------------------------------------

  void DrainSocket() {
    for (int handled = 0; handled < 10'000; ++handled) {
      std::vector<zmq::message_t> frames;
      zmq::message_t frame;
      if (!socket_.recv(frame, zmq::recv_flags::dontwait)) return;
      frames.push_back(std::move(frame));
      while (frames.back().more()) {
        zmq::message_t part;
        if (!socket_.recv(part, zmq::recv_flags::dontwait)) break;
        frames.push_back(std::move(part));
      }
      const std::string routing_id = frames[0].to_string();
      if (frames.size() != 2) {
        Refuse(routing_id, farm::Error::MALFORMED,
               "malformed message: expected 1 frame, got " + std::to_string(frames.size() - 1));
        continue;
      }
      farm::Envelope envelope;
      const client::DecodeResult decoded =
          client::Decode(frames[1].data(), frames[1].size(), &envelope);
      if (!decoded.ok) {
        Refuse(routing_id, decoded.code, decoded.message);
        continue;
      }
      // With CURVE every message carries the name its key was admitted under (ZAP User-Id).
      user_id_.clear();
      if (curve_.enabled()) {
        try {
          user_id_ = frames[1].gets("User-Id");
        } catch (const zmq::error_t&) {
          // libzmq sets no property for an empty user id; our ZAP handler never gives one.
        }
      }
      try {
        Handle(routing_id, envelope);
      } catch (const std::exception& e) {
        // Library code never catches; the loop's top does, so one bad message cannot stop the farm.
        Log()->error("internal error handling {} from peer {}: {}", client::BodyName(envelope),
                     Hex(routing_id), e.what());
        SendRaw(routing_id, client::EncodeError(farm::Error::INTERNAL, e.what()));
      }
    }
  }

  void Handle(const std::string& routing_id, const farm::Envelope& envelope) {
    const TimeMs now = clock_.NowMs();
    if (Peer* peer = FindPeer(routing_id)) peer->last_seen_ms = now;
    switch (envelope.body_case()) {
      case farm::Envelope::kHello: return OnHello(routing_id, envelope.hello(), now);
      case farm::Envelope::kSubmit: return OnSubmit(routing_id, envelope.submit(), now);
      case farm::Envelope::kStatus: return OnStatus(routing_id, envelope.status(), now);
      case farm::Envelope::kCancelRequest: return OnCancel(routing_id, envelope.cancel_request(), now);
      default: break;
    }
    Peer* peer = FindPeer(routing_id);
    if (peer == nullptr) {
      // A worker that was connected to a previous coordinator process: it re-sends Hello on this.
      Refuse(routing_id, farm::Error::UNEXPECTED,
             client::BodyName(envelope) + " from an unknown worker: send hello first");
      return;
    }
    switch (envelope.body_case()) {
      case farm::Envelope::kHeartbeat: return OnHeartbeat(*peer, envelope.heartbeat());
      case farm::Envelope::kResults: return OnResults(*peer, envelope.results());
      case farm::Envelope::kFinished: return OnFinished(*peer, envelope.finished(), now);
      case farm::Envelope::kFailed: return OnFailed(*peer, envelope.failed(), now);
      case farm::Envelope::kHandBack: return OnHandBack(*peer, envelope.hand_back(), now);
      default:
        Refuse(routing_id, farm::Error::UNEXPECTED,
               "unexpected message '" + client::BodyName(envelope) + "' for a coordinator");
    }
  }

  void OnHello(const std::string& routing_id, const farm::Hello& hello, TimeMs now) {
    if (hello.worker().empty() || hello.slots() < 1) {
      Refuse(routing_id, farm::Error::MALFORMED, "hello needs a worker name and slots >= 1");
      return;
    }
    if (auto old = by_name_.find(hello.worker()); old != by_name_.end() && old->second != routing_id) {
      ForgetPeer(old->second);  // the worker reconnected on a new socket
    }
    Peer& peer = peers_[routing_id];
    peer.routing_id = routing_id;
    peer.name = hello.worker();
    peer.host = hello.host();
    peer.slots = hello.slots();
    peer.draining = hello.draining();
    peer.last_seen_ms = now;
    peer.key_name = user_id_;
    by_name_[peer.name] = routing_id;
    if (const store::Status s = store_->TouchWorker(peer.name, peer.host, peer.slots, now,
                                                          hello.software_version()); !s.ok()) {
      Log()->warn("worker {}: {}", peer.name, s.ToString());
    }
    Log()->info("worker {} ({}) connected: {} slots, {} running jobs{}{}", peer.name, peer.host,
                peer.slots, hello.running_size(), peer.draining ? ", draining" : "",
                peer.key_name.empty() ? "" : ", CURVE key '" + peer.key_name + "'");
    farm::Envelope welcome;
    welcome.mutable_welcome()->set_lease_ms(options_.lease_ms);
    welcome.mutable_welcome()->set_heartbeat_ms(options_.heartbeat_ms);
    Send(routing_id, std::move(welcome));
    // Re-adopt the attempts the worker still runs if their lease stands; stop the others.
    for (const farm::RunningJob& job : hello.running()) {
      const auto view = scheduler_.Find(job.job_id());
      if (view && view->phase == scheduler::JobPhase::kRunning &&
          view->current_attempt == job.attempt() && view->worker == peer.name &&
          scheduler_.Heartbeat(job.job_id(), job.attempt()).accepted()) {
        Log()->info("worker {} resumes job {} attempt {} at iteration {}", peer.name, job.job_id(),
                    job.attempt(), job.iterations_done());
      } else if (!AlreadyFinished(job.job_id(), job.attempt())) {
        SendCancel(routing_id, job.job_id(), job.attempt(), "lease lost: the job was re-leased");
      }
    }
  }

  // Whether a done job's completing attempt is `attempt` (a replay after a lost acknowledgement).
  bool AlreadyFinished(const std::string& job_id, int attempt) {
    store::JobDetail detail;
    return store_->FindJob(job_id, &detail).ok() && detail.state == store::JobState::kDone &&
           detail.current_attempt == attempt;
  }

  void OnHeartbeat(Peer& peer, const farm::Heartbeat& heartbeat) {
    Log()->debug("heartbeat from {}: {} jobs", peer.name, heartbeat.progress_size());
    peer.draining = heartbeat.draining();
    for (const farm::JobProgress& p : heartbeat.progress()) {
      const scheduler::Decision d = scheduler_.Heartbeat(p.job_id(), p.attempt());
      if (d.accepted()) {
        progress_[p.job_id()] = p.iteration();
      } else if (!AlreadyFinished(p.job_id(), p.attempt())) {
        SendCancel(peer.routing_id, p.job_id(), p.attempt(), "attempt superseded or no longer leased");
      }
    }
    farm::Envelope ack;
    ack.mutable_heartbeat_ack();
    Send(peer.routing_id, std::move(ack));
  }

  void OnResults(Peer& peer, const farm::Results& results) {
    // Progress of the attempt (renews its lease) and fencing before anything is queued for the store.
    if (!scheduler_.Heartbeat(results.job_id(), results.attempt()).accepted()) {
      Log()->warn("refused results of job {} attempt {} from {}: attempt not current",
                  results.job_id(), results.attempt(), peer.name);
      SendCancel(peer.routing_id, results.job_id(), results.attempt(),
                 "attempt superseded or no longer leased");
      return;
    }
    PendingBatch pending;
    pending.routing_id = peer.routing_id;
    pending.batch.job_id = results.job_id();
    pending.batch.attempt = results.attempt();
    int last = 0;
    for (const farm::IterationResult& r : results.iterations()) {
      pending.batch.records.push_back(ToRecord(r));
      pending.iterations.push_back(r.iteration());
      last = std::max(last, r.iteration());
    }
    progress_[results.job_id()] = std::max(progress_[results.job_id()], last);
    pending_.push_back(std::move(pending));
  }

  // Commits every pending batch in one transaction, then acknowledges (never before the commit).
  void FlushResults() {
    if (pending_.empty()) return;
    std::vector<store::IterationBatch> batches;
    for (const PendingBatch& p : pending_) batches.push_back(p.batch);
    std::vector<store::BatchOutcome> outcomes;
    const TimeMs now = clock_.NowMs();
    const store::Status s = store_->AppendBatches(batches, now, &outcomes);
    if (!s.ok()) {
      // Nothing was stored: no ack, the workers re-send after their ack timeout.
      Log()->error("storing {} result batches failed: {}", batches.size(), s.ToString());
      pending_.clear();
      return;
    }
    for (std::size_t i = 0; i < pending_.size(); ++i) {
      const PendingBatch& p = pending_[i];
      const store::BatchOutcome& outcome = outcomes[i];
      if (outcome.status.ok()) {
        farm::Envelope ack;
        ack.mutable_ack()->set_job_id(p.batch.job_id);
        ack.mutable_ack()->set_attempt(p.batch.attempt);
        for (int it : p.iterations) ack.mutable_ack()->add_iterations(it);
        Send(p.routing_id, std::move(ack));
        ingested_.push_back({now, outcome.inserted});
      } else if (outcome.status.code() == store::Status::Code::kFenced) {
        SendCancel(p.routing_id, p.batch.job_id, p.batch.attempt, outcome.status.message());
      } else {
        // Invalid rows (the store validates every record): re-sending them would be refused again
        // forever while the heartbeats keep the lease alive, so the attempt ends here as failed
        // (transient: another worker, perhaps of another build, may send valid rows) and the
        // worker is told to stop.
        const std::string reason = "attempt " + std::to_string(p.batch.attempt) +
                                   ": results refused by the store: " + outcome.status.message();
        Log()->error("job {} {}", p.batch.job_id, reason);
        const scheduler::Decision d = scheduler_.Failed(p.batch.job_id, p.batch.attempt, reason,
                                                        scheduler::FailureKind::kTransient);
        if (d.accepted()) {
          PersistEnd(p.batch.job_id, p.batch.attempt, d.phase, store::AttemptOutcome::kFailed,
                     reason, now);
        }
        SendCancel(p.routing_id, p.batch.job_id, p.batch.attempt, reason);
      }
    }
    pending_.clear();
  }

  void AckClosed(const std::string& routing_id, const std::string& job_id, int attempt,
                 bool finished) {
    farm::Envelope ack;
    ack.mutable_ack()->set_job_id(job_id);
    ack.mutable_ack()->set_attempt(attempt);
    ack.mutable_ack()->set_finished(finished);
    ack.mutable_ack()->set_closed(true);
    Send(routing_id, std::move(ack));
  }

  void OnFinished(Peer& peer, const farm::Finished& finished, TimeMs now) {
    FlushResults();  // rows before completion
    const auto view = scheduler_.Find(finished.job_id());
    if (view && view->phase == scheduler::JobPhase::kRunning &&
        view->current_attempt == finished.attempt()) {
      store::JobDetail detail;
      if (store_->FindJob(finished.job_id(), &detail).ok() &&
          detail.last_iteration < finished.iterations()) {
        Log()->warn("job {} attempt {}: finished with {} iterations but {} stored; waiting for results",
                    finished.job_id(), finished.attempt(), finished.iterations(),
                    detail.last_iteration);
        return;  // the worker re-sends its unacked results and then Finished
      }
      if (const store::Status s = store_->Complete(finished.job_id(), finished.attempt(), now);
          !s.ok()) {
        Log()->error("completing job {} attempt {}: {}", finished.job_id(), finished.attempt(),
                     s.ToString());
        return;
      }
      scheduler_.Finished(finished.job_id(), finished.attempt());
      progress_.erase(finished.job_id());
      Log()->info("job {} done (attempt {} on {})", finished.job_id(), finished.attempt(), peer.name);
      AckClosed(peer.routing_id, finished.job_id(), finished.attempt(), true);
    } else if (AlreadyFinished(finished.job_id(), finished.attempt())) {
      AckClosed(peer.routing_id, finished.job_id(), finished.attempt(), true);
    } else {
      SendCancel(peer.routing_id, finished.job_id(), finished.attempt(),
                 "attempt superseded or no longer leased");
    }
  }

  // A lease lost, failure or hand-back the scheduler decided: persist it.
  void PersistEnd(const std::string& job_id, int attempt, scheduler::JobPhase phase,
                  store::AttemptOutcome outcome, const std::string& reason, TimeMs now) {
    const store::Status s = phase == scheduler::JobPhase::kFailed
                                ? store_->Fail(job_id, attempt, outcome, reason, now)
                                : store_->Requeue(job_id, attempt, outcome, reason, now);
    if (!s.ok()) {
      Log()->error("persisting the end of job {} attempt {}: {}", job_id, attempt, s.ToString());
    }
    progress_.erase(job_id);
  }

  void OnFailed(Peer& peer, const farm::Failed& failed, TimeMs now) {
    FlushResults();
    const std::string reason = "attempt " + std::to_string(failed.attempt()) + " on " + peer.name +
                               ": " + failed.reason();
    const scheduler::Decision d = scheduler_.Failed(
        failed.job_id(), failed.attempt(), reason,
        failed.deterministic() ? scheduler::FailureKind::kDeterministic
                               : scheduler::FailureKind::kTransient);
    if (!d.accepted()) {
      SendCancel(peer.routing_id, failed.job_id(), failed.attempt(), "attempt not current");
      return;
    }
    Log()->warn("job {} attempt {} failed on {}: {} -> {}", failed.job_id(), failed.attempt(),
                peer.name, failed.reason(), scheduler::ToString(d.phase));
    PersistEnd(failed.job_id(), failed.attempt(), d.phase, store::AttemptOutcome::kFailed, reason,
               now);
    AckClosed(peer.routing_id, failed.job_id(), failed.attempt(), false);
  }

  void OnHandBack(Peer& peer, const farm::HandBack& hand_back, TimeMs now) {
    FlushResults();
    const scheduler::Decision d =
        scheduler_.HandBack(hand_back.job_id(), hand_back.attempt(), hand_back.reason());
    if (!d.accepted()) {
      AckClosed(peer.routing_id, hand_back.job_id(), hand_back.attempt(), false);
      return;
    }
    Log()->info("job {} attempt {} handed back by {}: {}", hand_back.job_id(), hand_back.attempt(),
                peer.name, hand_back.reason());
    PersistEnd(hand_back.job_id(), hand_back.attempt(), scheduler::JobPhase::kQueued,
               store::AttemptOutcome::kHandedBack, hand_back.reason(), now);
    AckClosed(peer.routing_id, hand_back.job_id(), hand_back.attempt(), false);
  }

  void ExpireLeases(TimeMs now) {
    for (const scheduler::LostLease& lost : scheduler_.Expire(now)) {
      Log()->warn("job {} attempt {} on {}: {} -> {}", lost.job_id, lost.attempt, lost.worker,
                  lost.reason, scheduler::ToString(lost.phase));
      PersistEnd(lost.job_id, lost.attempt, lost.phase, store::AttemptOutcome::kLost, lost.reason,
                 now);
      SendCancelToWorker(lost.worker, lost.job_id, lost.attempt, "lease expired");
    }
  }

  void GrantAll() {
    if (scheduler_.queued_count() == 0) return;
    std::vector<std::string> ids;
    for (const auto& [id, peer] : peers_) ids.push_back(id);
    for (const std::string& id : ids) {
      if (Peer* peer = FindPeer(id)) Grant(*peer);
      if (scheduler_.queued_count() == 0) return;
    }
  }

  void Grant(Peer& peer) {
    if (peer.draining) return;
    const int free = peer.slots - static_cast<int>(scheduler_.RunningOn(peer.name).size());
    if (free <= 0) return;
    const TimeMs now = clock_.NowMs();
    for (const scheduler::Grant& grant : scheduler_.Lease(peer.name, free)) {
      if (const store::Status s = store_->Grant(grant.job_id, grant.attempt, grant.worker,
                                                grant.lease_deadline_ms, now);
          !s.ok()) {
        Log()->error("granting job {} attempt {}: {}", grant.job_id, grant.attempt, s.ToString());
        scheduler_.HandBack(grant.job_id, grant.attempt, "store refused the grant");
        continue;
      }
      std::string why;
      const auto config = configs_.ForJob(grant.job_id, &why);
      store::JobDetail detail;
      const store::Status found = store_->FindJob(grant.job_id, &detail);
      if (!config || !found.ok()) {
        const std::string reason = "no runnable configuration: " + (config ? found.ToString() : why);
        const scheduler::Decision d = scheduler_.Failed(grant.job_id, grant.attempt, reason,
                                                        scheduler::FailureKind::kDeterministic);
        PersistEnd(grant.job_id, grant.attempt, d.phase, store::AttemptOutcome::kFailed, reason, now);
        continue;
      }
      farm::Envelope e;
      farm::Assign* assign = e.mutable_assign();
      assign->set_job_id(grant.job_id);
      assign->set_attempt(grant.attempt);
      assign->set_lease_ms(options_.lease_ms);
      assign->set_sweep(detail.sweep);
      assign->set_experiment(detail.experiment);
      assign->set_seed(static_cast<std::uint64_t>(detail.seed));
      *assign->mutable_config() = *config;
      Log()->info("job {} ({} seed {}) attempt {} -> {}", grant.job_id, detail.experiment,
                  detail.seed, grant.attempt, peer.name);
      progress_[grant.job_id] = 0;
      if (!Send(peer.routing_id, std::move(e))) return;  // the lease will expire and requeue it
    }
  }

  // ---- clients ------------------------------------------------------------------------------

  void OnSubmit(const std::string& routing_id, const farm::SubmitRequest& request, TimeMs now) {
    farm::Envelope reply;
    farm::SubmitReply* r = reply.mutable_submit_reply();
    config::Sweep sweep;
    try {
      sweep = config::LoadSweepText(request.sweep_text(), request.source_name().empty()
                                                              ? "<submitted>"
                                                              : request.source_name());
    } catch (const std::exception& e) {
      r->set_ok(false);
      r->set_error(e.what());
      Send(routing_id, std::move(reply));
      return;
    }
    store::SweepSubmission submission;
    submission.name = sweep.name;
    submission.file_text = request.sweep_text();
    submission.spec_hash = Blake2bHex(request.sweep_text());
    submission.max_attempts =
        request.max_attempts() > 0 ? request.max_attempts() : options_.max_attempts;
    for (const config::SweepExperiment& experiment : sweep.experiments) {
      store::ExperimentSubmission e;
      e.name = experiment.name;
      for (const std::string& code : experiment.paper_codes) {
        if (!e.paper_code.empty()) e.paper_code += ',';
        e.paper_code += code;
      }
      e.config_text = StoredConfigText(experiment.config);
      e.config_hash = ConfigHash(experiment.config);
      submission.experiments.push_back(std::move(e));
    }
    const std::vector<config::Job> jobs = sweep.Jobs();
    for (const config::Job& job : jobs) {
      submission.experiments[job.experiment_index].jobs.push_back(
          {job.job_id, static_cast<std::int64_t>(job.seed)});
    }
    store::AddSweepResult added;
    if (const store::Status s = store_->AddSweep(submission, now, &added); !s.ok()) {
      r->set_ok(false);
      r->set_error("sweep '" + sweep.name + "' refused: " + s.ToString());
      Send(routing_id, std::move(reply));
      return;
    }
    for (const store::AddedJob& job : added.added) {
      scheduler_.Enqueue({job.job_id,
                          {job.position.sweep_seq, job.position.experiment_seq, job.position.seed},
                          job.max_attempts});
    }
    Log()->info("sweep {} submitted: {} new jobs, {} already exist", sweep.name, added.new_jobs,
                added.existing_jobs);
    r->set_ok(true);
    r->set_sweep(sweep.name);
    r->set_new_jobs(added.new_jobs);
    r->set_existing_jobs(added.existing_jobs);
    r->set_total_jobs(static_cast<int>(jobs.size()));
    Send(routing_id, std::move(reply));
  }

  // Iterations per job of an experiment (from the stored configuration; cached by name).
  int IterationsOf(const std::string& sweep, const std::string& experiment,
                   const std::string& job_id) {
    const std::string key = sweep + '\n' + experiment;
    auto it = iterations_per_job_.find(key);
    if (it != iterations_per_job_.end()) return it->second;
    std::string why;
    const auto config = configs_.ForJob(job_id, &why);
    const int iterations = config ? config::Resolved(*config).iterations() : 0;
    iterations_per_job_[key] = iterations;
    return iterations;
  }

  void OnStatus(const std::string& routing_id, const farm::StatusRequest& request, TimeMs now) {
    farm::Envelope reply;
    farm::StatusReply* r = reply.mutable_status_reply();
    std::vector<store::ExperimentStatus> experiments;
    std::vector<store::JobDetail> jobs;
    store::Status s = store_->ExperimentStatuses(request.sweep(), &experiments);
    if (s.ok()) s = store_->JobDetails(request.sweep(), "", &jobs);
    if (!s.ok()) {
      r->set_ok(false);
      r->set_error(s.ToString());
      Send(routing_id, std::move(reply));
      return;
    }
    std::map<std::string, int> iterations;  // per experiment key
    std::int64_t remaining = 0;
    for (const store::JobDetail& job : jobs) {
      const int k = IterationsOf(job.sweep, job.experiment, job.job_id);
      iterations[job.sweep + '\n' + job.experiment] = k;
      if (job.state == store::JobState::kQueued || job.state == store::JobState::kRunning) {
        remaining += std::max(0, k - job.last_iteration);
      }
      if (request.seeds()) {
        farm::SeedStatus* seed = r->add_seeds();
        seed->set_sweep(job.sweep);
        seed->set_experiment(job.experiment);
        seed->set_seed(static_cast<std::uint64_t>(job.seed));
        seed->set_job_id(job.job_id);
        seed->set_state(store::ToString(job.state));
        seed->set_attempt(job.current_attempt);
        seed->set_attempts_used(job.attempts_used);
        seed->set_max_attempts(job.max_attempts);
        seed->set_worker(job.worker);
        seed->set_iteration(job.last_iteration);
        seed->set_error(job.error);
      }
    }
    for (const store::ExperimentStatus& e : experiments) {
      farm::ExperimentStatus* out = r->add_experiments();
      out->set_sweep(e.sweep);
      out->set_experiment(e.experiment);
      out->set_paper_code(e.paper_code);
      out->set_done(e.done);
      out->set_running(e.running);
      out->set_queued(e.queued);
      out->set_failed(e.failed);
      out->set_cancelled(e.cancelled);
      out->set_iterations_per_job(iterations[e.sweep + '\n' + e.experiment]);
      for (const auto& [seed, iteration] : e.running_iterations) {
        farm::SeedIteration* si = out->add_running_seeds();
        si->set_seed(static_cast<std::uint64_t>(seed));
        si->set_iteration(iteration);
      }
    }
    // Throughput over the last two minutes of ingested iterations.
    constexpr TimeMs kWindowMs = 120'000;
    while (!ingested_.empty() && ingested_.front().first < now - kWindowMs) ingested_.pop_front();
    std::int64_t count = 0;
    for (const auto& [t, n] : ingested_) count += n;
    const double span_s = static_cast<double>(std::min(kWindowMs, now - started_ms_)) / 1000.0;
    const double rate = span_s > 0 ? static_cast<double>(count) / span_s : 0.0;
    r->set_ok(true);
    r->set_workers(static_cast<int>(peers_.size()));
    r->set_iterations_per_second(rate);
    r->set_remaining_iterations(remaining);
    r->set_eta_seconds(remaining == 0 ? 0.0 : rate > 0 ? static_cast<double>(remaining) / rate : -1.0);
    Send(routing_id, std::move(reply));
  }

  void OnCancel(const std::string& routing_id, const farm::CancelRequest& request, TimeMs now) {
    FlushResults();
    farm::Envelope reply;
    farm::CancelReply* r = reply.mutable_cancel_reply();
    std::vector<store::CancelledJob> cancelled;
    store::Status s;
    if (!request.job_id().empty()) {
      store::CancelledJob one;
      s = store_->CancelJob(request.job_id(), now, &one);
      if (s.ok()) cancelled.push_back(one);
    } else {
      s = store_->CancelSweep(request.sweep(), now, &cancelled);
    }
    if (!s.ok()) {
      r->set_ok(false);
      r->set_error(s.ToString());
      Send(routing_id, std::move(reply));
      return;
    }
    for (const store::CancelledJob& job : cancelled) {
      const scheduler::Decision d = scheduler_.Cancel(job.job_id);
      progress_.erase(job.job_id);
      if (job.was_running()) SendCancelToWorker(job.worker, job.job_id, job.attempt, "cancelled");
      else if (d.accepted() && !d.worker.empty())
        SendCancelToWorker(d.worker, job.job_id, d.attempt, "cancelled");
    }
    Log()->info("cancelled {} jobs ({})", cancelled.size(),
                request.job_id().empty() ? "sweep " + request.sweep() : "job " + request.job_id());
    r->set_ok(true);
    r->set_cancelled(static_cast<int>(cancelled.size()));
    Send(routing_id, std::move(reply));
  }

  static std::string Blake2bHex(const std::string& text) {
    unsigned char hash[16];
    crypto_generichash(hash, sizeof hash, reinterpret_cast<const unsigned char*>(text.data()),
                       text.size(), nullptr, 0);
    return Hex(std::string(reinterpret_cast<const char*>(hash), sizeof hash));
  }

  struct PendingBatch {
    std::string routing_id;
    store::IterationBatch batch;
    std::vector<int> iterations;
  };

  CoordinatorOptions options_;
  CurveServerKeys curve_;
  scheduler::SystemClock clock_;
  std::unique_ptr<store::ResultsStore> store_;
  scheduler::JobScheduler scheduler_;
  ConfigLookup configs_;
  zmq::context_t context_{1};
  zmq::socket_t socket_;
  std::unique_ptr<ZapHandler> zap_;  // CURVE only; closed before the context

  // SIGHUP: the allow-list is read again, so a new worker's key can be admitted (or a key
  // withdrawn) without restarting the coordinator. A list that does not load keeps the old one.
  void ReloadAllowList() {
    if (!zap_) {
      Log()->info("SIGHUP: no CURVE allow-list to reload (CURVE is off)");
      return;
    }
    std::vector<client::AllowedKey> allowed;
    std::string why;
    if (!client::LoadAllowList(options_.allow_path, &allowed, &why)) {
      Log()->error("SIGHUP: allow-list {} not reloaded, keeping the {} admitted keys: {}",
                   options_.allow_path, zap_->admitted_count(), why);
      return;
    }
    const std::size_t before = zap_->admitted_count();
    zap_->Admit(allowed);
    Log()->info("SIGHUP: allow-list {} reloaded: {} admitted client keys (were {}); connected "
                "peers keep their connections",
                options_.allow_path, zap_->admitted_count(), before);
  }
  std::unique_ptr<client::HandshakeWatch> handshakes_;  // CURVE only: the ROUTER's failures
  struct RateLimit {
    TimeMs logged_ms = 0;
    long unlogged = 0;
  };
  std::map<std::string, RateLimit> handshake_failures_;  // by Failure::Detail()
  std::string user_id_;              // ZAP User-Id of the message being handled
  std::unordered_map<std::string, Peer> peers_;         // by routing id
  std::unordered_map<std::string, std::string> by_name_;  // worker name -> routing id
  std::vector<PendingBatch> pending_;
  std::unordered_map<std::string, int> progress_;  // job id -> iteration reported
  std::deque<std::pair<TimeMs, int>> ingested_;    // (commit time, iterations stored)
  std::map<std::string, int> iterations_per_job_;
  TimeMs started_ms_ = scheduler::SystemClock().NowMs();
};

}  // namespace

bool CoordinatorOptions::IsValid(std::string* why) const {
  if (db_path.empty()) *why = "--db: a store path is required";
  else if (lease_ms < 100) *why = "--lease-ms: must be >= 100";
  else if (heartbeat_ms < 10 || heartbeat_ms * 3 > lease_ms)
    *why = "--heartbeat-ms: must be >= 10 and at most a third of the lease";
  else if (max_attempts < 1) *why = "--max-attempts: must be >= 1";
  else if (curve_secret_file.empty() != allow_path.empty())
    *why = "CURVE needs both --curve-secret (the coordinator's key pair) and --allow (the admitted "
           "public keys): a CURVE server without an allow-list would authenticate nobody";
  else return true;
  return false;
}

std::string StoredConfigText(const config::ExperimentConfig& config) {
  return config::ResolvedConfigText(config);
}

config::ExperimentConfig ParseStoredConfigText(const std::string& text) {
  // ResolvedConfigText is valid as a sweep file's `defaults:` block (its documented contract), so
  // it is read back with the sweep loader: every check of a submitted file applies again.
  std::string sweep = "name: stored\nseeds: 1\ndefaults:\n";
  std::istringstream lines(text);
  for (std::string line; std::getline(lines, line);) sweep += "  " + line + "\n";
  sweep += "experiments:\n  stored: {}\n";
  const config::Sweep parsed = config::LoadSweepText(sweep, "stored configuration");
  return parsed.experiments.at(0).config;
}

std::string ConfigHash(const config::ExperimentConfig& config) {
  const std::string text = config::CanonicalText(config);
  unsigned char hash[16];
  crypto_generichash(hash, sizeof hash, reinterpret_cast<const unsigned char*>(text.data()),
                     text.size(), nullptr, 0);
  static const char* digits = "0123456789abcdef";
  std::string out;
  for (unsigned char c : hash) {
    out += digits[c >> 4];
    out += digits[c & 15];
  }
  return out;
}

int RunCoordinator(const CoordinatorOptions& options) {
  std::string why;
  if (!options.IsValid(&why)) {
    Log()->error("{}", why);
    return kExitUsage;
  }
  CurveServerKeys curve;
  if (!options.curve_secret_file.empty()) {
    if (!client::LoadSecretKeyFile(options.curve_secret_file, &curve.own, &why) ||
        !client::LoadAllowList(options.allow_path, &curve.allowed, &why)) {
      Log()->error("{}", why);
      return kExitUsage;
    }
    if (options.insecure) Log()->info("--insecure has no effect: CURVE keys are configured");
  } else if (!client::IsLoopbackEndpoint(options.bind)) {
    if (!options.insecure) {
      Log()->error(
          "refusing to bind {}: it is reachable from other hosts and no CURVE keys are "
          "configured; give --curve-secret and --allow (`gpsfarm keys` makes key pairs), bind a "
          "loopback address, or pass --insecure",
          options.bind);
      return kExitUsage;
    }
    Log()->warn("--insecure: {} is reachable from other hosts WITHOUT authentication or encryption; "
                "anyone who can reach it can submit jobs and write results",
                options.bind);
  }
  if (sodium_init() < 0) {
    Log()->error("libsodium failed to initialise");
    return kExitUsage;
  }
  std::unique_ptr<store::ResultsStore> results;
  if (const store::Status s = store::ResultsStore::Open(options.db_path, {}, &results); !s.ok()) {
    Log()->error("cannot open the store {}: {}", options.db_path, s.ToString());
    return kExitUsage;
  }
  g_stop_signal.store(0);
  std::signal(SIGINT, GpsServerOnStopSignal);
  std::signal(SIGTERM, GpsServerOnStopSignal);
  g_reload_signal.store(false);
  std::signal(SIGHUP, GpsServerOnReloadSignal);
  Coordinator coordinator(options, std::move(results), std::move(curve));
  return coordinator.Run();
}

void AddCoordinatorCommand(CLI::App& app, int* exit_code) {
  static CoordinatorOptions options;
  CLI::App* command = app.add_subcommand("coordinator", "Run the farm's coordinator (the store's only writer)");
  command->add_option("--db", options.db_path, "Results store (SQLite file, created if new)")->required();
  command->add_option("--bind", options.bind, "ZeroMQ endpoint to bind; tcp://127.0.0.1:* picks a port")
      ->capture_default_str();
  command->add_option("--curve-secret", options.curve_secret_file,
                      "CURVE secret key file of the coordinator (gpsfarm keys); needs --allow");
  command->add_option("--allow", options.allow_path,
                      "Admitted public keys: a directory of *.pub files or a file with one key "
                      "per line");
  command->add_flag("--insecure", options.insecure,
                    "Allow a non-loopback bind without CURVE authentication (warns)");
  command->add_option("--lease-ms", options.lease_ms, "Job lease without progress [ms]")
      ->capture_default_str();
  command->add_option("--heartbeat-ms", options.heartbeat_ms, "Worker heartbeat period [ms]")
      ->capture_default_str();
  command->add_option("--max-attempts", options.max_attempts, "Default attempt budget per job")
      ->capture_default_str();
  command->add_option("--endpoint-file", options.endpoint_file,
                      "Write the bound endpoint to this file once listening");
  command->callback([exit_code] { *exit_code = RunCoordinator(options); });
}

}  // namespace gps::server
