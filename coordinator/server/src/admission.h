#pragma once

// Who may talk to the coordinator: loopback binds need no keys; any other bind
// needs the coordinator's CURVE key pair and an allow-list of client keys, enforced by a ZAP
// handler (ZeroMQ RFC 27), or an explicit --insecure.

#include <cstddef>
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

}  // namespace gps::server::internal
