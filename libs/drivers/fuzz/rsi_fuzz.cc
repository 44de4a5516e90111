// libFuzzer target: the RSI telegram decoders, plus the invariant that a
// telegram we encode from a decoded state decodes back to the same IPOC.
#include <cstddef>
#include <cstdint>
#include <cstdlib>

#include "absl/strings/string_view.h"
#include "libs/drivers/rsi/rsi_codec.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace visforce::drivers::rsi;
  absl::string_view xml(reinterpret_cast<const char*>(data), size);
  absl::StatusOr<RobotState> state = DecodeRobotState(xml);
  if (state.ok()) {
    absl::StatusOr<std::string> again = EncodeRobotState(*state, 9);
    if (again.ok()) {
      absl::StatusOr<RobotState> back = DecodeRobotState(*again);
      if (!back.ok() || back->ipoc != state->ipoc) std::abort();
    }
  }
  absl::StatusOr<SensorReply> reply = DecodeSensorReply(xml);
  if (reply.ok()) {
    absl::StatusOr<std::string> again = EncodeSensorReply(*reply);
    if (again.ok()) {
      absl::StatusOr<SensorReply> back = DecodeSensorReply(*again);
      if (!back.ok() || back->ipoc != reply->ipoc ||
          back->stop != reply->stop) {
        std::abort();
      }
    }
  }
  return 0;
}
