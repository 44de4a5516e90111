#include "libs/geometry/proto_conversions.h"

#include <cmath>

#include "absl/strings/str_cat.h"

namespace visforce::geometry {
namespace {

absl::Status NonFinite(absl::string_view field) {
  return absl::InvalidArgumentError(
      absl::StrCat(field, ": has a NaN or infinite value"));
}

absl::Status CheckFrame(absl::string_view field, absl::string_view which,
                        const std::string& got, absl::string_view expected) {
  if (expected.empty() || got.empty() || got == expected) {
    return absl::OkStatus();
  }
  return absl::InvalidArgumentError(absl::StrCat(
      field, ".", which, " is \"", got, "\", expected \"", expected, "\""));
}

}  // namespace

v1::Vector3 ToProto(const Eigen::Vector3d& v) {
  v1::Vector3 out;
  out.set_x(v.x());
  out.set_y(v.y());
  out.set_z(v.z());
  return out;
}

absl::StatusOr<Eigen::Vector3d> FromProto(const v1::Vector3& v,
                                          absl::string_view field) {
  const Eigen::Vector3d out(v.x(), v.y(), v.z());
  if (!out.allFinite()) return NonFinite(field);
  return out;
}

v1::Quaternion ToProto(const Eigen::Quaterniond& q) {
  v1::Quaternion out;
  out.set_w(q.w());
  out.set_x(q.x());
  out.set_y(q.y());
  out.set_z(q.z());
  return out;
}

absl::StatusOr<Eigen::Quaterniond> FromProto(const v1::Quaternion& q,
                                             absl::string_view field) {
  Eigen::Quaterniond out(q.w(), q.x(), q.y(), q.z());
  if (!out.coeffs().allFinite()) return NonFinite(field);
  const double norm = out.norm();
  if (norm == 0) {
    return absl::InvalidArgumentError(
        absl::StrCat(field, ": not set (w, x, y, z all zero)"));
  }
  if (std::abs(norm - 1) > kQuaternionNormTolerance) {
    return absl::InvalidArgumentError(absl::StrCat(
        field, ": |q| = ", norm, ", a rotation needs a unit quaternion"));
  }
  out.normalize();
  return out;
}

v1::Matrix3 ToProto(const Eigen::Matrix3d& m) {
  v1::Matrix3 out;
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) out.add_row_major(m(r, c));
  }
  return out;
}

absl::StatusOr<Eigen::Matrix3d> FromProto(const v1::Matrix3& m,
                                          absl::string_view field) {
  if (m.row_major_size() != 9) {
    return absl::InvalidArgumentError(absl::StrCat(
        field, ".row_major: ", m.row_major_size(), " values, need 9"));
  }
  Eigen::Matrix3d out;
  for (int i = 0; i < 9; ++i) out(i / 3, i % 3) = m.row_major(i);
  if (!out.allFinite()) return NonFinite(field);
  return out;
}

v1::Pose ToProto(const Eigen::Isometry3d& X, absl::string_view parent_frame,
                 absl::string_view child_frame) {
  v1::Pose out;
  out.set_parent_frame(std::string(parent_frame));
  out.set_child_frame(std::string(child_frame));
  *out.mutable_position() = ToProto(Eigen::Vector3d(X.translation()));
  *out.mutable_orientation() = ToProto(Eigen::Quaterniond(X.linear()));
  return out;
}

absl::StatusOr<Eigen::Isometry3d> FromProto(const v1::Pose& pose,
                                            absl::string_view field,
                                            absl::string_view expected_parent,
                                            absl::string_view expected_child) {
  if (auto s = CheckFrame(field, "parent_frame", pose.parent_frame(),
                          expected_parent);
      !s.ok()) {
    return s;
  }
  if (auto s =
          CheckFrame(field, "child_frame", pose.child_frame(), expected_child);
      !s.ok()) {
    return s;
  }
  auto p = FromProto(pose.position(), absl::StrCat(field, ".position"));
  if (!p.ok()) return p.status();
  auto q = FromProto(pose.orientation(), absl::StrCat(field, ".orientation"));
  if (!q.ok()) return q.status();
  Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
  X.linear() = q->toRotationMatrix();
  X.translation() = *p;
  return X;
}

v1::Wrench ToProto(const Wrench& w, absl::string_view frame) {
  v1::Wrench out;
  out.set_frame(std::string(frame));
  *out.mutable_force() = ToProto(w.force);
  *out.mutable_torque() = ToProto(w.torque);
  return out;
}

absl::StatusOr<Wrench> FromProto(const v1::Wrench& w, absl::string_view field,
                                 absl::string_view expected_frame) {
  if (auto s = CheckFrame(field, "frame", w.frame(), expected_frame); !s.ok()) {
    return s;
  }
  auto f = FromProto(w.force(), absl::StrCat(field, ".force"));
  if (!f.ok()) return f.status();
  auto t = FromProto(w.torque(), absl::StrCat(field, ".torque"));
  if (!t.ok()) return t.status();
  return Wrench{*f, *t};
}

v1::Twist ToProto(const Twist& t, absl::string_view frame) {
  v1::Twist out;
  out.set_frame(std::string(frame));
  *out.mutable_linear() = ToProto(t.linear);
  *out.mutable_angular() = ToProto(t.angular);
  return out;
}

absl::StatusOr<Twist> FromProto(const v1::Twist& t, absl::string_view field,
                                absl::string_view expected_frame) {
  if (auto s = CheckFrame(field, "frame", t.frame(), expected_frame); !s.ok()) {
    return s;
  }
  auto v = FromProto(t.linear(), absl::StrCat(field, ".linear"));
  if (!v.ok()) return v.status();
  auto w = FromProto(t.angular(), absl::StrCat(field, ".angular"));
  if (!w.ok()) return w.status();
  return Twist{*v, *w};
}

v1::KukaFrame ToProto(const KukaFrame& k) {
  v1::KukaFrame out;
  out.set_x(k.x);
  out.set_y(k.y);
  out.set_z(k.z);
  out.set_a(k.a);
  out.set_b(k.b);
  out.set_c(k.c);
  return out;
}

absl::StatusOr<KukaFrame> FromProto(const v1::KukaFrame& k,
                                    absl::string_view field) {
  const KukaFrame out{k.x(), k.y(), k.z(), k.a(), k.b(), k.c()};
  for (double v : {out.x, out.y, out.z, out.a, out.b, out.c}) {
    if (!std::isfinite(v)) return NonFinite(field);
  }
  return out;
}

v1::JointPositions ToProto(const Joints& q) {
  v1::JointPositions out;
  for (double v : q) out.add_positions(v);
  return out;
}

absl::StatusOr<Joints> FromProto(const v1::JointPositions& q,
                                 absl::string_view field) {
  if (q.positions_size() != 6) {
    return absl::InvalidArgumentError(absl::StrCat(
        field, ".positions: ", q.positions_size(),
        " values, need 6 (A1..A6, radians)"));
  }
  Joints out;
  for (int i = 0; i < 6; ++i) {
    out[i] = q.positions(i);
    if (!std::isfinite(out[i])) {
      return absl::InvalidArgumentError(
          absl::StrCat(field, ".positions[", i, "] (A", i + 1,
                       "): NaN or infinite"));
    }
  }
  return out;
}

}  // namespace visforce::geometry
