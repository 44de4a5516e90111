#include "libs/drivers/natnet/natnet_codec.h"

#include <cmath>
#include <utility>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "libs/drivers/common/byte_io.h"

namespace visforce::drivers::natnet {
namespace {

#define NN_CONCAT2(a, b) a##b
#define NN_CONCAT(a, b) NN_CONCAT2(a, b)
#define NN_ASSIGN_OR_RETURN_IMPL(tmp, lhs, expr) \
  auto tmp = (expr);                             \
  if (!tmp.ok()) return tmp.status();            \
  lhs = *std::move(tmp)
#define NN_ASSIGN_OR_RETURN(lhs, expr) \
  NN_ASSIGN_OR_RETURN_IMPL(NN_CONCAT(nn_status_, __LINE__), lhs, expr)
#define NN_RETURN_IF_ERROR(expr) \
  do {                           \
    absl::Status nn_s = (expr);  \
    if (!nn_s.ok()) return nn_s; \
  } while (0)

constexpr size_t kSenderBytes = kNameFieldBytes + 4 + 4;      // 264
constexpr size_t kConnectionOptionsBytes = 1 + 4;             // 5
constexpr size_t kServerConnectionInfoBytes = 8 + 2 + 1 + 4;  // 15
constexpr size_t kRigidBodyDataBytes = 4 + 12 + 16 + 4 + 2;   // 38
constexpr size_t kLabeledMarkerBytes = 4 + 12 + 4 + 2 + 4;    // 26

absl::Status Annotate(const absl::Status& s, absl::string_view context) {
  return absl::Status(s.code(), absl::StrCat(context, ": ", s.message()));
}

bool HasBlockSizes(const NatNetVersion& v) { return v.AtLeast(4, 1); }

// The world <- Motive mapping chosen by the options (see the header).
class Axes {
 public:
  explicit Axes(const CodecOptions& o) : scale_(o.metres_per_unit) {
    if (o.up_axis == UpAxis::kYUp) {
      const double h = std::sqrt(0.5);
      q_world_motive_ = Eigen::Quaterniond(h, h, 0, 0);  // +90 deg about X
    } else {
      q_world_motive_ = Eigen::Quaterniond::Identity();
    }
    R_world_motive_ = q_world_motive_.toRotationMatrix();
  }
  Eigen::Vector3d PointToWorld(const Eigen::Vector3d& p) const {
    return scale_ * (R_world_motive_ * p);
  }
  Eigen::Vector3d PointFromWorld(const Eigen::Vector3d& p) const {
    return (R_world_motive_.transpose() * p) / scale_;
  }
  Eigen::Quaterniond RotToWorld(const Eigen::Quaterniond& q) const {
    return q_world_motive_ * q;
  }
  Eigen::Quaterniond RotFromWorld(const Eigen::Quaterniond& q) const {
    return q_world_motive_.conjugate() * q;
  }
  double scale() const { return scale_; }

 private:
  double scale_;
  Eigen::Quaterniond q_world_motive_;
  Eigen::Matrix3d R_world_motive_;
};

absl::Status CheckOptions(const CodecOptions& o) {
  NN_RETURN_IF_ERROR(CheckSupportedVersion(o.version));
  if (!std::isfinite(o.metres_per_unit) || o.metres_per_unit <= 0) {
    return absl::InvalidArgumentError(absl::StrCat(
        "metres_per_unit must be finite and > 0, got ", o.metres_per_unit));
  }
  return absl::OkStatus();
}

absl::StatusOr<float> FiniteF32(ByteReader& r, absl::string_view what) {
  size_t at = r.offset();
  NN_ASSIGN_OR_RETURN(float v, r.F32(what));
  if (!std::isfinite(v)) {
    return absl::InvalidArgumentError(
        absl::StrCat(what, ": non-finite value ", v, " at offset ", at));
  }
  return v;
}

absl::StatusOr<Eigen::Vector3d> ReadVec3(ByteReader& r,
                                         absl::string_view what) {
  Eigen::Vector3d v;
  static constexpr const char* kAxis[3] = {" x", " y", " z"};
  for (int i = 0; i < 3; ++i) {
    size_t at = r.offset();
    NN_ASSIGN_OR_RETURN(float f, r.F32(what));
    if (!std::isfinite(f)) {
      return absl::InvalidArgumentError(absl::StrCat(
          what, kAxis[i], ": non-finite value ", f, " at offset ", at));
    }
    v[i] = f;
  }
  return v;
}

// Reads qx qy qz qw (NatNet order).
absl::StatusOr<Eigen::Quaterniond> ReadQuatRaw(ByteReader& r,
                                               absl::string_view what) {
  double c[4];
  static constexpr const char* kName[4] = {" qx", " qy", " qz", " qw"};
  for (int i = 0; i < 4; ++i) {
    size_t at = r.offset();
    NN_ASSIGN_OR_RETURN(float f, r.F32(what));
    if (!std::isfinite(f)) {
      return absl::InvalidArgumentError(absl::StrCat(
          what, kName[i], ": non-finite value ", f, " at offset ", at));
    }
    c[i] = f;
  }
  return Eigen::Quaterniond(c[3], c[0], c[1], c[2]);
}

// Normalizes a wire quaternion; see the header for the untracked rule.
absl::StatusOr<Eigen::Quaterniond> CheckedUnit(const Eigen::Quaterniond& q,
                                               bool tracked,
                                               absl::string_view what) {
  const double n = q.norm();
  if (std::abs(n - 1.0) <= 0.1) return q.normalized();
  if (!tracked) return Eigen::Quaterniond::Identity();
  return absl::InvalidArgumentError(absl::StrCat(
      what, ": quaternion norm ", n, " is not 1 for a tracked body"));
}

void WriteVec3(ByteWriter& w, const Eigen::Vector3d& v) {
  for (int i = 0; i < 3; ++i) w.F32FromDouble(v[i]);
}
void WriteQuat(ByteWriter& w, const Eigen::Quaterniond& q) {
  w.F32FromDouble(q.x());
  w.F32FromDouble(q.y());
  w.F32FromDouble(q.z());
  w.F32FromDouble(q.w());
}

absl::Status CheckName(absl::string_view s, absl::string_view what) {
  if (s.size() >= kNameFieldBytes) {
    return absl::InvalidArgumentError(
        absl::StrCat(what, " '", s.substr(0, 32), "...' is ", s.size(),
                     " bytes; NatNet names are at most 255"));
  }
  if (s.find('\0') != absl::string_view::npos) {
    return absl::InvalidArgumentError(
        absl::StrCat(what, " contains a NUL byte"));
  }
  return absl::OkStatus();
}

// Reads a datagram header and limits the reader to the declared payload.
absl::StatusOr<uint16_t> OpenPacket(ByteReader& r) {
  NN_ASSIGN_OR_RETURN(uint16_t id, r.U16("message id"));
  NN_ASSIGN_OR_RETURN(uint16_t n, r.U16("payload byte count"));
  NN_RETURN_IF_ERROR(r.PushLimit(n, "payload").status());
  return id;
}

absl::Status ExpectMessage(uint16_t got, MessageId want,
                           absl::string_view what) {
  if (got != static_cast<uint16_t>(want)) {
    return absl::InvalidArgumentError(
        absl::StrCat(what, ": message id is ", got, ", expected ",
                     static_cast<uint16_t>(want)));
  }
  return absl::OkStatus();
}

// Writes the header; FinishPacket fills in the payload size.
ByteWriter StartPacket(MessageId id) {
  ByteWriter w(ByteOrder::kLittle);
  w.U16(static_cast<uint16_t>(id));
  w.U16(0);
  return w;
}

absl::StatusOr<std::vector<uint8_t>> FinishPacket(ByteWriter& w) {
  if (w.range_error()) {
    return absl::InvalidArgumentError(
        "a value to encode is not finite or exceeds the float32 range");
  }
  const size_t payload = w.size() - kHeaderBytes;
  if (payload > kMaxPayloadBytes) {
    return absl::InvalidArgumentError(
        absl::StrCat("NatNet payload of ", payload,
                     " bytes exceeds the 65535 a uint16 count can state"));
  }
  w.PatchU16(2, static_cast<uint16_t>(payload));
  return std::move(w.bytes());
}

// ---- frame parsing ----------------------------------------------------------

// One data block of a frame: int32 count, [4.1+: int32 byte count], then
// `count` elements parsed by `element(i)`.
template <typename F>
absl::Status ReadBlock(ByteReader& r, const CodecOptions& o,
                       absl::string_view block, size_t min_element_bytes,
                       F&& element) {
  const size_t count_at = r.offset();
  NN_ASSIGN_OR_RETURN(int32_t count, r.I32("count"));
  if (count < 0) {
    return absl::InvalidArgumentError(absl::StrCat(
        block, ": negative count ", count, " at offset ", count_at));
  }
  size_t old_end = r.end();
  size_t body_start = 0;
  uint32_t declared = 0;
  const bool sized = HasBlockSizes(o.version);
  if (sized) {
    NN_ASSIGN_OR_RETURN(declared, r.U32("byte count"));
    body_start = r.offset();
    absl::StatusOr<size_t> prev = r.PushLimit(declared, block);
    if (!prev.ok()) return prev.status();
    old_end = *prev;
  }
  if (static_cast<uint64_t>(count) * min_element_bytes > r.remaining()) {
    return absl::InvalidArgumentError(absl::StrCat(
        block, ": count ", count, " at offset ", count_at, " needs at least ",
        static_cast<uint64_t>(count) * min_element_bytes, " bytes, only ",
        r.remaining(), " remain"));
  }
  for (int32_t i = 0; i < count; ++i) {
    absl::Status s = element(i);
    if (!s.ok()) return Annotate(s, absl::StrCat(block, "[", i, "]"));
  }
  if (sized) {
    if (r.remaining() != 0) {
      return absl::InvalidArgumentError(absl::StrCat(
          block, ": declares ", declared, " bytes at offset ", body_start,
          " but its ", count, " elements use ", r.offset() - body_start));
    }
    r.PopLimit(old_end);
  }
  return absl::OkStatus();
}

absl::StatusOr<RigidBody> ReadRigidBody(ByteReader& r, const Axes& axes) {
  RigidBody rb;
  NN_ASSIGN_OR_RETURN(rb.id, r.I32("id"));
  NN_ASSIGN_OR_RETURN(Eigen::Vector3d p, ReadVec3(r, "position"));
  NN_ASSIGN_OR_RETURN(Eigen::Quaterniond q, ReadQuatRaw(r, "orientation"));
  NN_ASSIGN_OR_RETURN(float err, FiniteF32(r, "mean marker error"));
  NN_ASSIGN_OR_RETURN(rb.params, r.U16("params"));
  rb.tracking_valid = (rb.params & 0x01) != 0;
  NN_ASSIGN_OR_RETURN(
      Eigen::Quaterniond qu,
      CheckedUnit(q, rb.tracking_valid, absl::StrCat("rigid body id ", rb.id)));
  rb.p_world = axes.PointToWorld(p);
  rb.q_world_body = axes.RotToWorld(qu);
  rb.mean_marker_error = err * axes.scale();
  return rb;
}

absl::StatusOr<LabeledMarker> ReadLabeledMarker(ByteReader& r,
                                                const Axes& axes) {
  LabeledMarker m;
  NN_ASSIGN_OR_RETURN(m.id, r.I32("id"));
  NN_ASSIGN_OR_RETURN(Eigen::Vector3d p, ReadVec3(r, "position"));
  NN_ASSIGN_OR_RETURN(float size, FiniteF32(r, "size"));
  NN_ASSIGN_OR_RETURN(m.params, r.U16("params"));
  NN_ASSIGN_OR_RETURN(float residual, FiniteF32(r, "residual"));
  m.p_world = axes.PointToWorld(p);
  m.size = size * axes.scale();
  m.residual = residual * axes.scale();
  return m;
}

absl::StatusOr<AnalogDevice> ReadAnalog(ByteReader& r) {
  AnalogDevice d;
  NN_ASSIGN_OR_RETURN(d.id, r.I32("id"));
  NN_ASSIGN_OR_RETURN(int32_t nch, r.Count("channel count", 4));
  d.channels.resize(nch);
  for (int32_t c = 0; c < nch; ++c) {
    absl::StatusOr<int32_t> nf = r.Count("sample count", 4);
    if (!nf.ok()) return Annotate(nf.status(), absl::StrCat("channel ", c));
    d.channels[c].reserve(*nf);
    for (int32_t k = 0; k < *nf; ++k) {
      absl::StatusOr<float> v = FiniteF32(r, "sample");
      if (!v.ok()) {
        return Annotate(v.status(), absl::StrCat("channel ", c, " sample ", k));
      }
      d.channels[c].push_back(*v);
    }
  }
  return d;
}

// ---- model description parsing ----------------------------------------------

absl::StatusOr<RigidBodyDescription> ReadRigidBodyDescription(
    ByteReader& r, const CodecOptions& o, const Axes& axes) {
  RigidBodyDescription d;
  NN_ASSIGN_OR_RETURN(d.name, r.CString("name"));
  NN_ASSIGN_OR_RETURN(d.id, r.I32("id"));
  NN_ASSIGN_OR_RETURN(d.parent_id, r.I32("parent id"));
  NN_ASSIGN_OR_RETURN(Eigen::Vector3d offset, ReadVec3(r, "offset"));
  d.offset_parent = offset * axes.scale();
  if (o.version.AtLeast(4, 2)) {
    NN_ASSIGN_OR_RETURN(Eigen::Quaterniond q, ReadQuatRaw(r, "orientation"));
    NN_ASSIGN_OR_RETURN(d.q_parent_body,
                        CheckedUnit(q, true, "rigid body description"));
  }
  const bool names = o.version.major >= 4;
  NN_ASSIGN_OR_RETURN(int32_t n, r.Count("marker count", names ? 17 : 16));
  d.markers.resize(n);
  for (int32_t i = 0; i < n; ++i) {
    absl::StatusOr<Eigen::Vector3d> p = ReadVec3(r, "marker offset");
    if (!p.ok()) return Annotate(p.status(), absl::StrCat("marker ", i));
    d.markers[i].p_body = *p * axes.scale();
  }
  for (int32_t i = 0; i < n; ++i) {
    absl::StatusOr<int32_t> label = r.I32("active label");
    if (!label.ok())
      return Annotate(label.status(), absl::StrCat("marker ", i));
    d.markers[i].active_label = *label;
  }
  if (names) {
    for (int32_t i = 0; i < n; ++i) {
      absl::StatusOr<std::string> s = r.CString("marker name");
      if (!s.ok()) return Annotate(s.status(), absl::StrCat("marker ", i));
      d.markers[i].name = *std::move(s);
    }
  }
  return d;
}

absl::StatusOr<MarkerSetDescription> ReadMarkerSetDescription(ByteReader& r) {
  MarkerSetDescription d;
  NN_ASSIGN_OR_RETURN(d.name, r.CString("name"));
  NN_ASSIGN_OR_RETURN(int32_t n, r.Count("marker count", 1));
  d.marker_names.reserve(n);
  for (int32_t i = 0; i < n; ++i) {
    absl::StatusOr<std::string> s = r.CString("marker name");
    if (!s.ok()) return Annotate(s.status(), absl::StrCat("marker ", i));
    d.marker_names.push_back(*std::move(s));
  }
  return d;
}

absl::StatusOr<SkeletonDescription> ReadSkeletonDescription(
    ByteReader& r, const CodecOptions& o, const Axes& axes) {
  SkeletonDescription d;
  NN_ASSIGN_OR_RETURN(d.name, r.CString("name"));
  NN_ASSIGN_OR_RETURN(d.id, r.I32("id"));
  NN_ASSIGN_OR_RETURN(int32_t n, r.Count("bone count", 24));
  d.bones.reserve(n);
  for (int32_t i = 0; i < n; ++i) {
    absl::StatusOr<RigidBodyDescription> b =
        ReadRigidBodyDescription(r, o, axes);
    if (!b.ok()) return Annotate(b.status(), absl::StrCat("bone ", i));
    d.bones.push_back(*std::move(b));
  }
  return d;
}

absl::StatusOr<std::vector<std::string>> ReadChannelNames(ByteReader& r) {
  NN_ASSIGN_OR_RETURN(int32_t n, r.Count("channel count", 1));
  std::vector<std::string> names;
  names.reserve(n);
  for (int32_t i = 0; i < n; ++i) {
    absl::StatusOr<std::string> s = r.CString("channel name");
    if (!s.ok()) return Annotate(s.status(), absl::StrCat("channel ", i));
    names.push_back(*std::move(s));
  }
  return names;
}

absl::StatusOr<ForcePlateDescription> ReadForcePlateDescription(ByteReader& r) {
  ForcePlateDescription d;
  NN_ASSIGN_OR_RETURN(d.id, r.I32("id"));
  NN_ASSIGN_OR_RETURN(d.serial, r.CString("serial"));
  NN_ASSIGN_OR_RETURN(d.width, FiniteF32(r, "width"));
  NN_ASSIGN_OR_RETURN(d.length, FiniteF32(r, "length"));
  for (float& f : d.origin) {
    NN_ASSIGN_OR_RETURN(f, FiniteF32(r, "origin"));
  }
  for (float& f : d.calibration_matrix) {
    NN_ASSIGN_OR_RETURN(f, FiniteF32(r, "calibration matrix"));
  }
  for (float& f : d.corners) {
    NN_ASSIGN_OR_RETURN(f, FiniteF32(r, "corners"));
  }
  NN_ASSIGN_OR_RETURN(d.plate_type, r.I32("plate type"));
  NN_ASSIGN_OR_RETURN(d.channel_data_type, r.I32("channel data type"));
  NN_ASSIGN_OR_RETURN(d.channel_names, ReadChannelNames(r));
  return d;
}

absl::StatusOr<DeviceDescription> ReadDeviceDescription(ByteReader& r) {
  DeviceDescription d;
  NN_ASSIGN_OR_RETURN(d.id, r.I32("id"));
  NN_ASSIGN_OR_RETURN(d.name, r.CString("name"));
  NN_ASSIGN_OR_RETURN(d.serial, r.CString("serial"));
  NN_ASSIGN_OR_RETURN(d.device_type, r.I32("device type"));
  NN_ASSIGN_OR_RETURN(d.channel_data_type, r.I32("channel data type"));
  NN_ASSIGN_OR_RETURN(d.channel_names, ReadChannelNames(r));
  return d;
}

absl::StatusOr<CameraDescription> ReadCameraDescription(ByteReader& r,
                                                        const Axes& axes) {
  CameraDescription d;
  NN_ASSIGN_OR_RETURN(d.name, r.CString("name"));
  NN_ASSIGN_OR_RETURN(Eigen::Vector3d p, ReadVec3(r, "position"));
  NN_ASSIGN_OR_RETURN(Eigen::Quaterniond q, ReadQuatRaw(r, "orientation"));
  NN_ASSIGN_OR_RETURN(Eigen::Quaterniond qu,
                      CheckedUnit(q, true, absl::StrCat("camera ", d.name)));
  d.p_world = axes.PointToWorld(p);
  d.q_world_camera = axes.RotToWorld(qu);
  return d;
}

absl::StatusOr<AssetDescription> ReadAssetDescription(ByteReader& r,
                                                      const CodecOptions& o,
                                                      const Axes& axes) {
  AssetDescription d;
  NN_ASSIGN_OR_RETURN(d.name, r.CString("name"));
  NN_ASSIGN_OR_RETURN(d.type, r.I32("asset type"));
  NN_ASSIGN_OR_RETURN(d.id, r.I32("id"));
  NN_ASSIGN_OR_RETURN(int32_t nrb, r.Count("rigid body count", 24));
  d.rigid_bodies.reserve(nrb);
  for (int32_t i = 0; i < nrb; ++i) {
    absl::StatusOr<RigidBodyDescription> b =
        ReadRigidBodyDescription(r, o, axes);
    if (!b.ok()) return Annotate(b.status(), absl::StrCat("rigid body ", i));
    d.rigid_bodies.push_back(*std::move(b));
  }
  NN_ASSIGN_OR_RETURN(int32_t nm, r.Count("marker count", 1 + 4 + 12 + 4 + 2));
  d.markers.reserve(nm);
  for (int32_t i = 0; i < nm; ++i) {
    MarkerDescription m;
    absl::Status s = [&]() -> absl::Status {
      NN_ASSIGN_OR_RETURN(m.name, r.CString("name"));
      NN_ASSIGN_OR_RETURN(m.id, r.I32("id"));
      NN_ASSIGN_OR_RETURN(Eigen::Vector3d p, ReadVec3(r, "position"));
      NN_ASSIGN_OR_RETURN(float size, FiniteF32(r, "size"));
      NN_ASSIGN_OR_RETURN(m.params, r.I16("params"));
      m.p = p * axes.scale();
      m.size = size * axes.scale();
      return absl::OkStatus();
    }();
    if (!s.ok()) return Annotate(s, absl::StrCat("marker ", i));
    d.markers.push_back(std::move(m));
  }
  return d;
}

// ---- encoders
// -----------------------------------------------------------------

// Writes a block's count (and 4.1+ byte count); Close patches the size.
class BlockWriter {
 public:
  BlockWriter(ByteWriter& w, const CodecOptions& o, size_t count) : w_(w) {
    w_.I32(static_cast<int32_t>(count));
    sized_ = HasBlockSizes(o.version);
    if (sized_) {
      size_at_ = w_.size();
      w_.U32(0);
    }
  }
  void Close() {
    if (sized_) {
      w_.PatchU32(size_at_, static_cast<uint32_t>(w_.size() - size_at_ - 4));
    }
  }

 private:
  ByteWriter& w_;
  bool sized_ = false;
  size_t size_at_ = 0;
};

void WriteRigidBody(ByteWriter& w, const RigidBody& rb, const Axes& axes) {
  w.I32(rb.id);
  WriteVec3(w, axes.PointFromWorld(rb.p_world));
  WriteQuat(w, axes.RotFromWorld(rb.q_world_body));
  w.F32FromDouble(rb.mean_marker_error / axes.scale());
  uint16_t params = rb.params;
  params = rb.tracking_valid ? (params | 0x01) : (params & ~0x01);
  w.U16(params);
}

void WriteLabeledMarker(ByteWriter& w, const LabeledMarker& m,
                        const Axes& axes) {
  w.I32(m.id);
  WriteVec3(w, axes.PointFromWorld(m.p_world));
  w.F32FromDouble(m.size / axes.scale());
  w.U16(m.params);
  w.F32FromDouble(m.residual / axes.scale());
}

void WriteAnalog(ByteWriter& w, const AnalogDevice& d) {
  w.I32(d.id);
  w.I32(static_cast<int32_t>(d.channels.size()));
  for (const std::vector<float>& ch : d.channels) {
    w.I32(static_cast<int32_t>(ch.size()));
    for (float v : ch) w.F32FromDouble(v);
  }
}

absl::Status WriteRigidBodyDescription(ByteWriter& w,
                                       const RigidBodyDescription& d,
                                       const CodecOptions& o,
                                       const Axes& axes) {
  NN_RETURN_IF_ERROR(CheckName(d.name, "rigid body name"));
  w.CString(d.name);
  w.I32(d.id);
  w.I32(d.parent_id);
  WriteVec3(w, d.offset_parent / axes.scale());
  if (o.version.AtLeast(4, 2)) WriteQuat(w, d.q_parent_body);
  w.I32(static_cast<int32_t>(d.markers.size()));
  for (const RigidBodyMarker& m : d.markers) {
    WriteVec3(w, m.p_body / axes.scale());
  }
  for (const RigidBodyMarker& m : d.markers) w.I32(m.active_label);
  if (o.version.major >= 4) {
    for (const RigidBodyMarker& m : d.markers) {
      NN_RETURN_IF_ERROR(CheckName(m.name, "marker name"));
      w.CString(m.name);
    }
  }
  return absl::OkStatus();
}

absl::Status WriteNames(ByteWriter& w, const std::vector<std::string>& names,
                        absl::string_view what) {
  w.I32(static_cast<int32_t>(names.size()));
  for (const std::string& s : names) {
    NN_RETURN_IF_ERROR(CheckName(s, what));
    w.CString(s);
  }
  return absl::OkStatus();
}

}  // namespace

absl::Status CheckSupportedVersion(const NatNetVersion& v) {
  if (v.major == 3 || v.major == 4) return absl::OkStatus();
  return absl::FailedPreconditionError(absl::StrCat(
      "NatNet version ", v.major, ".", v.minor, ".", v.build, ".", v.revision,
      " is not supported (3.0 - 4.x); read the server info first"));
}

absl::StatusOr<PacketView> SplitPacket(absl::Span<const uint8_t> datagram) {
  ByteReader r(datagram, ByteOrder::kLittle);
  NN_ASSIGN_OR_RETURN(uint16_t id, OpenPacket(r));
  PacketView v;
  v.message_id = id;
  v.payload = datagram.subspan(kHeaderBytes, r.remaining());
  v.trailing_bytes = datagram.size() - kHeaderBytes - r.remaining();
  return v;
}

absl::StatusOr<ConnectRequest> DecodeConnect(
    absl::Span<const uint8_t> datagram) {
  ByteReader r(datagram, ByteOrder::kLittle);
  NN_ASSIGN_OR_RETURN(uint16_t id, OpenPacket(r));
  NN_RETURN_IF_ERROR(ExpectMessage(id, MessageId::kConnect, "NAT_CONNECT"));
  ConnectRequest req;
  const size_t n = r.remaining();
  if (n == 0) return req;
  SenderInfo s;
  if (n < kSenderBytes) {
    // Old clients send a short NUL-terminated greeting ("Ping").
    NN_ASSIGN_OR_RETURN(s.app_name, r.CString("NAT_CONNECT greeting"));
    req.sender = std::move(s);
    return req;
  }
  NN_ASSIGN_OR_RETURN(s.app_name, r.FixedString(kNameFieldBytes, "app name"));
  for (uint8_t& b : s.app_version) {
    NN_ASSIGN_OR_RETURN(b, r.U8("app version"));
  }
  NN_ASSIGN_OR_RETURN(s.natnet_version.major, r.U8("natnet version"));
  NN_ASSIGN_OR_RETURN(s.natnet_version.minor, r.U8("natnet version"));
  NN_ASSIGN_OR_RETURN(s.natnet_version.build, r.U8("natnet version"));
  NN_ASSIGN_OR_RETURN(s.natnet_version.revision, r.U8("natnet version"));
  req.sender = std::move(s);
  if (r.remaining() >= kConnectionOptionsBytes) {
    ConnectionOptions opt;
    NN_ASSIGN_OR_RETURN(uint8_t sub, r.U8("subscribed data only"));
    opt.subscribed_data_only = sub != 0;
    NN_ASSIGN_OR_RETURN(opt.bitstream_version.major, r.U8("bitstream version"));
    NN_ASSIGN_OR_RETURN(opt.bitstream_version.minor, r.U8("bitstream version"));
    NN_ASSIGN_OR_RETURN(opt.bitstream_version.build, r.U8("bitstream version"));
    NN_ASSIGN_OR_RETURN(opt.bitstream_version.revision,
                        r.U8("bitstream version"));
    req.options = opt;
  }
  return req;
}

absl::StatusOr<ServerInfo> DecodeServerInfo(
    absl::Span<const uint8_t> datagram) {
  ByteReader r(datagram, ByteOrder::kLittle);
  NN_ASSIGN_OR_RETURN(uint16_t id, OpenPacket(r));
  NN_RETURN_IF_ERROR(
      ExpectMessage(id, MessageId::kServerInfo, "NAT_SERVERINFO"));
  const size_t n = r.remaining();
  if (n != kSenderBytes && n < kSenderBytes + kServerConnectionInfoBytes) {
    return absl::InvalidArgumentError(
        absl::StrCat("NAT_SERVERINFO payload is ", n, " bytes; expected ",
                     kSenderBytes, " (sender only) or at least ",
                     kSenderBytes + kServerConnectionInfoBytes));
  }
  ServerInfo info;
  NN_ASSIGN_OR_RETURN(info.sender.app_name,
                      r.FixedString(kNameFieldBytes, "app name"));
  for (uint8_t& b : info.sender.app_version) {
    NN_ASSIGN_OR_RETURN(b, r.U8("app version"));
  }
  NatNetVersion& v = info.sender.natnet_version;
  NN_ASSIGN_OR_RETURN(v.major, r.U8("natnet version"));
  NN_ASSIGN_OR_RETURN(v.minor, r.U8("natnet version"));
  NN_ASSIGN_OR_RETURN(v.build, r.U8("natnet version"));
  NN_ASSIGN_OR_RETURN(v.revision, r.U8("natnet version"));
  if (r.remaining() >= kServerConnectionInfoBytes) {
    info.has_connection_info = true;
    NN_ASSIGN_OR_RETURN(info.high_res_clock_frequency,
                        r.U64("high-res clock frequency"));
    NN_ASSIGN_OR_RETURN(info.data_port, r.U16("data port"));
    NN_ASSIGN_OR_RETURN(uint8_t mc, r.U8("multicast flag"));
    info.is_multicast = mc != 0;
    for (uint8_t& b : info.multicast_address) {
      NN_ASSIGN_OR_RETURN(b, r.U8("multicast address"));
    }
  }
  return info;
}

absl::StatusOr<FrameOfData> DecodeFrameOfData(
    absl::Span<const uint8_t> datagram, const CodecOptions& o) {
  NN_RETURN_IF_ERROR(CheckOptions(o));
  const Axes axes(o);
  ByteReader r(datagram, ByteOrder::kLittle);
  absl::Status s = [&]() -> absl::Status {
    NN_ASSIGN_OR_RETURN(uint16_t id, OpenPacket(r));
    return ExpectMessage(id, MessageId::kFrameOfData, "NAT_FRAMEOFDATA");
  }();
  if (!s.ok()) return s;
  FrameOfData f;
  s = [&]() -> absl::Status {
    NN_ASSIGN_OR_RETURN(f.frame_number, r.I32("frame number"));
    NN_RETURN_IF_ERROR(
        ReadBlock(r, o, "marker sets", 5, [&](int32_t) -> absl::Status {
          MarkerSet ms;
          NN_ASSIGN_OR_RETURN(ms.name, r.CString("name"));
          NN_ASSIGN_OR_RETURN(int32_t n, r.Count("marker count", 12));
          ms.p_world.reserve(n);
          for (int32_t k = 0; k < n; ++k) {
            absl::StatusOr<Eigen::Vector3d> p = ReadVec3(r, "marker");
            if (!p.ok())
              return Annotate(p.status(), absl::StrCat("marker ", k));
            ms.p_world.push_back(axes.PointToWorld(*p));
          }
          f.marker_sets.push_back(std::move(ms));
          return absl::OkStatus();
        }));
    NN_RETURN_IF_ERROR(
        ReadBlock(r, o, "other markers", 12, [&](int32_t) -> absl::Status {
          NN_ASSIGN_OR_RETURN(Eigen::Vector3d p, ReadVec3(r, "marker"));
          f.other_markers_world.push_back(axes.PointToWorld(p));
          return absl::OkStatus();
        }));
    NN_RETURN_IF_ERROR(ReadBlock(r, o, "rigid bodies", kRigidBodyDataBytes,
                                 [&](int32_t) -> absl::Status {
                                   NN_ASSIGN_OR_RETURN(RigidBody rb,
                                                       ReadRigidBody(r, axes));
                                   f.rigid_bodies.push_back(std::move(rb));
                                   return absl::OkStatus();
                                 }));
    NN_RETURN_IF_ERROR(
        ReadBlock(r, o, "skeletons", 8, [&](int32_t) -> absl::Status {
          Skeleton sk;
          NN_ASSIGN_OR_RETURN(sk.id, r.I32("id"));
          NN_ASSIGN_OR_RETURN(int32_t n,
                              r.Count("bone count", kRigidBodyDataBytes));
          sk.bones.reserve(n);
          for (int32_t k = 0; k < n; ++k) {
            absl::StatusOr<RigidBody> b = ReadRigidBody(r, axes);
            if (!b.ok()) return Annotate(b.status(), absl::StrCat("bone ", k));
            sk.bones.push_back(*std::move(b));
          }
          f.skeletons.push_back(std::move(sk));
          return absl::OkStatus();
        }));
    if (o.version.AtLeast(4, 1)) {
      NN_RETURN_IF_ERROR(
          ReadBlock(r, o, "assets", 12, [&](int32_t) -> absl::Status {
            Asset a;
            NN_ASSIGN_OR_RETURN(a.id, r.I32("id"));
            NN_ASSIGN_OR_RETURN(
                int32_t nrb, r.Count("rigid body count", kRigidBodyDataBytes));
            for (int32_t k = 0; k < nrb; ++k) {
              absl::StatusOr<RigidBody> b = ReadRigidBody(r, axes);
              if (!b.ok()) {
                return Annotate(b.status(), absl::StrCat("rigid body ", k));
              }
              a.rigid_bodies.push_back(*std::move(b));
            }
            NN_ASSIGN_OR_RETURN(int32_t nm,
                                r.Count("marker count", kLabeledMarkerBytes));
            for (int32_t k = 0; k < nm; ++k) {
              absl::StatusOr<LabeledMarker> m = ReadLabeledMarker(r, axes);
              if (!m.ok())
                return Annotate(m.status(), absl::StrCat("marker ", k));
              a.markers.push_back(*std::move(m));
            }
            f.assets.push_back(std::move(a));
            return absl::OkStatus();
          }));
    }
    NN_RETURN_IF_ERROR(ReadBlock(
        r, o, "labeled markers", kLabeledMarkerBytes,
        [&](int32_t) -> absl::Status {
          NN_ASSIGN_OR_RETURN(LabeledMarker m, ReadLabeledMarker(r, axes));
          f.labeled_markers.push_back(std::move(m));
          return absl::OkStatus();
        }));
    NN_RETURN_IF_ERROR(
        ReadBlock(r, o, "force plates", 8, [&](int32_t) -> absl::Status {
          NN_ASSIGN_OR_RETURN(AnalogDevice d, ReadAnalog(r));
          f.force_plates.push_back(std::move(d));
          return absl::OkStatus();
        }));
    NN_RETURN_IF_ERROR(
        ReadBlock(r, o, "devices", 8, [&](int32_t) -> absl::Status {
          NN_ASSIGN_OR_RETURN(AnalogDevice d, ReadAnalog(r));
          f.devices.push_back(std::move(d));
          return absl::OkStatus();
        }));
    // Suffix.
    NN_ASSIGN_OR_RETURN(f.timecode, r.U32("timecode"));
    NN_ASSIGN_OR_RETURN(f.timecode_sub, r.U32("timecode sub"));
    size_t ts_at = r.offset();
    NN_ASSIGN_OR_RETURN(f.timestamp, r.F64("timestamp"));
    if (!std::isfinite(f.timestamp)) {
      return absl::InvalidArgumentError(
          absl::StrCat("timestamp: non-finite at offset ", ts_at));
    }
    NN_ASSIGN_OR_RETURN(f.camera_mid_exposure_ticks,
                        r.U64("camera mid-exposure timestamp"));
    NN_ASSIGN_OR_RETURN(f.camera_data_received_ticks,
                        r.U64("camera data received timestamp"));
    NN_ASSIGN_OR_RETURN(f.transmit_ticks, r.U64("transmit timestamp"));
    if (o.version.AtLeast(4, 1)) {
      NN_ASSIGN_OR_RETURN(f.precision_timestamp_secs,
                          r.U32("precision timestamp seconds"));
      NN_ASSIGN_OR_RETURN(f.precision_timestamp_frac_secs,
                          r.U32("precision timestamp fraction"));
    }
    NN_ASSIGN_OR_RETURN(f.params, r.U16("frame params"));
    // Motive ends the frame with a 4-byte end-of-data tag.
    if (r.remaining() == 4) {
      NN_RETURN_IF_ERROR(r.Skip(4, "end of data tag"));
    } else if (r.remaining() != 0) {
      return absl::InvalidArgumentError(
          absl::StrCat(r.remaining(), " unexpected bytes at offset ",
                       r.offset(), " after the frame suffix"));
    }
    return absl::OkStatus();
  }();
  if (!s.ok()) return Annotate(s, "NatNet frame");
  return f;
}

absl::StatusOr<ModelDefinitions> DecodeModelDefinitions(
    absl::Span<const uint8_t> datagram, const CodecOptions& o) {
  NN_RETURN_IF_ERROR(CheckOptions(o));
  const Axes axes(o);
  ByteReader r(datagram, ByteOrder::kLittle);
  ModelDefinitions defs;
  absl::Status s = [&]() -> absl::Status {
    NN_ASSIGN_OR_RETURN(uint16_t id, OpenPacket(r));
    NN_RETURN_IF_ERROR(ExpectMessage(id, MessageId::kModelDef, "NAT_MODELDEF"));
    const bool sized = HasBlockSizes(o.version);
    NN_ASSIGN_OR_RETURN(int32_t n, r.Count("dataset count", sized ? 8 : 4));
    for (int32_t i = 0; i < n; ++i) {
      absl::Status ds = [&]() -> absl::Status {
        const size_t type_at = r.offset();
        NN_ASSIGN_OR_RETURN(int32_t type, r.I32("type"));
        size_t old_end = r.end();
        uint32_t declared = 0;
        size_t body_start = 0;
        if (sized) {
          NN_ASSIGN_OR_RETURN(declared, r.U32("byte count"));
          body_start = r.offset();
          NN_ASSIGN_OR_RETURN(old_end, r.PushLimit(declared, "description"));
        }
        switch (type) {
          case 0: {
            NN_ASSIGN_OR_RETURN(MarkerSetDescription d,
                                ReadMarkerSetDescription(r));
            defs.marker_sets.push_back(std::move(d));
            break;
          }
          case 1: {
            NN_ASSIGN_OR_RETURN(RigidBodyDescription d,
                                ReadRigidBodyDescription(r, o, axes));
            defs.rigid_bodies.push_back(std::move(d));
            break;
          }
          case 2: {
            NN_ASSIGN_OR_RETURN(SkeletonDescription d,
                                ReadSkeletonDescription(r, o, axes));
            defs.skeletons.push_back(std::move(d));
            break;
          }
          case 3: {
            NN_ASSIGN_OR_RETURN(ForcePlateDescription d,
                                ReadForcePlateDescription(r));
            defs.force_plates.push_back(std::move(d));
            break;
          }
          case 4: {
            NN_ASSIGN_OR_RETURN(DeviceDescription d, ReadDeviceDescription(r));
            defs.devices.push_back(std::move(d));
            break;
          }
          case 5: {
            NN_ASSIGN_OR_RETURN(CameraDescription d,
                                ReadCameraDescription(r, axes));
            defs.cameras.push_back(std::move(d));
            break;
          }
          case 6: {
            if (!o.version.AtLeast(4, 1)) {
              return absl::InvalidArgumentError(
                  "asset description (type 6) before NatNet 4.1");
            }
            NN_ASSIGN_OR_RETURN(AssetDescription d,
                                ReadAssetDescription(r, o, axes));
            defs.assets.push_back(std::move(d));
            break;
          }
          default:
            if (!sized) {
              return absl::InvalidArgumentError(absl::StrCat(
                  "unknown description type ", type, " at offset ", type_at,
                  "; before NatNet 4.1 it cannot be skipped"));
            }
            NN_RETURN_IF_ERROR(r.Skip(r.remaining(), "unknown description"));
            ++defs.skipped_unknown;
        }
        if (sized) {
          if (r.remaining() != 0) {
            return absl::InvalidArgumentError(
                absl::StrCat("type ", type, " description declares ", declared,
                             " bytes at offset ", body_start, " but uses ",
                             r.offset() - body_start));
          }
          r.PopLimit(old_end);
        }
        return absl::OkStatus();
      }();
      if (!ds.ok()) return Annotate(ds, absl::StrCat("dataset ", i));
    }
    if (r.remaining() != 0) {
      return absl::InvalidArgumentError(
          absl::StrCat(r.remaining(), " unexpected bytes at offset ",
                       r.offset(), " after the last dataset"));
    }
    return absl::OkStatus();
  }();
  if (!s.ok()) return Annotate(s, "NatNet model definitions");
  return defs;
}

std::vector<uint8_t> EncodeEmpty(MessageId id) {
  ByteWriter w = StartPacket(id);
  return std::move(w.bytes());
}

absl::StatusOr<std::vector<uint8_t>> EncodeConnect(
    const ConnectRequest& request) {
  ByteWriter w = StartPacket(MessageId::kConnect);
  if (request.sender.has_value()) {
    const SenderInfo& s = *request.sender;
    NN_RETURN_IF_ERROR(CheckName(s.app_name, "app name"));
    w.FixedString(s.app_name, kNameFieldBytes);
    for (uint8_t b : s.app_version) w.U8(b);
    w.U8(s.natnet_version.major);
    w.U8(s.natnet_version.minor);
    w.U8(s.natnet_version.build);
    w.U8(s.natnet_version.revision);
    if (request.options.has_value()) {
      const ConnectionOptions& o = *request.options;
      w.U8(o.subscribed_data_only ? 1 : 0);
      w.U8(o.bitstream_version.major);
      w.U8(o.bitstream_version.minor);
      w.U8(o.bitstream_version.build);
      w.U8(o.bitstream_version.revision);
    }
  } else if (request.options.has_value()) {
    return absl::InvalidArgumentError(
        "connection options need a sender block before them");
  }
  return FinishPacket(w);
}

absl::StatusOr<std::vector<uint8_t>> EncodeServerInfo(const ServerInfo& info) {
  ByteWriter w = StartPacket(MessageId::kServerInfo);
  NN_RETURN_IF_ERROR(CheckName(info.sender.app_name, "app name"));
  w.FixedString(info.sender.app_name, kNameFieldBytes);
  for (uint8_t b : info.sender.app_version) w.U8(b);
  const NatNetVersion& v = info.sender.natnet_version;
  w.U8(v.major);
  w.U8(v.minor);
  w.U8(v.build);
  w.U8(v.revision);
  if (info.has_connection_info) {
    w.U64(info.high_res_clock_frequency);
    w.U16(info.data_port);
    w.U8(info.is_multicast ? 1 : 0);
    for (uint8_t b : info.multicast_address) w.U8(b);
  }
  return FinishPacket(w);
}

absl::StatusOr<std::vector<uint8_t>> EncodeFrameOfData(const FrameOfData& f,
                                                       const CodecOptions& o) {
  NN_RETURN_IF_ERROR(CheckOptions(o));
  if (!f.assets.empty() && !o.version.AtLeast(4, 1)) {
    return absl::InvalidArgumentError("frame assets need NatNet 4.1 or later");
  }
  const Axes axes(o);
  ByteWriter w = StartPacket(MessageId::kFrameOfData);
  w.I32(f.frame_number);
  {
    BlockWriter b(w, o, f.marker_sets.size());
    for (const MarkerSet& ms : f.marker_sets) {
      NN_RETURN_IF_ERROR(CheckName(ms.name, "marker set name"));
      w.CString(ms.name);
      w.I32(static_cast<int32_t>(ms.p_world.size()));
      for (const Eigen::Vector3d& p : ms.p_world) {
        WriteVec3(w, axes.PointFromWorld(p));
      }
    }
    b.Close();
  }
  {
    BlockWriter b(w, o, f.other_markers_world.size());
    for (const Eigen::Vector3d& p : f.other_markers_world) {
      WriteVec3(w, axes.PointFromWorld(p));
    }
    b.Close();
  }
  {
    BlockWriter b(w, o, f.rigid_bodies.size());
    for (const RigidBody& rb : f.rigid_bodies) WriteRigidBody(w, rb, axes);
    b.Close();
  }
  {
    BlockWriter b(w, o, f.skeletons.size());
    for (const Skeleton& sk : f.skeletons) {
      w.I32(sk.id);
      w.I32(static_cast<int32_t>(sk.bones.size()));
      for (const RigidBody& rb : sk.bones) WriteRigidBody(w, rb, axes);
    }
    b.Close();
  }
  if (o.version.AtLeast(4, 1)) {
    BlockWriter b(w, o, f.assets.size());
    for (const Asset& a : f.assets) {
      w.I32(a.id);
      w.I32(static_cast<int32_t>(a.rigid_bodies.size()));
      for (const RigidBody& rb : a.rigid_bodies) WriteRigidBody(w, rb, axes);
      w.I32(static_cast<int32_t>(a.markers.size()));
      for (const LabeledMarker& m : a.markers) WriteLabeledMarker(w, m, axes);
    }
    b.Close();
  }
  {
    BlockWriter b(w, o, f.labeled_markers.size());
    for (const LabeledMarker& m : f.labeled_markers) {
      WriteLabeledMarker(w, m, axes);
    }
    b.Close();
  }
  {
    BlockWriter b(w, o, f.force_plates.size());
    for (const AnalogDevice& d : f.force_plates) WriteAnalog(w, d);
    b.Close();
  }
  {
    BlockWriter b(w, o, f.devices.size());
    for (const AnalogDevice& d : f.devices) WriteAnalog(w, d);
    b.Close();
  }
  w.U32(f.timecode);
  w.U32(f.timecode_sub);
  w.F64(f.timestamp);
  w.U64(f.camera_mid_exposure_ticks);
  w.U64(f.camera_data_received_ticks);
  w.U64(f.transmit_ticks);
  if (o.version.AtLeast(4, 1)) {
    w.U32(f.precision_timestamp_secs);
    w.U32(f.precision_timestamp_frac_secs);
  }
  w.U16(f.params);
  w.I32(0);  // end-of-data tag
  return FinishPacket(w);
}

absl::StatusOr<std::vector<uint8_t>> EncodeModelDefinitions(
    const ModelDefinitions& d, const CodecOptions& o) {
  NN_RETURN_IF_ERROR(CheckOptions(o));
  if (!d.assets.empty() && !o.version.AtLeast(4, 1)) {
    return absl::InvalidArgumentError(
        "asset descriptions need NatNet 4.1 or later");
  }
  const Axes axes(o);
  ByteWriter w = StartPacket(MessageId::kModelDef);
  const size_t total = d.marker_sets.size() + d.rigid_bodies.size() +
                       d.skeletons.size() + d.force_plates.size() +
                       d.devices.size() + d.cameras.size() + d.assets.size();
  w.I32(static_cast<int32_t>(total));
  const bool sized = HasBlockSizes(o.version);
  size_t size_at = 0;
  auto begin = [&](int32_t type) {
    w.I32(type);
    if (sized) {
      size_at = w.size();
      w.U32(0);
    }
  };
  auto end = [&]() {
    if (sized) {
      w.PatchU32(size_at, static_cast<uint32_t>(w.size() - size_at - 4));
    }
  };
  for (const MarkerSetDescription& m : d.marker_sets) {
    begin(0);
    NN_RETURN_IF_ERROR(CheckName(m.name, "marker set name"));
    w.CString(m.name);
    NN_RETURN_IF_ERROR(WriteNames(w, m.marker_names, "marker name"));
    end();
  }
  for (const RigidBodyDescription& rb : d.rigid_bodies) {
    begin(1);
    NN_RETURN_IF_ERROR(WriteRigidBodyDescription(w, rb, o, axes));
    end();
  }
  for (const SkeletonDescription& sk : d.skeletons) {
    begin(2);
    NN_RETURN_IF_ERROR(CheckName(sk.name, "skeleton name"));
    w.CString(sk.name);
    w.I32(sk.id);
    w.I32(static_cast<int32_t>(sk.bones.size()));
    for (const RigidBodyDescription& b : sk.bones) {
      NN_RETURN_IF_ERROR(WriteRigidBodyDescription(w, b, o, axes));
    }
    end();
  }
  for (const ForcePlateDescription& fp : d.force_plates) {
    begin(3);
    w.I32(fp.id);
    NN_RETURN_IF_ERROR(CheckName(fp.serial, "force plate serial"));
    w.CString(fp.serial);
    w.F32FromDouble(fp.width);
    w.F32FromDouble(fp.length);
    for (float v : fp.origin) w.F32FromDouble(v);
    for (float v : fp.calibration_matrix) w.F32FromDouble(v);
    for (float v : fp.corners) w.F32FromDouble(v);
    w.I32(fp.plate_type);
    w.I32(fp.channel_data_type);
    NN_RETURN_IF_ERROR(WriteNames(w, fp.channel_names, "channel name"));
    end();
  }
  for (const DeviceDescription& dev : d.devices) {
    begin(4);
    w.I32(dev.id);
    NN_RETURN_IF_ERROR(CheckName(dev.name, "device name"));
    w.CString(dev.name);
    NN_RETURN_IF_ERROR(CheckName(dev.serial, "device serial"));
    w.CString(dev.serial);
    w.I32(dev.device_type);
    w.I32(dev.channel_data_type);
    NN_RETURN_IF_ERROR(WriteNames(w, dev.channel_names, "channel name"));
    end();
  }
  for (const CameraDescription& c : d.cameras) {
    begin(5);
    NN_RETURN_IF_ERROR(CheckName(c.name, "camera name"));
    w.CString(c.name);
    WriteVec3(w, axes.PointFromWorld(c.p_world));
    WriteQuat(w, axes.RotFromWorld(c.q_world_camera));
    end();
  }
  for (const AssetDescription& a : d.assets) {
    begin(6);
    NN_RETURN_IF_ERROR(CheckName(a.name, "asset name"));
    w.CString(a.name);
    w.I32(a.type);
    w.I32(a.id);
    w.I32(static_cast<int32_t>(a.rigid_bodies.size()));
    for (const RigidBodyDescription& rb : a.rigid_bodies) {
      NN_RETURN_IF_ERROR(WriteRigidBodyDescription(w, rb, o, axes));
    }
    w.I32(static_cast<int32_t>(a.markers.size()));
    for (const MarkerDescription& m : a.markers) {
      NN_RETURN_IF_ERROR(CheckName(m.name, "marker name"));
      w.CString(m.name);
      w.I32(m.id);
      WriteVec3(w, m.p / axes.scale());
      w.F32FromDouble(m.size / axes.scale());
      w.I16(m.params);
    }
    end();
  }
  return FinishPacket(w);
}

#undef NN_RETURN_IF_ERROR
#undef NN_ASSIGN_OR_RETURN
#undef NN_ASSIGN_OR_RETURN_IMPL
#undef NN_CONCAT
#undef NN_CONCAT2

}  // namespace visforce::drivers::natnet
