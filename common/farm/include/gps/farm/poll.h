#pragma once

// The poll loop helper shared by the coordinator, the workers and the clients. Only their .cc files
// include it (it brings in cppzmq).

#include <cerrno>
#include <chrono>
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

}  // namespace gps::farm
