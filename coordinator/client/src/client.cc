#include "gps/client/client.h"

#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <optional>
#include <sstream>
#include <zmq.hpp>

#include "gps/base/text.h"
#include "gps/farm/poll.h"

namespace gps::client {

Status Request(const std::string& endpoint, const farm::Envelope& request, int timeout_ms,
               farm::Envelope* reply, const farm::CurveClientKeys& curve) {
  zmq::context_t context(1);
  zmq::socket_t socket(context, zmq::socket_type::dealer);
  socket.set(zmq::sockopt::linger, 0);
  // Declared after the socket, so destroyed before it (and before the context).
  std::optional<farm::HandshakeWatch> watch;
  try {
    farm::ApplyCurveClient(socket.handle(), curve);
    watch.emplace(context.handle(), socket.handle());
    socket.connect(endpoint);
  } catch (const std::exception& e) {
    return Status::Unavailable("cannot connect to '" + endpoint + "': " + e.what());
  }
  const std::string bytes = farm::Encode(request);
  if (!socket.send(zmq::buffer(bytes), zmq::send_flags::dontwait)) {
    // DEALER queues while connecting; EAGAIN here means the HWM is full, which cannot happen for
    // one message, so retry blocking with the same bound through the poll below.
    socket.send(zmq::buffer(bytes), zmq::send_flags::none);
  }
  std::vector<zmq::pollitem_t> items = {{socket.handle(), 0, ZMQ_POLLIN, 0}};
  items.push_back({watch->handle(), 0, ZMQ_POLLIN, 0});
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(timeout_ms);
  while (true) {
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(
        deadline - std::chrono::steady_clock::now());
    if (left.count() <= 0) {
      return Status::Unavailable(
          "no reply from the coordinator at " + endpoint + " within " + std::to_string(timeout_ms) +
          " ms" +
          (curve.enabled()
               ? " (CURVE: is --server-key the coordinator's public key?)"
               : " (is it running? a coordinator with CURVE keys answers only clients given "
                 "--curve-secret and --server-key)"));
    }
    farm::PollIgnoringSignals(items, left);
    if (items[1].revents & ZMQ_POLLIN) {
      // Nothing will come after a refused handshake: say why now instead of timing out.
      if (std::string failure = watch->TakeFailure(); !failure.empty()) {
        return Status::Unavailable(std::move(failure));
      }
    }
    if (!(items[0].revents & ZMQ_POLLIN)) continue;
    zmq::message_t message;
    if (!socket.recv(message, zmq::recv_flags::dontwait)) continue;
    const farm::DecodeResult decoded = farm::Decode(message.data(), message.size(), reply);
    if (!decoded.ok) {
      return Status::InvalidArgument("coordinator reply refused: " + decoded.message);
    }
    if (reply->has_error()) {
      return Status::InvalidArgument("coordinator refused the request: " +
                                     reply->error().message());
    }
    return Status::Ok();
  }
}

namespace {

// Writes `line` and a newline to `err` and returns it as a Status of `code`.
Status Failed(std::ostream& err, Status::Code code, const std::string& line) {
  err << line << '\n';
  return Status::Error(code, line);
}

// The CURVE keys of a client command's options; kInvalidArgument (the line also on `err`) if
// unusable.
Status LoadKeys(const ClientOptions& options, const char* command, farm::CurveClientKeys* keys,
                std::ostream& err) {
  const Status loaded =
      farm::LoadCurveClientKeys(options.curve_secret_file, options.server_key_file, keys);
  if (loaded.ok()) return loaded;
  return Failed(err, Status::Code::kInvalidArgument,
                std::string("gpsfarm ") + command + ": " + loaded.message());
}

}  // namespace

Status RunSubmit(const ClientOptions& options, const std::string& sweep_path, int max_attempts,
                 std::ostream& out, std::ostream& err, const config::SweepDerivation& derivation,
                 const config::SweepLimits& limits) {
  // The file is loaded here as the coordinator will load it, so that a file it would refuse (not
  // UTF-8, beyond a limit, any mistake) is refused before anything is sent.
  config::Sweep sweep;
  if (const Status s = config::LoadSweep(sweep_path, derivation, &sweep, limits); !s.ok()) {
    err << s.message() << (s.message().ends_with('\n') ? "" : "\n");
    return Status::InvalidArgument(s.message());
  }
  farm::Envelope request;
  request.mutable_submit()->set_sweep_text(sweep.source_text);
  // A protobuf string must be UTF-8; a path need not be.
  request.mutable_submit()->set_source_name(IsUtf8(sweep_path) ? sweep_path
                                                               : Excerpt(sweep_path, 200));
  request.mutable_submit()->set_max_attempts(max_attempts);
  farm::CurveClientKeys keys;
  if (Status s = LoadKeys(options, "submit", &keys, err); !s.ok()) return s;
  farm::Envelope reply;
  if (const Status s = Request(options.coordinator, request, options.timeout_ms, &reply, keys);
      !s.ok()) {
    return Failed(err, Status::Code::kUnavailable, "gpsfarm submit: " + s.message());
  }
  if (!reply.has_submit_reply()) {
    return Failed(err, Status::Code::kUnavailable,
                  "gpsfarm submit: unexpected reply '" + farm::BodyName(reply) + "'");
  }
  const farm::SubmitReply& r = reply.submit_reply();
  if (!r.ok()) {
    err << r.error();
    if (!r.error().empty() && r.error().back() != '\n') err << '\n';
    return Status::InvalidArgument(r.error());
  }
  out << r.sweep() << ": " << r.new_jobs() << " new jobs, " << r.existing_jobs()
      << " already exist (" << r.total_jobs() << " in the sweep file)\n";
  return Status::Ok();
}

std::string FormatDuration(double seconds, const char* unknown) {
  if (!(seconds >= 0) || !std::isfinite(seconds)) return unknown;
  const long s = std::lround(seconds);
  char text[64];
  if (s >= 3600)
    std::snprintf(text, sizeof text, "%ldh%02ldm", s / 3600, (s % 3600) / 60);
  else if (s >= 60)
    std::snprintf(text, sizeof text, "%ldm%02lds", s / 60, s % 60);
  else
    std::snprintf(text, sizeof text, "%lds", s);
  return text;
}

std::string FormatStatus(const farm::StatusReply& reply, bool seeds) {
  std::ostringstream out;
  char line[512];
  std::snprintf(line, sizeof line, "%-14s %-24s %-8s %5s %8s %7s %7s %9s  %s\n", "sweep",
                "experiment", "paper", "done", "running", "queued", "failed", "cancelled",
                "running seeds (iteration/total)");
  out << line;
  for (const farm::ExperimentStatus& e : reply.experiments()) {
    std::string running;
    for (const farm::SeedIteration& p : e.running_seeds()) {
      if (!running.empty()) running += ' ';
      running += "seed " + std::to_string(p.seed()) + ":" + std::to_string(p.iteration()) + "/" +
                 std::to_string(e.iterations_per_job());
    }
    std::snprintf(line, sizeof line, "%-14s %-24s %-8s %5d %8d %7d %7d %9d  %s\n",
                  e.sweep().c_str(), e.experiment().c_str(),
                  e.paper_code().empty() ? "-" : e.paper_code().c_str(), e.done(), e.running(),
                  e.queued(), e.failed(), e.cancelled(), running.c_str());
    out << line;
  }
  if (seeds) {
    out << '\n';
    std::snprintf(line, sizeof line, "%-14s %-24s %6s %-12s %-9s %7s %9s  %-20s %s\n", "sweep",
                  "experiment", "seed", "job", "state", "attempt", "iteration", "worker", "error");
    out << line;
    for (const farm::SeedStatus& s : reply.seeds()) {
      const std::string attempt =
          std::to_string(s.attempts_used()) + "/" + std::to_string(s.max_attempts());
      std::snprintf(line, sizeof line, "%-14s %-24s %6llu %-12s %-9s %7s %9d  %-20s %s\n",
                    s.sweep().c_str(), s.experiment().c_str(),
                    static_cast<unsigned long long>(s.seed()), s.job_id().substr(0, 12).c_str(),
                    s.state().c_str(), attempt.c_str(), s.iteration(),
                    s.worker().empty() ? "-" : s.worker().c_str(), s.error().c_str());
      out << line;
    }
  }
  std::snprintf(line, sizeof line,
                "\nworkers connected: %d; throughput: %.3f iterations/s; remaining iterations: "
                "%lld; ETA: %s\n",
                reply.workers(), reply.iterations_per_second(),
                static_cast<long long>(reply.remaining_iterations()),
                FormatDuration(reply.eta_seconds()).c_str());
  out << line;
  return out.str();
}

Status RunStatus(const ClientOptions& options, const std::string& sweep, bool seeds,
                 std::ostream& out, std::ostream& err) {
  farm::Envelope request;
  request.mutable_status()->set_sweep(sweep);
  request.mutable_status()->set_seeds(seeds);
  farm::CurveClientKeys keys;
  if (Status s = LoadKeys(options, "status", &keys, err); !s.ok()) return s;
  farm::Envelope reply;
  const Status s = Request(options.coordinator, request, options.timeout_ms, &reply, keys);
  if (!s.ok() || !reply.has_status_reply()) {
    return Failed(err, Status::Code::kUnavailable,
                  "gpsfarm status: " +
                      (s.ok() ? "unexpected reply '" + farm::BodyName(reply) + "'" : s.message()));
  }
  if (!reply.status_reply().ok()) {
    return Failed(err, Status::Code::kInvalidArgument,
                  "gpsfarm status: " + reply.status_reply().error());
  }
  out << FormatStatus(reply.status_reply(), seeds);
  return Status::Ok();
}

Status RunCancel(const ClientOptions& options, const std::string& sweep, const std::string& job_id,
                 std::ostream& out, std::ostream& err) {
  if (sweep.empty() == job_id.empty()) {
    return Failed(err, Status::Code::kInvalidArgument,
                  "gpsfarm cancel: give exactly one of --sweep NAME and --job ID");
  }
  farm::Envelope request;
  request.mutable_cancel_request()->set_sweep(sweep);
  request.mutable_cancel_request()->set_job_id(job_id);
  farm::CurveClientKeys keys;
  if (Status s = LoadKeys(options, "cancel", &keys, err); !s.ok()) return s;
  farm::Envelope reply;
  const Status s = Request(options.coordinator, request, options.timeout_ms, &reply, keys);
  if (!s.ok() || !reply.has_cancel_reply()) {
    return Failed(err, Status::Code::kUnavailable,
                  "gpsfarm cancel: " +
                      (s.ok() ? "unexpected reply '" + farm::BodyName(reply) + "'" : s.message()));
  }
  if (!reply.cancel_reply().ok()) {
    return Failed(err, Status::Code::kInvalidArgument,
                  "gpsfarm cancel: " + reply.cancel_reply().error());
  }
  out << "cancelled " << reply.cancel_reply().cancelled() << " jobs\n";
  return Status::Ok();
}

}  // namespace gps::client
