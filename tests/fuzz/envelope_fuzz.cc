// Fuzz target: one frame from the network -> farm::Decode, the decoder the coordinator, the workers
// and the clients run on every frame they receive. A decoded envelope must encode again and decode
// to the same bytes; a refusal must carry a code and a one-line message.

#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string>

#include "gps/farm/wire.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  gps::farm::Envelope envelope;
  const gps::farm::DecodeResult decoded = gps::farm::Decode(data, size, &envelope);
  if (!decoded.ok) {
    if (decoded.code == gps::farm::Error::UNSPECIFIED || decoded.message.empty() ||
        decoded.message.find('\n') != std::string::npos) {
      std::abort();
    }
    const std::string error = gps::farm::EncodeError(decoded.code, decoded.message);
    gps::farm::Envelope reply;
    if (!gps::farm::Decode(error.data(), error.size(), &reply).ok || !reply.has_error())
      std::abort();
    return 0;
  }
  if (gps::farm::BodyName(envelope).empty()) std::abort();
  const std::string again = gps::farm::Encode(envelope);
  gps::farm::Envelope back;
  if (!gps::farm::Decode(again.data(), again.size(), &back).ok) std::abort();
  // Bytes, not MessageDifferencer: NaN doubles travel (proto/farm.proto) and NaN != NaN.
  if (gps::farm::Encode(back) != again) std::abort();
  return 0;
}
