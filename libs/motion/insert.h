// Pin-guided insertion under hybrid force/position control in the tool
// frame (paper §4, Fig. 7; z out of the mounting face, towards the mount):
//  - along z: advance at a speed set by the axial force error, an
//    admittance towards insertion_force_n of push, capped at
//    max_speed_mps, and at seat_speed_mps within seat_zone_m of the
//    expected seat depth;
//  - across z: hold position while the contact |F_xy| stays under
//    force_threshold_n and |T| under torque_threshold_nm (the paper's
//    response thresholds, 30 N and 3 N·m), and comply above them: an
//    admittance driving the lateral force and the torque to zero.
// Every quantity is the gravity-compensated contact wrench in "tool"
// (libs/motion/cell_model.h ContactWrenchInTool).
//
// Ends
//   done (phase kSeated) — the mounting faces meet: depth within
//        seat_depth_tolerance_m of seat_depth_m, the axial push within
//        seat_force_tolerance_n of insertion_force_n and no progress
//        (axial speed under seat_speed_mps / 4) for seat_dwell_s;
//   failed, after backing off backoff_m along -z at backoff_speed_mps
//        (phase kBackingOff; the reason is set from the start of it):
//        kForceLimit / kTorqueLimit — |F| / |T| above abort_force_n /
//          abort_torque_nm;
//        kBeyondCapture — the push is reached well short of the seat
//          (depth below seat_depth_m - seat_depth_tolerance_m) with no
//          side load: the pin stands on the face outside its lead-in;
//        kNoProgress — stuck short of the seat with a side load (jammed);
//        kStrokeExceeded — deeper than max_stroke_m;
//        kTimeExceeded — longer than timeout_s;
//   failed without backing off (the setpoint freezes: the inputs that would
//        guide a retraction are gone): kWrenchStale (older than
//        max_wrench_age_s), kSingularity.
#ifndef VISFORCE_LIBS_MOTION_INSERT_H_
#define VISFORCE_LIBS_MOTION_INSERT_H_

#include <memory>

#include "absl/status/statusor.h"
#include "libs/force/payload.h"
#include "libs/motion/cell_model.h"
#include "libs/motion/motion_law.h"
#include "libs/motion/motion_types.h"

namespace visforce::motion {

struct InsertParams {
  // The payload model (sensor's IdentifyPayload / GetPayload).
  force::Payload payload;
  // Expected travel along tool z from the start to the seated pose
  // (planning's target pose minus the pose at contact), m. Required (> 0).
  double seat_depth_m = 0;
  double seat_depth_tolerance_m = 0.003;

  double insertion_force_n = 20.0;   // axial push
  double force_threshold_n = 30.0;   // lateral response threshold (paper)
  double torque_threshold_nm = 3.0;  // torque response threshold (paper)
  double abort_force_n = 80.0;
  double abort_torque_nm = 8.0;

  double max_speed_mps = 0.005;    // axial, free of load
  double seat_speed_mps = 0.0005;  // axial, within seat_zone_m of the seat
  double seat_zone_m = 0.004;
  // Admittance gains (per unit of force / torque error).
  double axial_gain_mps_per_n = 5e-5;
  double lateral_gain_mps_per_n = 2e-5;
  double angular_gain_rad_s_per_nm = 2e-4;
  double max_lateral_speed_mps = 0.003;
  double max_angular_speed_rad_s = 0.01;

  double seat_force_tolerance_n = 5.0;
  double seat_dwell_s = 0.2;
  double max_stroke_m = 0.040;
  double timeout_s = 60.0;
  double backoff_m = 0.005;
  double backoff_speed_mps = 0.005;
  double max_wrench_age_s = 0.008;  // two 4 ms RSI cycles
};

// InvalidArgument naming the field (seat_depth_m <= 0, non-positive
// speeds/gains/limits, thresholds above the abort limits, insertion force
// above the abort force, max_stroke_m below the seat depth, a payload mass
// < 0); FailedPrecondition from CheckReadyForCommand / CheckToolForCommand.
absl::StatusOr<std::unique_ptr<MotionLaw>> PrepareInsert(
    const CellModel& cell, const ControlSnapshot& snapshot,
    const InsertParams& params);

}  // namespace visforce::motion

#endif  // VISFORCE_LIBS_MOTION_INSERT_H_
