// The bounds every handler puts on what a request makes it loop over or
// echo back: counts of repeated fields, string lengths, durations. One
// helper, so each refusal reads the same way:
//   "samples: 20000 given, at most 10000 are accepted"
// and no message repeats an input of unbounded size (Echo).
// No gRPC: handlers map the status with ToGrpcStatus.
#ifndef VISFORCE_LIBS_SERVICE_KIT_REQUEST_LIMITS_H_
#define VISFORCE_LIBS_SERVICE_KIT_REQUEST_LIMITS_H_

#include <google/protobuf/duration.pb.h>

#include <cstddef>
#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"

namespace visforce::service_kit {

// Longest piece of a request's text that a message quotes.
inline constexpr size_t kMaxEchoBytes = 64;

// `text` as a message may quote it: at most kMaxEchoBytes (cut at a UTF-8
// character boundary, then "...(N bytes)"), control characters as '?'.
std::string Echo(absl::string_view text);

// INVALID_ARGUMENT unless min <= count <= max:
//   "<field>: <count> given, at most <max> are accepted"
//   "<field>: <count> given, at least <min> are needed"
absl::Status CheckCount(absl::string_view field, size_t count, size_t max,
                        size_t min = 0);

// INVALID_ARGUMENT if `text` is longer than `max_bytes`:
//   "<field>: 5000 bytes, at most 4096 are accepted"
absl::Status CheckLength(absl::string_view field, absl::string_view text,
                         size_t max_bytes);

// A request's Duration in seconds: unset or zero = `fallback`; negative,
// below `min_s` or beyond `max_s` is INVALID_ARGUMENT naming the field and
// the range.
absl::StatusOr<double> RequestSeconds(const google::protobuf::Duration& d,
                                      absl::string_view field, double fallback,
                                      double min_s, double max_s);

// A plain double of a request within [min, max] (`unit` for the message,
// e.g. "m"); non-finite is refused too.
absl::Status CheckRange(absl::string_view field, double value, double min,
                        double max, absl::string_view unit);

}  // namespace visforce::service_kit

#endif  // VISFORCE_LIBS_SERVICE_KIT_REQUEST_LIMITS_H_
