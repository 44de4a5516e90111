// The one mapping between absl::Status and grpc::Status.
#ifndef VISFORCE_LIBS_SERVICE_KIT_STATUS_H_
#define VISFORCE_LIBS_SERVICE_KIT_STATUS_H_

#include <grpcpp/server_context.h>
#include <grpcpp/support/status.h>

#include <chrono>
#include <functional>
#include <string_view>

#include "absl/status/status.h"

namespace visforce::service_kit {

// Same code (absl and gRPC share the canonical codes), same message.
grpc::Status ToGrpcStatus(const absl::Status& status);

// For clients of other services: back into absl so libs/ code can use it.
absl::Status FromGrpcStatus(const grpc::Status& status);

// For long library work inside a handler (the libs' check_interrupt): OK
// while the RPC runs; DEADLINE_EXCEEDED once the client's deadline has
// passed, CANCELLED once the client has gone, each naming `what`. The
// context must outlive the returned function.
std::function<absl::Status()> InterruptOf(const grpc::ServerContext& context,
                                          std::string_view what);

// InterruptOf's decision, at `now`, for a call that began at `start` with
// `deadline` (time_point::max() for none). A client whose own deadline
// fires cancels the call a little before ours does (ours is its timeout
// counted from when the request got here), so a cancel in the last half of
// the call's time and within 1 s of the deadline counts as the deadline.
absl::Status InterruptStatus(std::string_view what,
                             std::chrono::system_clock::time_point start,
                             std::chrono::system_clock::time_point now,
                             std::chrono::system_clock::time_point deadline,
                             bool cancelled);

// "OK", "INVALID_ARGUMENT", ... as in the gRPC status code names (metrics
// labels, the CLI's error line); "UNKNOWN" for a value outside the codes.
const char* StatusCodeName(grpc::StatusCode code);

}  // namespace visforce::service_kit

#endif  // VISFORCE_LIBS_SERVICE_KIT_STATUS_H_
