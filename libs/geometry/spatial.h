// The cell's spatial value types (wrench, twist, the robot's joint values),
// free of protos and gRPC so that libraries and the twin can use them without
// generated code. Their proto forms (and
// the checks a request needs) are in libs/geometry/proto_conversions.h.
#ifndef VISFORCE_LIBS_GEOMETRY_SPATIAL_H_
#define VISFORCE_LIBS_GEOMETRY_SPATIAL_H_

#include <Eigen/Core>
#include <array>

namespace visforce::geometry {

// Force and torque about the origin of one frame, both expressed in it; the
// frame is in the variable's name (F_sensor, F_tool).
struct Wrench {
  Eigen::Vector3d force = Eigen::Vector3d::Zero();   // N
  Eigen::Vector3d torque = Eigen::Vector3d::Zero();  // N·m
};

// Linear velocity of the frame's origin and angular velocity, both
// expressed in one frame.
struct Twist {
  Eigen::Vector3d linear = Eigen::Vector3d::Zero();   // m/s
  Eigen::Vector3d angular = Eigen::Vector3d::Zero();  // rad/s
};

// The robot's joint values A1..A6: radians, KUKA sign convention (see
// libs/kinematics/kr210.h), as the controller reports them.
inline constexpr int kNumJoints = 6;
using Joints = std::array<double, kNumJoints>;

}  // namespace visforce::geometry

#endif  // VISFORCE_LIBS_GEOMETRY_SPATIAL_H_
