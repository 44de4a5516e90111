#include "libs/service_kit/sample_time.h"

#include <google/protobuf/util/time_util.h>

#include "absl/time/clock.h"
#include "absl/time/time.h"
#include "libs/service_kit/clock.h"

namespace visforce::service_kit {

google::protobuf::Timestamp ToProtoTimestamp(absl::Time t) {
  return google::protobuf::util::TimeUtil::NanosecondsToTimestamp(
      absl::ToUnixNanos(t));
}

v1::SampleTime ToSampleTime(double receive_monotonic_s,
                            uint64_t source_sequence) {
  const double age_s = MonotonicSeconds() - receive_monotonic_s;
  const absl::Time received = absl::Now() - absl::Seconds(age_s);
  v1::SampleTime t;
  *t.mutable_wall_time() = ToProtoTimestamp(received);
  t.set_receive_monotonic_s(receive_monotonic_s);
  t.set_source_sequence(source_sequence);
  return t;
}

}  // namespace visforce::service_kit
