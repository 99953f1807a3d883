#include "gps/farm/wire.h"

#include <google/protobuf/descriptor.h>
#include <google/protobuf/io/coded_stream.h>
#include <google/protobuf/wire_format_lite.h>

#include <algorithm>
#include <cmath>

namespace gps::farm {

std::string Encode(Envelope envelope) {
  envelope.set_protocol_version(kProtocolVersion);
  return envelope.SerializeAsString();
}

DecodeResult Decode(const void* data, std::size_t size, Envelope* out) {
  DecodeResult result;
  out->Clear();
  if (size > static_cast<std::size_t>(INT32_MAX) ||
      !out->ParseFromArray(data, static_cast<int>(size))) {
    result.ok = false;
    result.code = Error::MALFORMED;
    result.message = "malformed message (" + std::to_string(size) + " bytes): not a farm envelope";
    return result;
  }
  // Checked before the body: a peer of another version may use bodies this build does not know.
  if (out->protocol_version() != kProtocolVersion) {
    result.ok = false;
    result.code = Error::VERSION_MISMATCH;
    result.message = "protocol version " + std::to_string(out->protocol_version()) +
                     " refused: this build speaks version " + std::to_string(kProtocolVersion);
    return result;
  }
  if (out->body_case() == Envelope::BODY_NOT_SET) {
    result.ok = false;
    result.code = Error::MALFORMED;
    result.message = "malformed message: envelope without a body";
  }
  return result;
}

Envelope::BodyCase PeekBody(const void* data, std::size_t size) {
  using google::protobuf::internal::WireFormatLite;
  if (size > static_cast<std::size_t>(INT32_MAX)) return Envelope::BODY_NOT_SET;
  google::protobuf::io::CodedInputStream in(static_cast<const std::uint8_t*>(data),
                                            static_cast<int>(size));
  Envelope::BodyCase body = Envelope::BODY_NOT_SET;
  while (true) {
    const std::uint32_t tag = in.ReadTag();
    if (tag == 0) return in.ConsumedEntireMessage() ? body : Envelope::BODY_NOT_SET;
    const int field = WireFormatLite::GetTagFieldNumber(tag);
    // Of a oneof's fields the last one parsed wins, as in ParseFromArray.
    if (field != Envelope::kProtocolVersionFieldNumber &&
        Envelope::descriptor()->FindFieldByNumber(field) != nullptr) {
      body = static_cast<Envelope::BodyCase>(field);
    }
    if (!WireFormatLite::SkipField(&in, tag)) return Envelope::BODY_NOT_SET;
  }
}

namespace {

// One length-delimited field's bytes as a stream of their own (the caller's stream moves past).
bool ReadLengthDelimited(google::protobuf::io::CodedInputStream& in, std::string* bytes) {
  std::uint32_t length = 0;
  return in.ReadVarint32(&length) && in.ReadString(bytes, static_cast<int>(length));
}

}  // namespace

bool PeekResults(const void* data, std::size_t size, ResultsHeader* out) {
  using google::protobuf::internal::WireFormatLite;
  constexpr auto kLengthDelimited = WireFormatLite::WIRETYPE_LENGTH_DELIMITED;
  constexpr auto kVarint = WireFormatLite::WIRETYPE_VARINT;
  *out = ResultsHeader();
  if (size > static_cast<std::size_t>(INT32_MAX)) return false;
  google::protobuf::io::CodedInputStream in(static_cast<const std::uint8_t*>(data),
                                            static_cast<int>(size));
  std::uint32_t version = 0;
  int results_fields = 0;
  std::string results;
  while (true) {
    const std::uint32_t tag = in.ReadTag();
    if (tag == 0) break;
    const int field = WireFormatLite::GetTagFieldNumber(tag);
    if (field == Envelope::kProtocolVersionFieldNumber &&
        WireFormatLite::GetTagWireType(tag) == kVarint) {
      if (!in.ReadVarint32(&version)) return false;
    } else if (field == Envelope::kResultsFieldNumber &&
               WireFormatLite::GetTagWireType(tag) == kLengthDelimited) {
      if (++results_fields > 1 || !ReadLengthDelimited(in, &results)) return false;
    } else if (Envelope::descriptor()->FindFieldByNumber(field) != nullptr) {
      return false;  // another body, or a field of another wire type: Decode decides
    } else if (!WireFormatLite::SkipField(&in, tag)) {
      return false;
    }
  }
  if (!in.ConsumedEntireMessage() || version != kProtocolVersion || results_fields != 1) {
    return false;
  }
  google::protobuf::io::CodedInputStream body(reinterpret_cast<const std::uint8_t*>(results.data()),
                                              static_cast<int>(results.size()));
  while (true) {
    const std::uint32_t tag = body.ReadTag();
    if (tag == 0) break;
    const int field = WireFormatLite::GetTagFieldNumber(tag);
    const auto type = WireFormatLite::GetTagWireType(tag);
    if (field == Results::kJobIdFieldNumber && type == kLengthDelimited) {
      if (!ReadLengthDelimited(body, &out->job_id)) return false;
    } else if (field == Results::kAttemptFieldNumber && type == kVarint) {
      std::uint32_t attempt = 0;
      if (!body.ReadVarint32(&attempt)) return false;
      out->attempt = static_cast<int>(attempt);
    } else if (field == Results::kIterationsFieldNumber && type == kLengthDelimited) {
      std::string iteration_bytes;
      if (!ReadLengthDelimited(body, &iteration_bytes)) return false;
      google::protobuf::io::CodedInputStream iteration(
          reinterpret_cast<const std::uint8_t*>(iteration_bytes.data()),
          static_cast<int>(iteration_bytes.size()));
      int number = 0;  // an absent field is 0
      while (true) {
        const std::uint32_t t = iteration.ReadTag();
        if (t == 0) break;
        if (WireFormatLite::GetTagFieldNumber(t) == IterationResult::kIterationFieldNumber &&
            WireFormatLite::GetTagWireType(t) == kVarint) {
          std::uint32_t n = 0;
          if (!iteration.ReadVarint32(&n)) return false;
          number = static_cast<int>(n);
        } else if (!WireFormatLite::SkipField(&iteration, t)) {
          return false;
        }
      }
      if (!iteration.ConsumedEntireMessage()) return false;
      out->iterations.push_back(number);
    } else if (!WireFormatLite::SkipField(&body, tag)) {
      return false;
    }
  }
  return body.ConsumedEntireMessage();
}

std::int64_t ResendDelayMs(std::int64_t base_ms, int resends, std::int64_t max_ms, double u) {
  std::int64_t delay = base_ms;
  for (int i = 0; i < resends && delay < max_ms; ++i) delay *= 2;
  delay = std::min(delay, max_ms);
  const double jitter = std::clamp(u, 0.0, 1.0) * 0.25 * static_cast<double>(delay);
  return delay + static_cast<std::int64_t>(std::floor(jitter));
}

std::string EncodeError(Error::Code code, const std::string& message) {
  Envelope envelope;
  Error* error = envelope.mutable_error();
  error->set_code(code);
  error->set_message(message);
  error->set_supported_version(kProtocolVersion);
  return Encode(std::move(envelope));
}

bool IsLoopbackEndpoint(const std::string& endpoint) {
  if (endpoint.rfind("ipc://", 0) == 0 || endpoint.rfind("inproc://", 0) == 0) return true;
  if (endpoint.rfind("tcp://", 0) != 0) return false;
  std::string host = endpoint.substr(6);
  // tcp://host:port, tcp://[v6]:port; a "source;destination" form is not a bind address.
  if (host.find(';') != std::string::npos) return false;
  if (!host.empty() && host.front() == '[') {
    const std::size_t close = host.find(']');
    if (close == std::string::npos) return false;
    host = host.substr(1, close - 1);
  } else {
    const std::size_t colon = host.rfind(':');
    if (colon == std::string::npos) return false;
    host = host.substr(0, colon);
  }
  if (host == "localhost" || host == "::1") return true;
  // 127.0.0.0/8: four dotted decimal octets starting with 127.
  if (host.rfind("127.", 0) != 0) return false;
  int dots = 0;
  for (char c : host) {
    if (c == '.')
      ++dots;
    else if (c < '0' || c > '9')
      return false;
  }
  return dots == 3;
}

std::string BodyName(const Envelope& envelope) {
  const auto* field = Envelope::descriptor()->FindFieldByNumber(envelope.body_case());
  return field == nullptr ? "none" : field->name();
}

}  // namespace gps::farm
