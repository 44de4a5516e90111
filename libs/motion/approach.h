// The visually guided approach (beyond the paper, which runs it open loop):
// from a stand-off in front of the mount, move the tool towards the
// assembled pose, closing the loop on the tracked ee_body so that the
// robot's own absolute error is corrected by the tracker, until the
// workpiece touches a pin. (An error of the hand-eye's X_world_base cancels
// when the target comes from the same tracker's view of the mount; one of
// X_tool_eebody does not, and is what is left, with the tracker's bias.)
//
// It first holds still until the wrench settles (settle_s, below). Each
// new tracker frame the law maps the tracked ee_body through the
// hand-eye into a tool pose in base,
//   X_base_tool_tracked = X_world_base^-1 · X_world_eebody · X_tool_eebody^-1,
// compares it with the robot's own FK at the frame's exposure (the FK of
// AIPos kept for the last 64 cycles, matched by the frame's age) and
// low-pass filters the difference at the tool (where the robot really is
// vs where it thinks it is)
//   c_p = p_tracked - p_fk,   c_r = log(R_tracked · R_fk^T)   (in "base")
// with time constant correction_time_constant_s. (Taken at the tool, not
// as X_tracked · X_fk^-1 about the base origin: that would turn the tracked
// body's orientation noise into millimetres of translation, 2.5 m away.)
// Until the first frame the setpoint holds. The setpoint then moves, in the
// robot's own (FK) space, towards the goal p = p_target - c_p,
// R = exp(-c_r) R_target: along the goal's tool z at max_speed_mps,
// braking at max_acceleration_mps2 to slow_speed_mps at slow_distance_m
// from the target and slow_speed_mps from there on, while the lateral and
// rotational error close at guidance_gain_per_s (rate-limited to
// max_lateral_speed_mps / max_angular_speed_rad_s, the turn's rate
// changing at most max_angular_acceleration_rad_s2, both scaled by
// slow_speed / max_speed in the slow zone: a pin's cone turns a lateral
// motion into contact force just as an axial one, and a turn about the tool
// moves holes half a metre away). Joints by differential IK from the
// previous setpoint each cycle. Without closed_loop the correction is zero
// (the robot's FK alone: the paper's open loop).
//
// The slow speed is set by the cell's stiffness, not by taste: the robot
// holds the payload through ~7.7e6 N/m, and the law sees a contact only
// through the F/T sensor, a cycle or more after it happens, while the
// servo runs ~8 ms behind the setpoint; at 1 mm/s the impact on a pin's
// cone peaks at 20-65 N on the twin (sim/approach_lockstep_test); at
// 2 mm/s open-loop trials peaked at 35-74 N with 38 N·m.
//
// Ends
//   done   (phase kContact) — the gravity-compensated contact |F| exceeds
//          contact_force_n: the setpoint stops on the cycle that sees it,
//          stepped back along the axis by contact_step_back_s at the axial
//          speed (below: so that the robot rests about where the contact
//          began, not pressed on into the pins by its lag; Insert takes
//          over from there). Beyond slow_distance_m (phase
//          kGuided), where the pins are out of reach, the setpoint freezes
//          the same way but the approach holds, as at the start, until the
//          wrench settles, then goes on from rest: a jolt of the payload at
//          speed is no contact. A load that stays max_settle_s there is
//          taken for one. The hold's events have holding_load set;
//   failed — kNoContact: the setpoint reached the target plus overtravel_m
//          along the axis without contact;
//          kTrackingStale: the newest valid tracker frame older than
//          max_tracking_gap_s (or none that long since the start): the
//          setpoint freezes (halt);
//          kWrenchStale: wrench older than max_wrench_age_s (or none) for
//          longer than max_wrench_gap_s. Meanwhile nothing moves on the old
//          wrench: at or below slow_speed_mps the setpoint holds; faster
//          (only beyond slow_distance_m, where the blind travel of
//          max_speed_mps x max_wrench_gap_s cannot reach the pins) it
//          coasts along the last twist, braking at max_acceleration_mps2,
//          because a standstill from speed reads as a contact (the
//          payload's inertia); a fresh wrench resumes the profile;
//          kForceLimit / kTorqueLimit: |F| / |T| above the abort limits;
//          kWorkspaceLimit: the tracker disagrees with the robot by more
//          than max_correction_m at the tool (a wrong hand-eye or body);
//          kTimeExceeded: longer than timeout_s; kSingularity: the
//          differential IK fails or the setpoint comes near a singular
//          configuration (cartesian.h).
// Every failure freezes the setpoint where it is (no back-off: the
// workpiece has not entered the pins).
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
  // The assembled (seated) pose of the tool (planning's ComputeTargetPose),
  // base: the approach runs along its tool z; contact comes before it.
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
  // On contact the setpoint steps back along the axis by the axial speed
  // times this (0: it freezes where it is), to about where the robot was
  // when the telegram that saw the contact left the controller: the robot
  // trails its setpoint by the servo's lag (~8 ms on the twin's KR C4) and
  // moves on for the cycle the reply takes (4 ms). On the stiff contact
  // each micrometre of that is ~8 N more on the pins for Insert to
  // release: on the lockstep twin (sim/approach_lockstep_test, seeds
  // 21-32) frozen, the insertion's first cycle read 4.2-10.5 N·m (median
  // 7.5) and the contact peaked at 29-50 N; stepped back 12 ms (12 um at
  // 1 mm/s), 2.0-6.7 N·m (median 4.0) and 25-43 N. (20 ms: 0-4.3 N·m,
  // mostly under the response thresholds, but seed 21's face then landed
  // on a corner at the seat at 4.02 N·m: the insertion's seat tail.)
  double contact_step_back_s = 0.012;
  static constexpr double kMaxContactStepBackS = 0.1;
  double max_speed_mps = 0.02;
  double slow_speed_mps = 0.001;
  double slow_distance_m = 0.030;  // covers the pins' length + uncertainty
  // (the slow speed: see the note on the cell's stiffness above)
  double max_acceleration_mps2 = 0.05;
  // The turn's rate changes at most this fast: the sensor weighs the
  // payload's inertia too (30 kg turning 0.2 rad/s^2 with its centre of
  // mass 0.3 m out reads ~2 N).
  double max_angular_acceleration_rad_s2 = 0.2;
  double guidance_gain_per_s = 4.0;
  double max_lateral_speed_mps = 0.005;
  double max_angular_speed_rad_s = 0.02;
  double correction_time_constant_s = 0.25;
  double max_correction_m = 0.010;
  double max_tracking_gap_s = 0.050;
  double max_wrench_age_s = 0.008;  // two 4 ms RSI cycles
  // A stale wrench holds the setpoint (at slow_speed_mps or below) or
  // brakes it (faster, beyond slow_distance_m) until it has been stale this
  // long, then kWrenchStale. On the 2-core twin the F/T stream misses 8 ms
  // about once in 2,500 cycles.
  double max_wrench_gap_s = 0.05;
  double abort_force_n = 150.0;
  // The pins sit ~0.45 m from the tool origin in the shipped cell: the
  // switch at 30 N is already ~14 N·m there.
  double abort_torque_nm = 60.0;
  double overtravel_m = 0.002;
  // Before moving, the setpoint holds until the contact |F| has stayed under
  // half of contact_force_n for settle_s (the stop at the stand-off rings
  // through the payload's inertia), or for max_settle_s at most (a load
  // that stays is then judged as it is: above contact_force_n, a contact).
  // The same after a load over contact_force_n beyond slow_distance_m.
  double settle_s = 0.2;
  double max_settle_s = 2.0;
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
