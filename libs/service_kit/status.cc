#include "libs/service_kit/status.h"

#include <algorithm>
#include <chrono>
#include <string>

#include "absl/strings/str_cat.h"

namespace visforce::service_kit {

grpc::Status ToGrpcStatus(const absl::Status& status) {
  if (status.ok()) return grpc::Status::OK;
  // The numeric values of absl::StatusCode and grpc::StatusCode are the
  // canonical codes of google.rpc.Code; anything outside becomes UNKNOWN.
  const int code = static_cast<int>(status.code());
  const grpc::StatusCode grpc_code =
      (code > 0 && code <= grpc::StatusCode::UNAUTHENTICATED)
          ? static_cast<grpc::StatusCode>(code)
          : grpc::StatusCode::UNKNOWN;
  return grpc::Status(grpc_code, std::string(status.message()));
}

absl::Status FromGrpcStatus(const grpc::Status& status) {
  if (status.ok()) return absl::OkStatus();
  const int code = static_cast<int>(status.error_code());
  const absl::StatusCode absl_code =
      (code > 0 && code <= static_cast<int>(absl::StatusCode::kUnauthenticated))
          ? static_cast<absl::StatusCode>(code)
          : absl::StatusCode::kUnknown;
  return absl::Status(absl_code, status.error_message());
}

absl::Status InterruptStatus(std::string_view what,
                             std::chrono::system_clock::time_point start,
                             std::chrono::system_clock::time_point now,
                             std::chrono::system_clock::time_point deadline,
                             bool cancelled) {
  using Duration = std::chrono::system_clock::duration;
  const std::string name(what);
  const bool has_deadline =
      deadline != std::chrono::system_clock::time_point::max();
  if (has_deadline && now >= deadline) {
    return absl::DeadlineExceededError(
        absl::StrCat(name, ": the client's deadline passed; stopped"));
  }
  if (!cancelled) return absl::OkStatus();
  if (has_deadline && deadline - now <= std::min<Duration>(
                                            std::chrono::seconds(1),
                                            (deadline - start) / 2)) {
    const auto early_ms =
        std::chrono::duration_cast<std::chrono::milliseconds>(deadline - now);
    return absl::DeadlineExceededError(absl::StrCat(
        name, ": the client's deadline passed (its clock ended the call ",
        early_ms.count(), " ms before ours); stopped"));
  }
  return absl::CancelledError(
      absl::StrCat(name, ": the client cancelled the call; stopped"));
}

std::function<absl::Status()> InterruptOf(const grpc::ServerContext& context,
                                          std::string_view what) {
  const auto start = std::chrono::system_clock::now();
  return [&context, start, what = std::string(what)]() -> absl::Status {
    return InterruptStatus(what, start, std::chrono::system_clock::now(),
                           context.deadline(), context.IsCancelled());
  };
}

const char* StatusCodeName(grpc::StatusCode code) {
  switch (code) {
    case grpc::StatusCode::OK: return "OK";
    case grpc::StatusCode::CANCELLED: return "CANCELLED";
    case grpc::StatusCode::UNKNOWN: return "UNKNOWN";
    case grpc::StatusCode::INVALID_ARGUMENT: return "INVALID_ARGUMENT";
    case grpc::StatusCode::DEADLINE_EXCEEDED: return "DEADLINE_EXCEEDED";
    case grpc::StatusCode::NOT_FOUND: return "NOT_FOUND";
    case grpc::StatusCode::ALREADY_EXISTS: return "ALREADY_EXISTS";
    case grpc::StatusCode::PERMISSION_DENIED: return "PERMISSION_DENIED";
    case grpc::StatusCode::RESOURCE_EXHAUSTED: return "RESOURCE_EXHAUSTED";
    case grpc::StatusCode::FAILED_PRECONDITION: return "FAILED_PRECONDITION";
    case grpc::StatusCode::ABORTED: return "ABORTED";
    case grpc::StatusCode::OUT_OF_RANGE: return "OUT_OF_RANGE";
    case grpc::StatusCode::UNIMPLEMENTED: return "UNIMPLEMENTED";
    case grpc::StatusCode::INTERNAL: return "INTERNAL";
    case grpc::StatusCode::UNAVAILABLE: return "UNAVAILABLE";
    case grpc::StatusCode::DATA_LOSS: return "DATA_LOSS";
    case grpc::StatusCode::UNAUTHENTICATED: return "UNAUTHENTICATED";
    default: return "UNKNOWN";
  }
}

}  // namespace visforce::service_kit
