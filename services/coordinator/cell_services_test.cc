// RemoteError: what a failed call to another service reads as in the job.
#include "services/coordinator/cell_services.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

namespace visforce::coordinator {
namespace {

using ::testing::HasSubstr;

TEST(RemoteErrorTest, UnreachableNamesTheAddressOption) {
  const absl::Status s =
      RemoteError(grpc::Status(grpc::StatusCode::UNAVAILABLE, "connect failed"),
                  "motion", "127.0.0.1:50056", "Insert");
  EXPECT_EQ(s.code(), absl::StatusCode::kUnavailable);
  EXPECT_EQ(s.message(),
            "motion at 127.0.0.1:50056 (motion_address) is unreachable "
            "(Insert): connect failed");
}

// A move that ran and ended short (ABORTED from motion) failed; it was
// not refused.
TEST(RemoteErrorTest, AMoveThatRanAndEndedShortFailedNotRefused) {
  const absl::Status s = RemoteError(
      grpc::Status(grpc::StatusCode::ABORTED,
                   "Insert 17 did not seat: time_exceeded"),
      "motion", "127.0.0.1:50056", "Insert");
  EXPECT_EQ(s.code(), absl::StatusCode::kAborted);
  EXPECT_EQ(s.message(),
            "Insert at motion at 127.0.0.1:50056 (motion_address) failed: "
            "Insert 17 did not seat: time_exceeded");
}

TEST(RemoteErrorTest, ARefusalKeepsItsCode) {
  const absl::Status s = RemoteError(
      grpc::Status(grpc::StatusCode::FAILED_PRECONDITION, "no payload model"),
      "motion", "m:1", "Insert");
  EXPECT_EQ(s.code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(s.message(), HasSubstr("Insert refused by motion at m:1"));
}

}  // namespace
}  // namespace visforce::coordinator
