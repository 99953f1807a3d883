#pragma once

// The poll loop helpers shared by the coordinator, the workers and the clients. Only their .cc
// files include it (it brings in cppzmq).

#include <cerrno>
#include <chrono>
#include <utility>
#include <vector>

#include <zmq.hpp>

namespace gps::farm {

/// zmq::poll, with a signal's EINTR treated as a wake-up without events (the caller's loop checks
/// its signal flags next).
inline void PollIgnoringSignals(std::vector<zmq::pollitem_t>& items,
                                std::chrono::milliseconds timeout) {
  try {
    zmq::poll(items, timeout);
  } catch (const zmq::error_t& e) {
    if (e.num() != EINTR) throw;
    for (zmq::pollitem_t& item : items) item.revents = 0;
  }
}

/// Receives one whole multipart message without blocking: false (and `frames` empty) if none is
/// waiting. ZeroMQ delivers the parts of a message atomically, so once the first part is here the
/// rest are too.
inline bool ReceiveMultipart(zmq::socket_t& socket, std::vector<zmq::message_t>& frames) {
  frames.clear();
  zmq::message_t frame;
  if (!socket.recv(frame, zmq::recv_flags::dontwait)) return false;
  frames.push_back(std::move(frame));
  while (frames.back().more()) {
    zmq::message_t part;
    if (!socket.recv(part, zmq::recv_flags::dontwait)) break;
    frames.push_back(std::move(part));
  }
  return true;
}

}  // namespace gps::farm
