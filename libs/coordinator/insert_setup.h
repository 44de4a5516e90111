// What the coordinator's later steps derive from the job's measurements,
// as pure frame algebra (no gRPC):
// - the sensor's orientation in a gravity-aligned frame at a robot pose,
//   for payload identification (sensor IdentifyPayload) from the samples
//   HAND_EYE takes anyway: the robot's base is level (a floor-mounted
//   KR210; motion's RIst is the tool in base);
// - Insert's seat depth and guide pins in tool: at the seated target the
//   workpiece holes sit on the mount's pins, so each pin (measured on the
//   mount, in world) seen from the tool at the target is where the
//   workpiece hole that takes it is in tool; the seat depth is the target's
//   distance along the insertion axis from the pose at contact.
#ifndef VISFORCE_LIBS_COORDINATOR_INSERT_SETUP_H_
#define VISFORCE_LIBS_COORDINATOR_INSERT_SETUP_H_

#include <vector>

#include <Eigen/Geometry>

#include "absl/status/statusor.h"

namespace visforce::coordinator {

// R_gravity_sensor = R_base_tool · R_flange_tool⁻¹ · R_flange_sensor, the
// base taken as gravity-aligned (z up).
Eigen::Quaterniond SensorOrientationInBase(
    const Eigen::Isometry3d& X_base_tool, const Eigen::Isometry3d& X_flange_tool,
    const Eigen::Isometry3d& X_flange_sensor);

struct InsertSetup {
  // Along the insertion axis from the pose at contact to the target, m.
  double seat_depth_m = 0;
  // The guide pins in tool at the target.
  std::vector<Eigen::Vector3d> guide_pins_tool;
};

// FAILED_PRECONDITION when the target is not ahead of the contact pose
// along `insertion_axis_tool` (unit, in tool) or more than 0.1 m ahead, or
// when the contact pose is more than 20 mm off the axis through the target
// (the approach did not end where the insertion starts), naming the figure.
absl::StatusOr<InsertSetup> ComputeInsertSetup(
    const Eigen::Isometry3d& X_world_base,
    const Eigen::Isometry3d& X_base_tool_target,
    const Eigen::Isometry3d& X_base_tool_contact,
    const Eigen::Vector3d& insertion_axis_tool,
    const std::vector<Eigen::Vector3d>& pins_world);

}  // namespace visforce::coordinator

#endif  // VISFORCE_LIBS_COORDINATOR_INSERT_SETUP_H_
