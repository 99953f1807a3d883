#include "gps/base/status.h"

namespace gps {

std::string Status::ToString() const {
  if (ok()) return "OK";
  return std::string(CodeName(code_)) + ": " + message_;
}

const char* CodeName(Status::Code code) {
  switch (code) {
    case Status::Code::kOk: return "ok";
    case Status::Code::kInvalidArgument: return "invalid argument";
    case Status::Code::kNotFound: return "not found";
    case Status::Code::kFenced: return "fenced";
    case Status::Code::kWrongState: return "wrong state";
    case Status::Code::kConflict: return "conflict";
    case Status::Code::kNotAStore: return "not a store";
    case Status::Code::kSchemaMismatch: return "schema mismatch";
    case Status::Code::kIoError: return "I/O error";
    case Status::Code::kUnavailable: return "unavailable";
    case Status::Code::kVersionMismatch: return "version mismatch";
    case Status::Code::kNumerical: return "numerical failure";
    case Status::Code::kIncomplete: return "incomplete";
    case Status::Code::kInterrupted: return "interrupted";
  }
  return "unknown";
}

}  // namespace gps
