// The approach to a pin-contact target (docs/ARCHITECTURE.md §1 step 5): a
// stand-off pose on the insertion axis before the target, the joint
// solutions of the current, stand-off and contact poses, and a joint
// trajectory from the current joints to the stand-off within the KR210
// limits.
//
// The stand-off is the target moved back along the insertion axis, which is
// given in the tool frame (so the tool keeps the target orientation):
//   X_base_standoff = X_base_tool_target · Trans(−standoff_m · n_tool).
// The last segment, stand-off → contact, is the straight Cartesian line the
// visually guided approach runs; PlanApproach checks that the IK can follow
// it continuously (no branch flip or near-singular jump) and takes the
// contact joints from the end of that walk.
#ifndef VISFORCE_LIBS_TRAJECTORY_APPROACH_H_
#define VISFORCE_LIBS_TRAJECTORY_APPROACH_H_

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "libs/geometry/kuka.h"
#include "libs/kinematics/kr210.h"
#include "libs/trajectory/joint_trajectory.h"

namespace visforce::trajectory {

struct ApproachOptions {
  // The tool ($TOOL) on the flange; X_base_tool = X_base_flange ·
  // X_flange_tool.
  Eigen::Isometry3d X_flange_tool = Eigen::Isometry3d::Identity();
  // Insertion direction in the tool frame, unit (|n| within 1e-3 of 1; it
  // is normalized).
  Eigen::Vector3d insertion_axis_tool = Eigen::Vector3d::UnitZ();
  // Stand-off distance before the target, m, > 0.
  double standoff_m = 0.05;
  // Fraction of the KR210 joint speed and acceleration limits, (0, 1].
  double speed_fraction = 0.2;
  double acceleration_per_speed = kDefaultAccelerationPerSpeed;  // 1/s
  // Trajectory sample period, s (the KUKA interpolation cycle is 12 ms).
  double sample_period_s = 0.012;
  // Stand-off → contact line check: IK every line_step_m along the line;
  // a joint moving more than max_joint_step_rad between two steps means a
  // branch flip or a singularity on the way.
  double line_step_m = 0.005;
  double max_joint_step_rad = 10 * kinematics::kDegToRad;
  // A given X_base_tool_current must agree with the forward kinematics of
  // the current joints to this (else the tool definition is wrong).
  double current_pose_tolerance_m = 1e-3;
  double current_pose_tolerance_rad = 0.1 * kinematics::kDegToRad;
};

struct ApproachWaypoint {
  std::string name;  // "current", "standoff", "contact"
  Eigen::Isometry3d X_base_tool = Eigen::Isometry3d::Identity();
  geometry::KukaFrame kuka;  // X_base_tool as X Y Z (m) A B C (rad)
  geometry::Joints joints{};
};

struct ApproachPlan {
  std::vector<ApproachWaypoint> waypoints;  // current, standoff, contact
  // current → stand-off.
  JointTrajectory trajectory;
  // trajectory sampled every options.sample_period_s, the last sample
  // exactly at the stand-off joints.
  std::vector<JointState> samples;
  double duration_s = 0;
};

// Errors:
//  InvalidArgument naming the option ("speed_fraction: 1.5 is outside
//    (0, 1]", "standoff_m", "insertion_axis_tool", ...), current joints
//    outside the limits ("current_joints: ..."), or an X_base_tool_current
//    that disagrees with the forward kinematics of current_joints;
//  FailedPrecondition saying why when the stand-off or the contact pose is
//    out of reach or the stand-off → contact line cannot be followed.
absl::StatusOr<ApproachPlan> PlanApproach(
    const kinematics::Kr210Kinematics& kinematics,
    const geometry::Joints& current_joints,
    const std::optional<Eigen::Isometry3d>& X_base_tool_current,
    const Eigen::Isometry3d& X_base_tool_target,
    const ApproachOptions& options = {});

}  // namespace visforce::trajectory

#endif  // VISFORCE_LIBS_TRAJECTORY_APPROACH_H_
