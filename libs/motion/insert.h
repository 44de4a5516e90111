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
  // How far the real seat may lie from seat_depth_m (target pose error).
  double seat_depth_tolerance_m = 0.002;

  double insertion_force_n = 10.0;  // axial push
  // Response thresholds (the paper's): comply across z once |F_xy| or |T|
  // exceeds them, until both fall below release_fraction of them.
  double force_threshold_n = 30.0;
  double torque_threshold_nm = 3.0;
  double release_fraction = 0.25;
  double abort_force_n = 80.0;
  double abort_torque_nm = 8.0;

  // Axial admittance: v_z = axial_gain * (insertion_force - push), capped
  // at max_speed_mps; within seat_zone_m of the earliest possible seat
  // (seat_depth - tolerance) the stiff face may come any moment, so the
  // gain and cap drop to seat_axial_gain / seat_speed (the face's
  // stiffness times the loop's delay bounds the overshoot).
  double max_speed_mps = 0.001;
  double axial_gain_mps_per_n = 1e-4;
  // Past the lead-in (deeper than lead_in_length_m, the pins' cone length,
  // or off the cone it rode down) the holes slide along the shanks at up to
  // shank_speed_mps.
  double lead_in_length_m = 0.011;  // the 10 mm cones + 1 mm
  double shank_speed_mps = 0.005;
  double seat_zone_m = 0.001;
  double seat_speed_mps = 1e-4;
  double seat_axial_gain_mps_per_n = 6e-6;
  // Compliance across z above the thresholds (per N of lateral force, per
  // N·m of torque about the tool z and about the face's in-plane axes).
  double lateral_gain_mps_per_n = 7e-6;
  double angular_gain_rad_s_per_nm = 3e-5;
  double tilt_gain_rad_s_per_nm = 3e-4;
  // Following the lead-in: while a side load above follow_force_n (or a
  // torque about z above follow_torque_nm) shows a pin riding on its cone,
  // move across z the way the cone pushes, at the rate its half-angle
  // makes the hole slide for the axial speed (v_z tan(lead_in_half_angle)),
  // and turn about z at that rate over guide_radius_m (the pins' distance
  // from the tool z axis; 0 turns that off). The pins' geometry, not a
  // gain: the cone guides, the admittance above only removes what is left.
  double lead_in_half_angle_rad = 0.2915;  // atan(3.0 / 10.0): the Ø7 pins
  double follow_force_n = 3.0;
  // On the cones (before lead_in_length_m), a torque about an in-plane
  // axis above follow_torque_nm turns the face with it at this gain: the
  // cone is soft against it (its axial stiffness times the pins' radius
  // squared), so the tilt closes before the shanks would wedge it.
  double tilt_follow_gain_rad_s_per_nm = 1e-3;
  // >1 leads the cone: the hole moves across faster than the cone
  // requires, so it leaves the cone's foot inside the clearance rather than
  // on the shank's edge.
  double follow_lead = 1.3;
  double follow_torque_nm = 0.5;
  double guide_radius_m = 0.0;
  double max_lateral_speed_mps = 0.002;
  double max_angular_speed_rad_s = 0.01;
  // Bounds on the commanded twist's change: the sensor also weighs the
  // payload's inertia (30 kg at 0.05 m/s^2 reads as 1.5 N), so a speed
  // step would read as a contact (1 -> 5 mm/s in one 4 ms cycle: 37 N).
  double max_acceleration_mps2 = 0.25;
  double max_angular_acceleration_rad_s2 = 1.0;

  // Seated: push within seat_force_tolerance_n of the insertion force, at
  // least seat_depth - tolerance deep, for seat_dwell_s.
  double seat_force_tolerance_n = 3.0;
  double seat_dwell_s = 0.2;
  // Blocked short of the seat (push reached, depth below seat_depth -
  // tolerance) for blocked_dwell_s: beyond capture if |F_xy| stays under
  // side_load_n, else (after no_progress_s without min_progress_m of
  // depth) no progress.
  double blocked_dwell_s = 0.3;
  double side_load_n = 5.0;
  double no_progress_s = 3.0;
  double min_progress_m = 1e-4;
  // 0: seat_depth + 2 tolerances.
  double max_stroke_m = 0;
  double timeout_s = 120.0;
  double backoff_m = 0.005;
  double backoff_speed_mps = 0.002;
  double max_wrench_age_s = 0.008;  // two 4 ms RSI cycles
  // Every decision uses the contact wrench low-pass filtered (first order)
  // with this time constant: a stiff contact chatters, and single samples
  // of it swing between zero and twice the mean. 0 = raw samples.
  double wrench_filter_s = 0.010;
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
