#pragma once

// Framing of the farm protocol (proto/farm.proto), shared by the coordinator, the workers and the
// command-line clients: one ZeroMQ frame = one serialised gps::Envelope carrying the protocol
// version. The messages themselves are generated into the same namespace (proto/farm.proto,
// package gps.farm).

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "proto/farm.pb.h"

namespace gps::farm {

/// The version every envelope this build sends carries.
inline constexpr std::uint32_t kProtocolVersion = PROTOCOL_VERSION_CURRENT;

/// Default coordinator endpoint (loopback only).
inline constexpr const char* kDefaultEndpoint = "tcp://127.0.0.1:5555";

/// `envelope` serialised with protocol_version set to kProtocolVersion.
std::string Encode(Envelope envelope);

/// Why an incoming frame was refused.
struct DecodeResult {
  bool ok = true;
  Error::Code code = Error::UNSPECIFIED;  ///< MALFORMED or VERSION_MISMATCH when !ok
  std::string message;                    ///< one line for the log and the Error reply
};

/// Parses one frame. Refuses bytes that are not an Envelope, an Envelope without a body, and an
/// Envelope of another protocol version (the message names both versions).
DecodeResult Decode(const void* data, std::size_t size, Envelope* out);

/// The body an encoded Envelope carries, read from its top-level field tags without parsing the
/// body (a Results message of a thousand iterations costs as much to peek at as a Heartbeat):
/// the coordinator sorts what it receives by this before it decodes anything. BODY_NOT_SET if
/// the bytes do not split into top-level fields or hold no body; a frame that peeks as some body
/// may still fail Decode, which alone decides whether a message is accepted.
Envelope::BodyCase PeekBody(const void* data, std::size_t size);

/// What a Results envelope is about, read without parsing its iterations' contents.
struct ResultsHeader {
  std::string job_id;
  int attempt = 0;
  std::vector<int> iterations;  ///< the iterations' numbers, in the message's order
};
/// True if the bytes are an envelope of this protocol version whose only body is one Results
/// message, with `out` filled from it as ParseFromArray would; false otherwise (Decode decides).
/// Nothing else of the message is checked: only for acknowledging what is stored already.
bool PeekResults(const void* data, std::size_t size, ResultsHeader* out);

/// The pause before a worker sends its unacknowledged results again after `resends` re-sends
/// without an acknowledgement (0 before the first): base_ms doubled per re-send, capped at
/// max_ms, plus a jitter of up to a quarter of that (u in [0, 1), drawn by the caller from a
/// seeded generator) so that workers whose acknowledgements were late together do not all send
/// again together (docs/farm-guide.md, "How far one coordinator goes"). base_ms >= 1 and
/// max_ms >= base_ms are assumed; the result is in [base_ms, 1.25 * max_ms].
std::int64_t ResendDelayMs(std::int64_t base_ms, int resends, std::int64_t max_ms, double u);

/// An Error envelope (already encoded) for a refused message.
std::string EncodeError(Error::Code code, const std::string& message);

/// True for endpoints that only the local host can reach: tcp:// on 127.0.0.0/8, localhost or ::1,
/// and ipc:// / inproc://. Anything else (0.0.0.0, *, an interface name, another address) is not.
bool IsLoopbackEndpoint(const std::string& endpoint);

/// Name of the body case, for logs ("results", "hello", ...).
std::string BodyName(const Envelope& envelope);

}  // namespace gps::farm
