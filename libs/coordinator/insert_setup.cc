#include "libs/coordinator/insert_setup.h"

#include "absl/status/status.h"
#include "absl/strings/str_format.h"

namespace visforce::coordinator {

Eigen::Quaterniond SensorOrientationInBase(
    const Eigen::Isometry3d& X_base_tool, const Eigen::Isometry3d& X_flange_tool,
    const Eigen::Isometry3d& X_flange_sensor) {
  const Eigen::Matrix3d R = X_base_tool.linear() *
                            X_flange_tool.linear().transpose() *
                            X_flange_sensor.linear();
  return Eigen::Quaterniond(R).normalized();
}

absl::StatusOr<InsertSetup> ComputeInsertSetup(
    const Eigen::Isometry3d& X_world_base,
    const Eigen::Isometry3d& X_base_tool_target,
    const Eigen::Isometry3d& X_base_tool_contact,
    const Eigen::Vector3d& insertion_axis_tool,
    const std::vector<Eigen::Vector3d>& pins_world) {
  const Eigen::Vector3d axis = insertion_axis_tool.normalized();
  // The target seen from the contact pose, in the contact tool frame.
  const Eigen::Vector3d to_target =
      (X_base_tool_contact.inverse() * X_base_tool_target).translation();
  InsertSetup setup;
  setup.seat_depth_m = to_target.dot(axis);
  const double off_axis = (to_target - setup.seat_depth_m * axis).norm();
  if (setup.seat_depth_m <= 0 || setup.seat_depth_m > 0.1) {
    return absl::FailedPreconditionError(absl::StrFormat(
        "the target is %.1f mm along the insertion axis from the pose at "
        "contact (0 to 100 mm expected): the approach did not stop at the "
        "pins", setup.seat_depth_m * 1e3));
  }
  if (off_axis > 0.02) {
    return absl::FailedPreconditionError(absl::StrFormat(
        "the pose at contact is %.1f mm off the insertion axis through the "
        "target (at most 20 mm)", off_axis * 1e3));
  }
  const Eigen::Isometry3d X_tool_world =
      (X_world_base * X_base_tool_target).inverse();
  for (const Eigen::Vector3d& p : pins_world) {
    setup.guide_pins_tool.push_back(X_tool_world * p);
  }
  return setup;
}

}  // namespace visforce::coordinator
