#include "admission.h"

#include <zmq.h>

#include <cstdint>

#include "gps/farm/poll.h"
#include "gps/farm/wire.h"
#include "log.h"

namespace gps::server::internal {

using scheduler::TimeMs;

Status LoadAdmission(const CoordinatorOptions& options, CurveServerKeys* out) {
  *out = CurveServerKeys{};
  if (!options.curve_secret_file.empty()) {
    if (Status s = farm::LoadSecretKeyFile(options.curve_secret_file, &out->own); !s.ok()) return s;
    if (Status s = farm::LoadAllowList(options.allow_path, &out->allowed); !s.ok()) return s;
    if (options.insecure) Log()->info("--insecure has no effect: CURVE keys are configured");
  } else if (!farm::IsLoopbackEndpoint(options.bind)) {
    if (!options.insecure) {
      return Status::InvalidArgument(
          "refusing to bind " + options.bind +
          ": it is reachable from other hosts and no CURVE keys are configured; give "
          "--curve-secret and --allow (`gpsfarm keys` makes key pairs), bind a loopback address, "
          "or pass --insecure");
    }
    Log()->warn(
        "--insecure: {} is reachable from other hosts WITHOUT authentication or encryption; "
        "anyone who can reach it can submit jobs and write results",
        options.bind);
  }
  return Status::Ok();
}

// ---- the ZAP handler --------------------------------------------------------------------------

ZapHandler::ZapHandler(zmq::context_t& context, const std::vector<farm::AllowedKey>& allowed)
    : socket_(context, zmq::socket_type::rep) {
  Admit(allowed);
  socket_.set(zmq::sockopt::linger, 0);
  socket_.bind(kEndpoint);  // before any CURVE server socket binds (RFC 27)
}

void ZapHandler::Admit(const std::vector<farm::AllowedKey>& allowed) {
  names_.clear();
  for (const farm::AllowedKey& key : allowed) {
    std::string binary(32, '\0');
    zmq_z85_decode(reinterpret_cast<std::uint8_t*>(binary.data()), key.public_key.c_str());
    names_.emplace(std::move(binary), key.name);
  }
}

void ZapHandler::Serve(TimeMs now) {
  std::vector<zmq::message_t> frames;
  while (farm::ReceiveMultipart(socket_, frames)) Answer(frames, now);
}

// Request: version, request id, domain, address, routing id, mechanism, credentials...
// Reply: version, request id, status code, status text, user id, metadata.
void ZapHandler::Answer(const std::vector<zmq::message_t>& frames, TimeMs now) {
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
  char z85[farm::kZ85KeyLength + 1] = {};
  zmq_z85_encode(z85, reinterpret_cast<const std::uint8_t*>(key.data()), key.size());
  Refusals& r = refusals_[z85];
  if (r.logged_ms == 0 || now - r.logged_ms >= kRefusalLogPeriodMs) {
    const std::string since = r.unlogged == 0 ? std::string()
                                              : " (" + std::to_string(r.unlogged) +
                                                    " more attempts since the last log line)";
    Log()->warn("refused CURVE key {} from {}: not on the --allow list{}", z85, address, since);
    r.logged_ms = now;
    r.unlogged = 0;
  } else {
    ++r.unlogged;
  }
  Reply(request_id, "400", "public key not on the allow-list", "");
}

void ZapHandler::Reply(const std::string& request_id, const char* code, const char* text,
                       const std::string& user_id) {
  socket_.send(zmq::str_buffer("1.0"), zmq::send_flags::sndmore);
  socket_.send(zmq::buffer(request_id), zmq::send_flags::sndmore);
  socket_.send(zmq::buffer(std::string_view(code)), zmq::send_flags::sndmore);
  socket_.send(zmq::buffer(std::string_view(text)), zmq::send_flags::sndmore);
  socket_.send(zmq::buffer(user_id), zmq::send_flags::sndmore);
  socket_.send(zmq::str_buffer(""), zmq::send_flags::none);
}

// ---- the coordinator's admission --------------------------------------------------------------

void Admission::Secure(zmq::context_t& context, zmq::socket_t& router) {
  if (!curve_.enabled()) return;
  zap_ = std::make_unique<ZapHandler>(context, curve_.allowed);  // before the ROUTER binds
  handshakes_ = std::make_unique<farm::HandshakeWatch>(context.handle(), router.handle());
  router.set(zmq::sockopt::curve_server, 1);
  router.set(zmq::sockopt::curve_secretkey, curve_.own.secret_key);
  router.set(zmq::sockopt::zap_domain, "gpsfarm");
}

void Admission::AddPollItems(std::vector<zmq::pollitem_t>* items) const {
  if (!zap_) return;
  items->push_back({zap_->socket().handle(), 0, ZMQ_POLLIN, 0});
  items->push_back({handshakes_->handle(), 0, ZMQ_POLLIN, 0});
}

void Admission::ServeZap(TimeMs now) {
  if (zap_) zap_->Serve(now);
}

void Admission::LogFailedHandshakes(TimeMs now) {
  if (!handshakes_) return;
  for (const farm::HandshakeWatch::Failure& f : handshakes_->TakeFailures()) {
    if (f.refused_by_zap()) continue;
    const std::string detail = f.Detail();
    RateLimit& limit = handshake_failures_[detail];
    if (limit.logged_ms != 0 && now - limit.logged_ms < 10'000) {
      ++limit.unlogged;
      continue;
    }
    const std::string since = limit.unlogged == 0 ? std::string()
                                                  : " (" + std::to_string(limit.unlogged) +
                                                        " more since the last log line)";
    Log()->warn(
        "a peer failed the CURVE handshake on {} ({}): it does not use CURVE, or its "
        "--server-key is not this coordinator's public key {}{}",
        f.endpoint, detail, curve_.own.public_key, since);
    limit.logged_ms = now;
    limit.unlogged = 0;
  }
}

void Admission::ReloadAllowList() {
  if (!zap_) {
    Log()->info("SIGHUP: no CURVE allow-list to reload (CURVE is off)");
    return;
  }
  std::vector<farm::AllowedKey> allowed;
  if (const Status s = farm::LoadAllowList(allow_path_, &allowed); !s.ok()) {
    Log()->error("SIGHUP: allow-list {} not reloaded, keeping the {} admitted keys: {}",
                 allow_path_, zap_->admitted_count(), s.message());
    return;
  }
  const std::size_t before = zap_->admitted_count();
  zap_->Admit(allowed);
  Log()->info(
      "SIGHUP: allow-list {} reloaded: {} admitted client keys (were {}); connected "
      "peers keep their connections",
      allow_path_, zap_->admitted_count(), before);
}

}  // namespace gps::server::internal
