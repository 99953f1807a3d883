// The one mapping from gps::Status to `gpsfarm`'s exit status (gps/app/exit_status.h), against the
// statuses README "Commands" documents. The process tests (tests/cli, tests/embedded, tests/farm)
// check the same numbers through the binary.

#include "gps/app/exit_status.h"

#include <gtest/gtest.h>

namespace gps::app {
namespace {

Status Of(Status::Code code) { return Status::Error(code, "why"); }

TEST(ExitStatus, EachOutcomeHasItsDocumentedStatus) {
  EXPECT_EQ(ExitStatus(Status::Ok()), 0);
  EXPECT_EQ(ExitStatus(Of(Status::Code::kIncomplete)), 1);
  EXPECT_EQ(ExitStatus(Of(Status::Code::kNumerical)), 3);
  EXPECT_EQ(ExitStatus(Of(Status::Code::kUnavailable)), 4);
  EXPECT_EQ(ExitStatus(Of(Status::Code::kVersionMismatch)), 5);
  EXPECT_EQ(ExitStatus(Of(Status::Code::kInterrupted)), 130);
}

TEST(ExitStatus, BadInputOfEveryKindIsUsage) {
  for (const Status::Code code :
       {Status::Code::kInvalidArgument, Status::Code::kNotFound, Status::Code::kFenced,
        Status::Code::kWrongState, Status::Code::kConflict, Status::Code::kNotAStore,
        Status::Code::kSchemaMismatch, Status::Code::kIoError}) {
    EXPECT_EQ(ExitStatus(Of(code)), 2) << CodeName(code);
  }
}

TEST(ExitStatus, NewCodesHaveNames) {
  EXPECT_EQ(Of(Status::Code::kIncomplete).ToString(), "incomplete: why");
  EXPECT_EQ(Of(Status::Code::kInterrupted).ToString(), "interrupted: why");
  EXPECT_EQ(Of(Status::Code::kVersionMismatch).ToString(), "version mismatch: why");
  EXPECT_EQ(Of(Status::Code::kNumerical).ToString(), "numerical failure: why");
}

}  // namespace
}  // namespace gps::app
