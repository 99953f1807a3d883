#pragma once

// The poll loop helpers shared by the coordinator, the workers and the clients. Only their .cc
// files include it (it brings in cppzmq).

#include <cerrno>
#include <chrono>
#include <cstddef>
#include <limits>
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
/// rest are too. Only the first `keep` parts are kept; the others are received and dropped (a
/// peer's message of a million parts costs no memory here), and `*parts`, if given, counts all.
inline bool ReceiveMultipart(zmq::socket_t& socket, std::vector<zmq::message_t>& frames,
                             std::size_t keep = std::numeric_limits<std::size_t>::max(),
                             std::size_t* parts = nullptr) {
  frames.clear();
  zmq::message_t part;
  if (!socket.recv(part, zmq::recv_flags::dontwait)) return false;
  std::size_t count = 1;
  bool more = part.more();
  if (keep > 0) frames.push_back(std::move(part));
  while (more) {
    zmq::message_t next;
    if (!socket.recv(next, zmq::recv_flags::dontwait)) break;
    ++count;
    more = next.more();
    if (frames.size() < keep) frames.push_back(std::move(next));
  }
  if (parts != nullptr) *parts = count;
  return true;
}

}  // namespace gps::farm
