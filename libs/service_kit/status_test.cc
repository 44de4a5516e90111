#include "libs/service_kit/status.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <chrono>

namespace visforce::service_kit {
namespace {

TEST(StatusMapping, KeepsCodeAndMessage) {
  const grpc::Status s =
      ToGrpcStatus(absl::InvalidArgumentError("samples[2]: NaN in X_base_tool"));
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_EQ(s.error_message(), "samples[2]: NaN in X_base_tool");
  EXPECT_EQ(ToGrpcStatus(absl::FailedPreconditionError("x")).error_code(),
            grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_EQ(ToGrpcStatus(absl::NotFoundError("x")).error_code(),
            grpc::StatusCode::NOT_FOUND);
  EXPECT_EQ(ToGrpcStatus(absl::UnauthenticatedError("x")).error_code(),
            grpc::StatusCode::UNAUTHENTICATED);
  EXPECT_TRUE(ToGrpcStatus(absl::OkStatus()).ok());
}

TEST(StatusMapping, OutOfRangeCodeBecomesUnknown) {
  const absl::Status odd(static_cast<absl::StatusCode>(99), "odd");
  EXPECT_EQ(ToGrpcStatus(odd).error_code(), grpc::StatusCode::UNKNOWN);
}

TEST(StatusMapping, RoundTripsEveryCanonicalCode) {
  for (int code = 1; code <= 16; ++code) {
    const absl::Status in(static_cast<absl::StatusCode>(code), "m");
    const absl::Status back = FromGrpcStatus(ToGrpcStatus(in));
    EXPECT_EQ(back.code(), in.code()) << code;
    EXPECT_EQ(back.message(), "m");
  }
}

TEST(StatusCodeName, IsTheCanonicalNameOfEveryCode) {
  // absl spells the canonical google.rpc.Code names the same way.
  for (int code = 0; code <= 16; ++code) {
    EXPECT_EQ(StatusCodeName(static_cast<grpc::StatusCode>(code)),
              absl::StatusCodeToString(static_cast<absl::StatusCode>(code)))
        << code;
  }
  EXPECT_STREQ(StatusCodeName(static_cast<grpc::StatusCode>(99)), "UNKNOWN");
}

// CI once counted a 300 ms SolveHandEye whose deadline ran out as CANCELLED:
// the client's own timer ended the call ~10 ms before the server's deadline.
TEST(InterruptStatus, ACancelAtTheDeadlineIsTheDeadline) {
  using std::chrono::milliseconds;
  using std::chrono::seconds;
  const auto t0 = std::chrono::system_clock::time_point() + seconds(1000);
  const auto none = std::chrono::system_clock::time_point::max();
  // Running: OK, with or without a deadline.
  EXPECT_TRUE(InterruptStatus("Solve", t0, t0 + milliseconds(100),
                              t0 + milliseconds(300), false)
                  .ok());
  EXPECT_TRUE(InterruptStatus("Solve", t0, t0 + seconds(100), none, false)
                  .ok());
  // Past the deadline.
  const absl::Status past = InterruptStatus(
      "Solve", t0, t0 + milliseconds(300), t0 + milliseconds(300), false);
  EXPECT_EQ(past.code(), absl::StatusCode::kDeadlineExceeded);
  EXPECT_EQ(past.message(), "Solve: the client's deadline passed; stopped");
  // Cancelled 10 ms before a 300 ms deadline: the client's timer.
  const absl::Status near = InterruptStatus(
      "Solve", t0, t0 + milliseconds(290), t0 + milliseconds(300), true);
  EXPECT_EQ(near.code(), absl::StatusCode::kDeadlineExceeded);
  EXPECT_THAT(std::string(near.message()),
              ::testing::HasSubstr("ended the call 10 ms before ours"));
  // Cancelled early in its time, or with no deadline: the client's cancel.
  const absl::Status early = InterruptStatus(
      "Solve", t0, t0 + milliseconds(100), t0 + milliseconds(300), true);
  EXPECT_EQ(early.code(), absl::StatusCode::kCancelled);
  EXPECT_EQ(early.message(),
            "Solve: the client cancelled the call; stopped");
  EXPECT_EQ(InterruptStatus("Solve", t0, t0 + seconds(1), none, true).code(),
            absl::StatusCode::kCancelled);
  // A long call: only the last second counts as the deadline.
  EXPECT_EQ(InterruptStatus("Solve", t0, t0 + seconds(58), t0 + seconds(60),
                            true)
                .code(),
            absl::StatusCode::kCancelled);
  EXPECT_EQ(InterruptStatus("Solve", t0, t0 + milliseconds(59500),
                            t0 + seconds(60), true)
                .code(),
            absl::StatusCode::kDeadlineExceeded);
}

}  // namespace
}  // namespace visforce::service_kit
