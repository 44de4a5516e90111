// What motion knows about its cell, fixed at RsiControl::Create: the robot
// (KR210 parameters and limits), the tool (motion owns X_flange_tool; the
// planner and the calibration take it from motion), the F/T sensor's mount,
// gravity, the workspace; and the pure functions on it that every law uses:
// the live tool check and the gravity-compensated contact wrench in "tool".
#ifndef VISFORCE_LIBS_MOTION_CELL_MODEL_H_
#define VISFORCE_LIBS_MOTION_CELL_MODEL_H_

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "absl/status/status.h"
#include "libs/drivers/rsi/rsi_codec.h"
#include "libs/force/payload.h"
#include "libs/kinematics/kr210.h"
#include "libs/motion/motion_types.h"

namespace visforce::motion {

struct CellModel {
  kinematics::Kr210Parameters kinematics;
  // The tool frame on the flange (KUKA $TOOL): must equal the controller's
  // own tool, which the tool check verifies on every telegram. Default
  // identity (a bare flange); the shipped cell's is 0.32 m along flange x,
  // Ry(90 deg).
  Eigen::Isometry3d X_flange_tool = Eigen::Isometry3d::Identity();
  // The F/T sensor frame on the flange.
  Eigen::Isometry3d X_flange_sensor = Eigen::Isometry3d::Identity();
  // Gravity in "base", m/s^2 (the base stands level: (0, 0, -9.80665)).
  Eigen::Vector3d gravity_base = Eigen::Vector3d(0, 0, -9.80665);
  // Tool-origin workspace in "base": an axis-aligned box a Cartesian
  // setpoint must stay in (kWorkspaceLimit). Default: the KR210's reach.
  Eigen::Vector3d workspace_min_base = Eigen::Vector3d(-3.0, -3.0, -1.0);
  Eigen::Vector3d workspace_max_base = Eigen::Vector3d(3.0, 3.0, 3.5);
  // Joint accelerations per unit of max speed (libs/trajectory), 1/s.
  double acceleration_per_speed = 2.5;
  // Tool check tolerances: FK(AIPos)·X_flange_tool vs RIst.
  double tool_check_position_m = 0.5e-3;
  double tool_check_angle_rad = 0.05 * kinematics::kDegToRad;
  // |A5| below this (and the wrist centre within shoulder_singularity_m of
  // the A1 axis, or the elbow within elbow_singularity_rad of stretched) is
  // singular: Cartesian paths through it are refused, guided laws stop.
  double wrist_singularity_rad = 2.0 * kinematics::kDegToRad;
  double shoulder_singularity_m = 0.05;
  double elbow_singularity_rad = 2.0 * kinematics::kDegToRad;
};

// InvalidArgument naming the field: non-rigid transforms, non-finite
// gravity, an empty workspace, non-positive tolerances.
absl::Status ValidateCellModel(const CellModel& cell);

// FK(aipos)·X_flange_tool against RIst (the controller's own FK with its
// $TOOL). Pure; no allocation.
ToolCheck CheckTool(const kinematics::Kr210Kinematics& kinematics,
                    const CellModel& cell, const Joints& aipos,
                    const drivers::rsi::CartesianPose& rist);

// The contact wrench on the workpiece: the raw reading minus the sensor
// bias and the payload's weight (libs/force CompensateGravity, gravity
// direction from FK(q)), then reduced to the tool origin and expressed in
// "tool": the force the surroundings apply to the workpiece, so pressing
// the workpiece onto the mount (along tool +z) reads F_z < 0. No
// allocation.
geometry::Wrench ContactWrenchInTool(
    const kinematics::Kr210Kinematics& kinematics, const CellModel& cell,
    const force::Payload& payload, const Joints& q,
    const geometry::Wrench& F_sensor_raw);

}  // namespace visforce::motion

#endif  // VISFORCE_LIBS_MOTION_CELL_MODEL_H_
