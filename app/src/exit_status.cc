#include "gps/app/exit_status.h"

#include "gps/app/exit_codes.h"

namespace gps::app {

int ExitStatus(const Status& status) {
  switch (status.code()) {
    case Status::Code::kOk: return kExitOk;
    case Status::Code::kIncomplete: return kExitIncomplete;
    case Status::Code::kNumerical: return kExitNumerical;
    case Status::Code::kUnavailable: return kExitUnreachable;
    case Status::Code::kVersionMismatch: return kExitRefused;
    case Status::Code::kInterrupted: return kExitInterrupted;
    case Status::Code::kInvalidArgument:
    case Status::Code::kNotFound:
    case Status::Code::kFenced:
    case Status::Code::kWrongState:
    case Status::Code::kConflict:
    case Status::Code::kNotAStore:
    case Status::Code::kSchemaMismatch:
    case Status::Code::kIoError: return kExitUsage;
  }
  return kExitUsage;
}

}  // namespace gps::app
