// OptiTrack NatNet ("direct depacketization"), UDP, little-endian.
//
// Every datagram starts with a 4-byte header: uint16 message id, uint16
// payload byte count. Message ids: NAT_CONNECT 0, NAT_SERVERINFO 1,
// NAT_REQUEST 2, NAT_RESPONSE 3, NAT_REQUEST_MODELDEF 4, NAT_MODELDEF 5,
// NAT_REQUEST_FRAMEOFDATA 6, NAT_FRAMEOFDATA 7, NAT_MESSAGESTRING 8,
// NAT_DISCONNECT 9, NAT_KEEPALIVE 10, NAT_UNRECOGNIZED_REQUEST 100.
//
// The payload layout of model definitions and frames depends on the server's
// NatNet (bitstream) version, which the client learns from NAT_SERVERINFO;
// the decoders take it as an argument. Supported: 3.0 - 4.x. Version rules:
//   3.0+  no per-rigid-body marker lists in frames; labeled marker residual;
//         high-resolution timestamps in the frame suffix; rigid body
//         descriptions carry marker offsets and active labels.
//   4.0+  rigid body descriptions carry marker names.
//   4.1+  every data block of a frame (marker sets, other markers, rigid
//         bodies, skeletons, assets, labeled markers, force plates, devices)
//         has an int32 byte count after its element count; every model
//         description has an int32 byte count after its type; frames carry
//         asset data and a precision (PTP) timestamp.
//   4.2+  rigid body descriptions carry an orientation quaternion.
// In 4.1+ the byte counts are checked against what we parse, and a model
// description of an unknown type is skipped by its count.
//
// Frames: Motive streams Y-up by default; this codec returns our `world`
// frame, which is Z-up. With UpAxis::kYUp the mapping is the rotation of
// +90 deg about X:  p_world = (x, -z, y) for Motive's (x, y, z), and
// q_world_body = q_world_motive * q_motive_body with
// q_world_motive = (w, x, y, z) = (cos 45deg, sin 45deg, 0, 0) — a proper
// right-handed rotation (det +1). Body-frame quantities (marker offsets in a
// rigid body description, bone offsets relative to the parent bone) are left
// as they are: the body frame is Motive's own. UpAxis::kZUp (Motive set to
// stream Z-up) is the identity. Lengths are multiplied by metres_per_unit
// (1 for Motive's default metre streaming, 0.001 for millimetres).
//
// Every count and length is bounds-checked; an error names the field and the
// byte offset in the datagram. Non-finite floats in poses and markers are
// rejected. A quaternion whose norm is not within 10 % of 1 is rejected when
// the body is marked tracked; for an untracked body it is replaced by the
// identity (Motive may send zeros for bodies it lost).
#ifndef VISFORCE_LIBS_DRIVERS_NATNET_NATNET_CODEC_H_
#define VISFORCE_LIBS_DRIVERS_NATNET_NATNET_CODEC_H_

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/types/span.h"

namespace visforce::drivers::natnet {

enum class MessageId : uint16_t {
  kConnect = 0,
  kServerInfo = 1,
  kRequest = 2,
  kResponse = 3,
  kRequestModelDef = 4,
  kModelDef = 5,
  kRequestFrameOfData = 6,
  kFrameOfData = 7,
  kMessageString = 8,
  kDisconnect = 9,
  kKeepAlive = 10,
  kUnrecognizedRequest = 100,
};

inline constexpr uint16_t kDefaultCommandPort = 1510;
inline constexpr uint16_t kDefaultDataPort = 1511;
inline constexpr char kDefaultMulticastGroup[] = "239.255.42.99";
inline constexpr size_t kHeaderBytes = 4;
inline constexpr size_t kMaxPayloadBytes = 65535;  // uint16 byte count
inline constexpr size_t kNameFieldBytes = 256;     // char szName[256]

struct NatNetVersion {
  uint8_t major = 0, minor = 0, build = 0, revision = 0;
  bool AtLeast(int major_, int minor_) const {
    return major > major_ || (major == major_ && minor >= minor_);
  }
  friend bool operator==(const NatNetVersion& a, const NatNetVersion& b) {
    return a.major == b.major && a.minor == b.minor && a.build == b.build &&
           a.revision == b.revision;
  }
};

// OK for the versions the frame/model decoders understand (3.0 - 4.x).
absl::Status CheckSupportedVersion(const NatNetVersion& version);

enum class UpAxis { kYUp, kZUp };

struct CodecOptions {
  NatNetVersion version;  // the server's bitstream version
  UpAxis up_axis = UpAxis::kYUp;
  double metres_per_unit = 1.0;
};

// The header and the payload of one datagram. The payload view points into
// the caller's buffer. Bytes after the declared payload are ignored (counted
// in trailing_bytes).
struct PacketView {
  uint16_t message_id = 0;
  absl::Span<const uint8_t> payload;
  size_t trailing_bytes = 0;
};
absl::StatusOr<PacketView> SplitPacket(absl::Span<const uint8_t> datagram);

// --- connect / server info --------------------------------------------------

struct SenderInfo {
  std::string app_name;  // at most 255 bytes on the wire
  std::array<uint8_t, 4> app_version{};
  NatNetVersion natnet_version;
};

struct ConnectionOptions {
  bool subscribed_data_only = false;
  NatNetVersion bitstream_version;  // requested; 0.0.0.0 = server default
};

struct ConnectRequest {
  std::optional<SenderInfo> sender;          // absent in a bare 0-byte connect
  std::optional<ConnectionOptions> options;  // NatNet 4 clients send these
};

struct ServerInfo {
  SenderInfo sender;
  // NatNet 3+ servers append these to the sender block.
  bool has_connection_info = false;
  uint64_t high_res_clock_frequency = 0;  // ticks per second
  uint16_t data_port = 0;
  bool is_multicast = false;
  std::array<uint8_t, 4> multicast_address{};
};

absl::StatusOr<ConnectRequest> DecodeConnect(
    absl::Span<const uint8_t> datagram);
absl::StatusOr<ServerInfo> DecodeServerInfo(absl::Span<const uint8_t> datagram);

// --- frame of data ----------------------------------------------------------

struct MarkerSet {
  std::string name;
  std::vector<Eigen::Vector3d> p_world;
};

struct RigidBody {
  int32_t id = 0;
  Eigen::Vector3d p_world = Eigen::Vector3d::Zero();
  Eigen::Quaterniond q_world_body = Eigen::Quaterniond::Identity();
  double mean_marker_error = 0;  // m
  uint16_t params = 0;
  bool tracking_valid = false;  // params & 0x01
};

struct Skeleton {
  int32_t id = 0;
  std::vector<RigidBody> bones;
};

struct LabeledMarker {
  int32_t id = 0;  // model id in the high 16 bits, marker id in the low 16
  Eigen::Vector3d p_world = Eigen::Vector3d::Zero();
  double size = 0;      // m
  uint16_t params = 0;  // 0x01 occluded, 0x02 point-cloud solved,
                        // 0x04 model solved, 0x08 has model, 0x10 unlabeled,
                        // 0x20 active
  double residual = 0;  // m
  int32_t model_id() const { return id >> 16; }
  int32_t marker_id() const { return id & 0xFFFF; }
};

struct Asset {  // NatNet 4.1+
  int32_t id = 0;
  std::vector<RigidBody> rigid_bodies;
  std::vector<LabeledMarker> markers;
};

// A force plate or a device: per channel, the samples of this mocap frame.
struct AnalogDevice {
  int32_t id = 0;
  std::vector<std::vector<float>> channels;
};

struct FrameOfData {
  int32_t frame_number = 0;
  std::vector<MarkerSet> marker_sets;
  std::vector<Eigen::Vector3d> other_markers_world;  // legacy unlabeled
  std::vector<RigidBody> rigid_bodies;
  std::vector<Skeleton> skeletons;
  std::vector<Asset> assets;
  std::vector<LabeledMarker> labeled_markers;
  std::vector<AnalogDevice> force_plates;
  std::vector<AnalogDevice> devices;
  uint32_t timecode = 0;
  uint32_t timecode_sub = 0;
  double timestamp = 0;                    // s since Motive's start
  uint64_t camera_mid_exposure_ticks = 0;  // high-res clock ticks
  uint64_t camera_data_received_ticks = 0;
  uint64_t transmit_ticks = 0;
  uint32_t precision_timestamp_secs = 0;  // 4.1+, PTP; 0 if none
  uint32_t precision_timestamp_frac_secs = 0;
  uint16_t params = 0;
  bool recording() const { return params & 0x01; }
  bool models_changed() const { return params & 0x02; }
};

absl::StatusOr<FrameOfData> DecodeFrameOfData(
    absl::Span<const uint8_t> datagram, const CodecOptions& options);

// --- model definitions ------------------------------------------------------

struct MarkerSetDescription {
  std::string name;
  std::vector<std::string> marker_names;
};

struct RigidBodyMarker {
  Eigen::Vector3d p_body = Eigen::Vector3d::Zero();  // m, body frame
  int32_t active_label = 0;
  std::string name;  // 4.0+
};

struct RigidBodyDescription {
  std::string name;
  int32_t id = 0;
  int32_t parent_id = -1;
  Eigen::Vector3d offset_parent = Eigen::Vector3d::Zero();            // m
  Eigen::Quaterniond q_parent_body = Eigen::Quaterniond::Identity();  // 4.2+
  std::vector<RigidBodyMarker> markers;
};

struct SkeletonDescription {
  std::string name;
  int32_t id = 0;
  std::vector<RigidBodyDescription> bones;
};

struct ForcePlateDescription {
  int32_t id = 0;
  std::string serial;
  float width = 0, length = 0;
  std::array<float, 3> origin{};
  std::array<float, 144> calibration_matrix{};  // 12 x 12, row-major
  std::array<float, 12> corners{};              // 4 x 3
  int32_t plate_type = 0;
  int32_t channel_data_type = 0;
  std::vector<std::string> channel_names;
};

struct DeviceDescription {
  int32_t id = 0;
  std::string name;
  std::string serial;
  int32_t device_type = 0;
  int32_t channel_data_type = 0;
  std::vector<std::string> channel_names;
};

struct CameraDescription {
  std::string name;
  Eigen::Vector3d p_world = Eigen::Vector3d::Zero();
  Eigen::Quaterniond q_world_camera = Eigen::Quaterniond::Identity();
};

struct MarkerDescription {
  std::string name;
  int32_t id = 0;
  Eigen::Vector3d p = Eigen::Vector3d::Zero();  // m, as sent
  double size = 0;                              // m
  int16_t params = 0;
};

struct AssetDescription {  // 4.1+
  std::string name;
  int32_t type = 0;
  int32_t id = 0;
  std::vector<RigidBodyDescription> rigid_bodies;
  std::vector<MarkerDescription> markers;
};

struct ModelDefinitions {
  std::vector<MarkerSetDescription> marker_sets;
  std::vector<RigidBodyDescription> rigid_bodies;
  std::vector<SkeletonDescription> skeletons;
  std::vector<ForcePlateDescription> force_plates;
  std::vector<DeviceDescription> devices;
  std::vector<CameraDescription> cameras;
  std::vector<AssetDescription> assets;
  int skipped_unknown = 0;  // 4.1+ descriptions of unknown type
};

absl::StatusOr<ModelDefinitions> DecodeModelDefinitions(
    absl::Span<const uint8_t> datagram, const CodecOptions& options);

// --- encoders (the cell twin plays Motive; tests round-trip) ----------------

// A header-only packet: keep-alive, model-definition request, disconnect...
std::vector<uint8_t> EncodeEmpty(MessageId id);
// NAT_CONNECT with sender block and connection options (269-byte payload).
absl::StatusOr<std::vector<uint8_t>> EncodeConnect(
    const ConnectRequest& request);
// NAT_SERVERINFO with the NatNet 3+ connection info when present.
absl::StatusOr<std::vector<uint8_t>> EncodeServerInfo(const ServerInfo& info);
// Inverse of the decoders under the same options. Fails when the payload
// would exceed 65535 bytes, a name exceeds 255 bytes, or the version does not
// allow a field that is set (assets before 4.1).
absl::StatusOr<std::vector<uint8_t>> EncodeFrameOfData(
    const FrameOfData& frame, const CodecOptions& options);
absl::StatusOr<std::vector<uint8_t>> EncodeModelDefinitions(
    const ModelDefinitions& defs, const CodecOptions& options);

}  // namespace visforce::drivers::natnet

#endif  // VISFORCE_LIBS_DRIVERS_NATNET_NATNET_CODEC_H_
