// The visually guided approach (beyond the paper, which runs it open loop):
// from a stand-off in front of the mount, move the tool towards the
// assembled pose, closing the loop on the tracked ee_body so that the
// robot's own absolute error (and the hand-eye's) is corrected by the
// tracker, until the workpiece touches a pin.
//
// Each cycle with a tracker frame the law maps the tracked ee_body through
// the hand-eye into a tool pose in base,
//   X_base_tool_tracked = X_world_base^-1 · X_world_eebody · X_tool_eebody^-1,
// compares it with the robot's own FK at the frame's time (AIPos history,
// matched by the frame's age) and low-pass filters the difference
//   C = X_base_tool_tracked · X_base_tool_fk^-1      (where the robot really
//                                                     is vs where it thinks)
// with time constant correction_time_constant_s. The setpoint then moves
// towards C^-1 · X_base_tool_target in the robot's own (FK) space: along
// the target's tool z at max_speed_mps, slowing to slow_speed_mps within
// slow_distance_m of the target (accelerations bounded by
// max_acceleration_mps2), while the lateral and rotational error close at
// guidance_gain_per_s (rate-limited to max_lateral_speed_mps /
// max_angular_speed_rad_s). Joints by differential IK from the previous
// setpoint each cycle.
//
// Ends
//   done   (phase kContact) — the gravity-compensated contact |F| exceeds
//          contact_force_n: the setpoint freezes on the cycle that sees it;
//   failed — kNoContact: the setpoint reached the target plus overtravel_m
//          along the axis without contact;
//          kTrackingStale: no valid tracker frame for longer than
//          max_tracking_gap_s (the setpoint freezes: halt);
//          kWrenchStale: wrench older than max_wrench_age_s (or none);
//          kForceLimit / kTorqueLimit: |F| / |T| above the abort limits;
//          kWorkspaceLimit: the tracker disagrees with the robot by more
//          than max_correction_m (a wrong hand-eye or body);
//          kTimeExceeded: longer than timeout_s; kSingularity.
#ifndef VISFORCE_LIBS_MOTION_APPROACH_H_
#define VISFORCE_LIBS_MOTION_APPROACH_H_

#include <Eigen/Geometry>
#include <memory>

#include "absl/status/statusor.h"
#include "libs/force/payload.h"
#include "libs/motion/cell_model.h"
#include "libs/motion/motion_law.h"
#include "libs/motion/motion_types.h"

namespace visforce::motion {

struct ApproachParams {
  // The assembled pose of the tool (planning's ComputeTargetPose), base.
  Eigen::Isometry3d X_base_tool_target = Eigen::Isometry3d::Identity();
  // Hand-eye calibration (calibration service): robot base in tracker
  // world, and the ee_body marker body in the tool frame.
  Eigen::Isometry3d X_world_base = Eigen::Isometry3d::Identity();
  Eigen::Isometry3d X_tool_eebody = Eigen::Isometry3d::Identity();
  // The payload model (sensor's IdentifyPayload / GetPayload).
  force::Payload payload;
  // false: open loop (the robot's FK alone; for comparison and for cells
  // without a tracker).
  bool closed_loop = true;

  double contact_force_n = 30.0;  // the paper's switching threshold
  double max_speed_mps = 0.02;
  double slow_speed_mps = 0.002;
  double slow_distance_m = 0.030;  // covers the pins' length + uncertainty
  double max_acceleration_mps2 = 0.05;
  double guidance_gain_per_s = 4.0;
  double max_lateral_speed_mps = 0.005;
  double max_angular_speed_rad_s = 0.02;
  double correction_time_constant_s = 0.25;
  double max_correction_m = 0.010;
  double max_tracking_gap_s = 0.050;
  double max_wrench_age_s = 0.008;  // two 4 ms RSI cycles
  double abort_force_n = 150.0;
  double abort_torque_nm = 20.0;
  double overtravel_m = 0.002;
  double timeout_s = 60.0;
};

// InvalidArgument naming the field (non-rigid transforms, non-positive
// speeds/gains/limits, slow_speed > max_speed, contact_force_n >=
// abort_force_n, a payload mass < 0); FailedPrecondition from
// CheckReadyForCommand / CheckToolForCommand; InvalidArgument if the target
// is unreachable or the axial distance to it is not positive (the target is
// behind the tool).
absl::StatusOr<std::unique_ptr<MotionLaw>> PrepareApproach(
    const CellModel& cell, const ControlSnapshot& snapshot,
    const ApproachParams& params);

}  // namespace visforce::motion

#endif  // VISFORCE_LIBS_MOTION_APPROACH_H_
