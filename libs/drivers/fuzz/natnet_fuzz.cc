// libFuzzer target: every NatNet decoder. The first byte picks the server
// version and up axis, the rest is the datagram.
#include <cstddef>
#include <cstdint>
#include <cstdlib>

#include "libs/drivers/natnet/natnet_codec.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace visforce::drivers::natnet;
  if (size < 1) return 0;
  static constexpr NatNetVersion kVersions[] = {
      {3, 0, 0, 0}, {3, 1, 0, 0}, {4, 0, 0, 0}, {4, 1, 0, 0}, {4, 2, 0, 0}};
  CodecOptions o;
  o.version = kVersions[(data[0] & 0x7F) % 5];
  o.up_axis = (data[0] & 0x80) ? UpAxis::kZUp : UpAxis::kYUp;
  absl::Span<const uint8_t> d(data + 1, size - 1);
  (void)SplitPacket(d);
  (void)DecodeConnect(d);
  absl::StatusOr<ServerInfo> info = DecodeServerInfo(d);
  if (info.ok()) (void)EncodeServerInfo(*info);
  absl::StatusOr<FrameOfData> frame = DecodeFrameOfData(d, o);
  if (frame.ok()) {
    absl::StatusOr<std::vector<uint8_t>> again = EncodeFrameOfData(*frame, o);
    if (again.ok()) (void)DecodeFrameOfData(*again, o);
  }
  absl::StatusOr<ModelDefinitions> defs = DecodeModelDefinitions(d, o);
  if (defs.ok()) {
    absl::StatusOr<std::vector<uint8_t>> again =
        EncodeModelDefinitions(*defs, o);
    if (again.ok()) (void)DecodeModelDefinitions(*again, o);
  }
  return 0;
}
