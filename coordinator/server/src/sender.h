#pragma once

// How the coordinator's components reach a peer: by the ROUTER routing id of its connection.
// The coordinator implements it over its socket (or the in-process tests' outbox); the components'
// own tests give a fake one.

#include <string>
#include <utility>

#include "proto/farm.pb.h"

namespace gps::server::internal {

class Sender {
 public:
  virtual ~Sender() = default;
  // Sends `envelope` to the peer `routing_id`; false if it could not (the peer is gone, or its
  // queue is full: the message is dropped).
  virtual bool Send(const std::string& routing_id, farm::Envelope envelope) = 0;

  // Tells a worker to stop attempt `attempt` of `job_id`, for `reason`.
  void SendCancel(const std::string& routing_id, const std::string& job_id, int attempt,
                  const std::string& reason) {
    farm::Envelope e;
    e.mutable_cancel()->set_job_id(job_id);
    e.mutable_cancel()->set_attempt(attempt);
    e.mutable_cancel()->set_reason(reason);
    Send(routing_id, std::move(e));
  }
};

}  // namespace gps::server::internal
