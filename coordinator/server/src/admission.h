#pragma once

// Who may talk to the coordinator: loopback binds need no keys; any other bind
// needs the coordinator's CURVE key pair and an allow-list of client keys, enforced by a ZAP
// handler (ZeroMQ RFC 27), or an explicit --insecure.

#include <cstddef>
#include <map>
#include <memory>
#include <string>
#include <unordered_map>
#include <vector>
#include <zmq.hpp>

#include "gps/base/status.h"
#include "gps/farm/curve.h"
#include "gps/scheduler/job_scheduler.h"
#include "gps/server/coordinator.h"

namespace gps::server::internal {

// The coordinator's CURVE configuration: its own key pair and the admitted public keys.
struct CurveServerKeys {
  farm::CurveKeyPair own;
  std::vector<farm::AllowedKey> allowed;
  bool enabled() const { return !own.secret_key.empty(); }
};

/// The admission the options ask for: with --curve-secret and --allow their keys (loaded and
/// checked); without them nothing, which only a loopback bind or --insecure allows (warns). Fails
/// with kInvalidArgument naming the problem.
Status LoadAdmission(const CoordinatorOptions& options, CurveServerKeys* out);

// The ZAP handler of a CURVE ROUTER: answers libzmq's authentication requests on
// inproc://zeromq.zap.01, admitting only allow-listed client keys. Without a handler libzmq would
// accept every client that knows the server's public key, i.e. authenticate nobody. Polled by the
// coordinator's loop (no thread of its own); refusals are logged with the key, rate-limited per
// key because a refused peer keeps retrying.
class ZapHandler {
 public:
  static constexpr const char* kEndpoint = "inproc://zeromq.zap.01";

  ZapHandler(zmq::context_t& context, const std::vector<farm::AllowedKey>& allowed);

  // Replaces the admitted keys (SIGHUP). Only handshakes after this see the new list: a peer
  // already connected keeps its connection until it reconnects.
  void Admit(const std::vector<farm::AllowedKey>& allowed);

  zmq::socket_t& socket() { return socket_; }
  std::size_t admitted_count() const { return names_.size(); }

  // Answers every waiting request.
  void Serve(scheduler::TimeMs now);

 private:
  void Answer(const std::vector<zmq::message_t>& frames, scheduler::TimeMs now);
  void Reply(const std::string& request_id, const char* code, const char* text,
             const std::string& user_id);

  static constexpr scheduler::TimeMs kRefusalLogPeriodMs = 10'000;
  struct Refusals {
    scheduler::TimeMs logged_ms = 0;
    long unlogged = 0;
  };

  zmq::socket_t socket_;
  std::unordered_map<std::string, std::string> names_;  // 32-byte public key -> name
  std::unordered_map<std::string, Refusals> refusals_;  // by Z85 key
};

// The coordinator's admission: its CURVE keys, the ZAP handler that admits the allow-listed
// client keys, the log of handshakes that failed before ZAP was asked, and the allow-list's
// reload on SIGHUP. Without CURVE (a loopback bind or --insecure) it admits everyone and does
// nothing. Polled by the coordinator's loop (no thread of its own).
class Admission {
 public:
  // `curve` as LoadAdmission gave it; `allow_path` the --allow it came from (read again on SIGHUP).
  Admission(CurveServerKeys curve, std::string allow_path)
      : curve_(std::move(curve)), allow_path_(std::move(allow_path)) {}

  bool enabled() const { return curve_.enabled(); }
  const std::string& public_key() const { return curve_.own.public_key; }
  std::size_t admitted_count() const { return zap_ ? zap_->admitted_count() : 0; }

  // With CURVE, before `router` binds: the ZAP handler on `context`, the watch of `router`'s
  // handshakes, and `router` made a CURVE server with the coordinator's key. Both must outlive
  // this. @throws zmq::error_t if libzmq refuses (the ZAP endpoint is taken).
  void Secure(zmq::context_t& context, zmq::socket_t& router);
  // The sockets to poll beside the ROUTER once secured: the ZAP handler's and the handshake
  // watch's, in this order (none without CURVE).
  void AddPollItems(std::vector<zmq::pollitem_t>* items) const;

  // Answers every waiting ZAP request (nothing before Secure).
  void ServeZap(scheduler::TimeMs now);
  // Handshakes that failed before ZAP was asked (ZAP refusals are logged by the handler): a peer
  // without CURVE, or one holding another server key. Rate-limited per kind of failure: such a
  // peer keeps retrying.
  void LogFailedHandshakes(scheduler::TimeMs now);
  // SIGHUP: the allow-list is read again, so a new worker's key can be admitted (or a key
  // withdrawn) without restarting the coordinator. A list that does not load keeps the old one.
  void ReloadAllowList();

 private:
  struct RateLimit {
    scheduler::TimeMs logged_ms = 0;
    long unlogged = 0;
  };

  CurveServerKeys curve_;
  std::string allow_path_;
  std::unique_ptr<ZapHandler> zap_;                      // CURVE only
  std::unique_ptr<farm::HandshakeWatch> handshakes_;     // CURVE only: the ROUTER's failures
  std::map<std::string, RateLimit> handshake_failures_;  // by Failure::Detail()
};

}  // namespace gps::server::internal
