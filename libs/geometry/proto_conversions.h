// proto <-> Eigen, in one place for the geometry domain
// (docs/ARCHITECTURE.md §4).
//
// FromProto functions check what a request can get wrong: non-finite
// values, a quaternion that is not unit (or unset), frames that are not the
// ones expected, a wrong number of values. Errors are InvalidArgument naming
// the field ("X_world_base.orientation: ..."), ready for the client.
#ifndef VISFORCE_LIBS_GEOMETRY_PROTO_CONVERSIONS_H_
#define VISFORCE_LIBS_GEOMETRY_PROTO_CONVERSIONS_H_

#include <string>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "libs/geometry/kuka.h"
#include "libs/geometry/spatial.h"
#include "visforce/v1/common.pb.h"

namespace visforce::geometry {

// A quaternion field whose norm is off 1 by more than this is refused
// rather than silently normalized.
inline constexpr double kQuaternionNormTolerance = 1e-6;

v1::Vector3 ToProto(const Eigen::Vector3d& v);
absl::StatusOr<Eigen::Vector3d> FromProto(const v1::Vector3& v,
                                          absl::string_view field);

v1::Quaternion ToProto(const Eigen::Quaterniond& q);
// Normalizes within kQuaternionNormTolerance; all-zero = "not set" error.
absl::StatusOr<Eigen::Quaterniond> FromProto(const v1::Quaternion& q,
                                             absl::string_view field);

// Row-major 3x3.
v1::Matrix3 ToProto(const Eigen::Matrix3d& m);
absl::StatusOr<Eigen::Matrix3d> FromProto(const v1::Matrix3& m,
                                          absl::string_view field);

// X_parent_child with its frame ids.
v1::Pose ToProto(const Eigen::Isometry3d& X, absl::string_view parent_frame,
                 absl::string_view child_frame);
// If `expected_parent` / `expected_child` are non-empty the pose's frame ids
// must equal them (an empty frame id in the request is accepted as the
// expected one, so scripts may leave them out).
absl::StatusOr<Eigen::Isometry3d> FromProto(
    const v1::Pose& pose, absl::string_view field,
    absl::string_view expected_parent = "",
    absl::string_view expected_child = "");

v1::Wrench ToProto(const Wrench& w, absl::string_view frame);
absl::StatusOr<Wrench> FromProto(const v1::Wrench& w, absl::string_view field,
                                 absl::string_view expected_frame = "");

v1::Twist ToProto(const Twist& t, absl::string_view frame);
absl::StatusOr<Twist> FromProto(const v1::Twist& t, absl::string_view field,
                                absl::string_view expected_frame = "");

v1::KukaFrame ToProto(const KukaFrame& k);
absl::StatusOr<KukaFrame> FromProto(const v1::KukaFrame& k,
                                    absl::string_view field);

v1::JointPositions ToProto(const Joints& q);
// Exactly 6 finite values.
absl::StatusOr<Joints> FromProto(const v1::JointPositions& q,
                                 absl::string_view field);

}  // namespace visforce::geometry

#endif  // VISFORCE_LIBS_GEOMETRY_PROTO_CONVERSIONS_H_
