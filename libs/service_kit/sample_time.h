// SampleTime (common.proto) for a device sample: one place for every
// service that stamps what it received (NatNet frames, RDT records, RSI
// telegrams).
#ifndef VISFORCE_LIBS_SERVICE_KIT_SAMPLE_TIME_H_
#define VISFORCE_LIBS_SERVICE_KIT_SAMPLE_TIME_H_

#include <cstdint>

#include <google/protobuf/timestamp.pb.h>

#include "absl/time/time.h"
#include "visforce/v1/common.pb.h"

namespace visforce::service_kit {

// A wall-clock time as a protobuf Timestamp, to the nanosecond: the one
// conversion for the times a service stamps on what it received.
google::protobuf::Timestamp ToProtoTimestamp(absl::Time t);

// `receive_monotonic_s` is MonotonicSeconds() when the sample arrived; the
// wall time is estimated as the wall clock now minus the sample's age on
// the monotonic clock (so a sample replied late keeps its arrival time).
// `source_sequence`: NatNet frame number, RDT sequence, RSI IPOC.
v1::SampleTime ToSampleTime(double receive_monotonic_s,
                            uint64_t source_sequence);

}  // namespace visforce::service_kit

#endif  // VISFORCE_LIBS_SERVICE_KIT_SAMPLE_TIME_H_
