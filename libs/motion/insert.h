// Pin-guided insertion under hybrid force/position control in the tool
// frame (paper §4, Fig. 7; z out of the mounting face, towards the mount):
//  - along z: advance at a speed set by the axial force error, an
//    admittance towards insertion_force_n of push, capped at
//    max_speed_mps on the cones, shank_speed_mps on the shanks (and from
//    1 mm short of where seat_depth_m puts their tops: shank_length_m;
//    wedge_speed_mps once a hole has wedged there), and seat_speed_mps
//    within seat_zone_m of the expected seat depth, and throttled by the
//    load: cap * (1 - max(|F_xy| / force_threshold_n,
//    |T| / torque_threshold_nm)), on the filtered wrench and, short of half
//    of lead_in_length_m past the first touch (where a bore strikes its
//    cone), on the unfiltered one too;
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
//        seat_force_tolerance_n of insertion_force_n, its centre of
//        pressure within seat_cop_radius_m of the axis and no progress
//        (the setpoint on by under seat_progress_m, not turning about a
//        corner) for seat_dwell_s;
//   failed, after backing off backoff_m along -z at backoff_speed_mps
//        (phase kBackingOff; the reason is set from the start of it),
//        complying across z as it goes (v_xy = 2 lateral_gain F_xy,
//        w_xy = cone_tilt_gain T_xy, w_z = angular_gain T_z: holes wedged
//        on the shanks at an angle, pulled straight out, dragged the pins
//        at 260 N on the twin):
//        kForceLimit / kTorqueLimit — |F| / |T| above abort_force_n /
//          abort_torque_nm;
//        kBeyondCapture — blocked before the holes took the pins' cones:
//          the push reached short of the seat with no side load, or no
//          progress for no_progress_s, within half of lead_in_length_m of
//          where the pins were first felt (the pin's tip stands on the
//          face outside its hole);
//        kNoProgress — stuck deeper than that, short of the seat (jammed);
//        kStrokeExceeded — deeper than max_stroke_m;
//        kTimeExceeded — longer than timeout_s;
//   starting above force_threshold_n / torque_threshold_nm (the approach's
//        stop left the pins loaded): first back off as the back-off does
//        until |F| and |T| fall under the response thresholds, then insert;
//        failed (kForceLimit / kTorqueLimit, after backing off) if the load
//        grows past both 1.25 times the abort limits and 1.2 times where it
//        started (in the first 30 ms, while it may still rise over the
//        loop's delay and the servo's lag, past 1.5 times the larger of
//        the two), or is not released within backoff_m;
//   failed without backing off (the setpoint freezes: the inputs that would
//        guide a retraction are gone): kWrenchStale (older than
//        max_wrench_age_s for longer than max_wrench_gap_s; the setpoint
//        holds from the first stale cycle), kSingularity.
#ifndef VISFORCE_LIBS_MOTION_INSERT_H_
#define VISFORCE_LIBS_MOTION_INSERT_H_

#include <Eigen/Geometry>
#include <memory>
#include <vector>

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
  // How far the real seat may lie from seat_depth_m (target pose error):
  // on the lockstep twin's Monte-Carlo the seats were -1.2..+1.6 mm from
  // it. Holes jammed on the shanks within it pass for seated (their wrench
  // is a seated face's): at 4 mm one jammed 4 mm short did.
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
  // at max_speed_mps on the lead-in cones; within seat_zone_m of the
  // earliest possible seat (seat_depth - tolerance; the zone also covers a
  // face tilted by up to ~1 deg, whose corner meets the mount early) the
  // gain and cap drop to seat_axial_gain / seat_speed: the stiff face may
  // come any moment, and its stiffness times the loop's delay bounds the
  // overshoot (7.7e6 N/m x 8 ms x 0.12 mm/s = 7 N on the twin). The cap
  // falls linearly with the load max(|F_xy| / force_threshold,
  // |T| / torque_threshold) to zero at the thresholds.
  double max_speed_mps = 5e-4;
  double axial_gain_mps_per_n = 1e-4;
  // Past the lead-in (lead_in_length_m, the pins' cone length, deeper than
  // where the pins were first felt, and nothing felt for 0.2 s), or past
  // half of it without a side load (off the cones; with guide_pins_tool,
  // either pin without its own side load: one hole off its cone wedges as
  // hard as two), the holes slide along
  // the shanks at up to shank_speed_mps. Never felt (started short of the
  // pins: a false contact), it stays at max_speed_mps. A hole tilted to its
  // pin wedges on the shank as stiffly as the face meets the mount, and
  // the load rises over the loop's delay by that stiffness times the speed
  // (~5e6 N/m x 8 ms on the twin): at 2 mm/s 58 N and 10 N·m within one
  // cycle (3 of 50 trials aborted torque_limit), at 0.5 mm/s up to 16 N
  // above the push and 6.1 N·m (a 20 N push at one pin, 0.29 m off the
  // axis), at 0.25 mm/s 8 N and 5.4 N·m.
  double lead_in_length_m = 0.011;  // the 10 mm cones + 1 mm
  // The pins' shanks, mount to cone (0: not known): from 1 mm short of
  // seat_depth_m - shank_length_m on, at shank_speed_mps whatever is felt.
  // A hole centred on its pin is first felt deep on its cone, so half the
  // lead-in past that touch can come after its bore is on the shank: one
  // tilted 1.2 deg wedged 2.4 mm onto it at the cone speed, 4.4 N·m on the
  // twin. The default is the paper's pins (15 mm shanks, 10 mm cones).
  double shank_length_m = 0.015;
  double shank_speed_mps = 2.5e-4;
  // Once a push above wedge_push_n comes without a side load there (a hole
  // wedged on its shank), on down to the seat zone at wedge_speed_mps: the
  // wedged hole rubs on as it slides, and let go at the shank speed it
  // wedged again within a cycle (stick-slip at ~20 N). With it the
  // Monte-Carlo's worst overshoot fell from 8 to 4 N, its peak |T| from 5.4
  // to 4.3 N·m. 0 turns it off.
  double wedge_push_n = 5.0;
  double wedge_speed_mps = 1.5e-4;
  double seat_zone_m = 0.004;
  // 0.12 mm/s: a face landing on one corner loads it with the shanks'
  // rub plus the mount's stiffness times this speed times the loop's
  // delay, at a 0.29 m lever. At 0.15 mm/s, of the 1000 Monte-Carlo
  // trials two landings (and two bores striking their cones) passed
  // 4 N·m and one seated face rocked 11.5 N of overshoot; at 0.12 mm/s
  // one landing does (4.16 N·m) and the overshoot stays under 8.5 N, for
  // +11 s median.
  // (A face turning about a corner moves the axis on by only the corner's
  // share of this speed: the seat test counts that turn as progress.)
  double seat_speed_mps = 1.2e-4;
  double seat_axial_gain_mps_per_n = 8e-6;
  // Compliance across z: v_xy = lateral_gain F_xy, w_z = angular_gain T_z,
  // w_xy = tilt_gain T_xy. angular_gain = lateral_gain / r^2 with r the
  // pins' distance from the tool z axis (0.287 m here) decouples two pins
  // on opposite sides: each moves along its own side load. The gains are
  // bounded by the contact's stiffness times the loop's delay (on the
  // twin 7.7e6 N/m x 8 ms: lateral_gain below ~8e-6).
  double lateral_gain_mps_per_n = 4e-6;
  double angular_gain_rad_s_per_nm = 5e-5;
  double tilt_gain_rad_s_per_nm = 5e-5;
  // The tilt gain while a hole rides a cone (side load above half the
  // push, short of the shanks as shank_speed_mps has them): the cone's
  // axial stiffness is the contact's times sin^2(half-angle), ~12x softer
  // than the face, and the axial push on the leading pin's cone turns the
  // face level before the other pin arrives. On the shanks it is
  // tilt_gain: a wedged bore is as stiff as the face.
  double cone_tilt_gain_rad_s_per_nm = 1e-3;
  // The paper's scheme: across z, hold position while |F_xy| and |T| stay
  // under the response thresholds, comply above them (until both fall
  // below release_fraction of them). false: comply at every load (see
  // docs/ARCHITECTURE.md §motion for why that is the default: one pin's
  // 10 N on its cone is already 2.9 N·m about the tool axis).
  bool hold_below_thresholds = false;
  // A push carried by one point of the face (push above pivot_min_push_n,
  // side load below the push): turn about that point at pivot_gain times
  // the tilt torque, so the rest of the face comes down while the point
  // keeps its load. 0 turns it off. The point must lie between
  // min_pivot_radius_m (nearer, it is the face pressed flat) and
  // max_pivot_radius_m of the tool axis. (0.25 m left a face 0.4 deg off
  // on a corner at 0.23 m, closing at the tilt gain: 80 s.) Once the push,
  // filtered at 0.1 s, has come back from such a point to within 5 cm of
  // the axis the face lies flat (the far side bears too): no more pivot
  // or tilt there; a stiff flat face otherwise rocks between its corners.
  // Only within the seat depth's tolerance (short of it the face cannot
  // lie flat), and not if the push then stays beyond min_pivot_radius_m
  // for 1 s: holes coming off a wedge swing it through the middle onto a
  // corner, where the face then stood until the timeout.
  double pivot_gain_rad_s_per_nm = 3e-4;
  double pivot_min_push_n = 2.0;
  double min_pivot_radius_m = 0.15;
  double max_pivot_radius_m = 0.5;
  // Jammed on the shanks (guide pins given; half of lead_in_length_m past
  // where the pins were first felt, not on a face found flat, a push above
  // follow_force_n with no side load and its centre of pressure within
  // jam_cop_radius_m of the axis):
  // the holes are tilted to the pins about the line through them, which
  // nothing on the cones turns, and wedge where clearance / engaged length
  // falls below the tilt (0.6 deg at 9 mm on the twin). Turn about that
  // line along the torque at jam_gain, up to jam_max_rate (about the line
  // only: a turn across it slides the holes along their pins, which the
  // wedge's friction holds stiffly). 0 turns it off. Without it 11 of the
  // Monte-Carlo's 50 trials ended no_progress, jammed 3-6 mm short.
  double jam_gain_rad_s_per_nm = 2e-2;
  double jam_cop_radius_m = 0.1;
  double jam_max_rate_rad_s = 0.002;
  // The rate within the seat depth's tolerance, where the face may already
  // lie on the mount (~7.7e5 N·m/rad on the twin: 0.6 N·m a cycle); holes
  // still wedged there, 2 mm short, passed for seated or stayed stuck.
  double jam_seat_rate_rad_s = 2e-4;
  // The two guide pins' positions in the tool frame (the workpiece holes
  // that take them), m; or none. With them each pin's side load is taken
  // from the wrench (the force across the line through the pins and the
  // torque about z; along that line only their sum is seen), each hole
  // complies along its own pin's load (2 * lateral_gain per N, plus the
  // lead-in's rate below), and one rigid motion of the face fits the two.
  // Without them the face complies about the tool axis (the gains above).
  std::vector<Eigen::Vector3d> guide_pins_tool;
  // Riding a lead-in: while the side load exceeds follow_force_n, move
  // along it at follow_lead * v_z * tan(lead_in_half_angle), the rate at
  // which the cone moves the hole (0 turns that off).
  double lead_in_half_angle_rad = 0.2915;  // atan(3.0 / 10.0): the Ø7 pins
  double follow_force_n = 3.0;
  double follow_lead = 1.0;
  double follow_torque_nm = 0.5;
  double max_lateral_speed_mps = 0.002;
  double max_angular_speed_rad_s = 0.01;
  // Bounds on the commanded twist's change: the sensor also weighs the
  // payload's inertia (30 kg at 0.05 m/s^2 reads as 1.5 N), so a speed
  // step would read as a contact (1 -> 5 mm/s in one 4 ms cycle: 37 N).
  double max_acceleration_mps2 = 0.25;
  double max_angular_acceleration_rad_s2 = 1.0;

  // Seated: push within seat_force_tolerance_n of the insertion force, at
  // least seat_depth - tolerance deep, the push spread over the face (its
  // centre of pressure, |T_xy| / push, within seat_cop_radius_m of the tool
  // axis: not on a corner or one pin; a face found flat, above, too),
  // without progress, for seat_dwell_s. The push and the centre of
  // pressure here are filtered at 0.1 s.
  double seat_force_tolerance_n = 2.0;
  double seat_cop_radius_m = 0.25;
  // ... and no progress: the setpoint moves on by less than this over the
  // dwell, and does not turn the face about a corner (the pivot above).
  double seat_progress_m = 1e-5;
  double seat_dwell_s = 0.2;
  // Blocked short of the seat (push reached, depth below seat_depth -
  // tolerance and within half of lead_in_length_m of the first touch:
  // deeper it is a hole wedged on its pin or the face met early at a
  // corner) for blocked_dwell_s: beyond capture if |F_xy| stays under
  // side_load_n, else (after no_progress_s without min_progress_m of
  // depth) no progress.
  double blocked_dwell_s = 0.3;
  double side_load_n = 5.0;
  double no_progress_s = 3.0;
  double min_progress_m = 1e-4;
  // 0: seat_depth + 2 tolerances.
  double max_stroke_m = 0;
  // The Monte-Carlo's slowest seat took 172 s (p50 118 s).
  double timeout_s = 240.0;
  double backoff_m = 0.005;
  double backoff_speed_mps = 0.002;
  double max_wrench_age_s = 0.008;  // two 4 ms RSI cycles
  // A wrench older than max_wrench_age_s holds the setpoint (the robot
  // stands still); stale for longer than this, the insertion fails
  // kWrenchStale. On the 2-core twin the F/T stream misses 8 ms about once
  // in 2,500 cycles, for one or two cycles.
  double max_wrench_gap_s = 0.05;
  // Every decision uses the contact wrench low-pass filtered (first order)
  // with this time constant: a stiff contact chatters, and single samples
  // of it swing between zero and twice the mean. 0 = raw samples.
  double wrench_filter_s = 0.010;
};

// InvalidArgument naming the field (seat_depth_m <= 0, non-positive
// speeds/gains/limits/lengths, a lead-in half-angle not below 90 deg,
// thresholds above the abort limits, insertion force above the abort
// force, max_stroke_m below the seat depth, a payload mass < 0).
absl::Status CheckInsertParams(const InsertParams& params);

// CheckInsertParams; FailedPrecondition from CheckReadyForCommand /
// CheckToolForCommand.
absl::StatusOr<std::unique_ptr<MotionLaw>> PrepareInsert(
    const CellModel& cell, const ControlSnapshot& snapshot,
    const InsertParams& params);

}  // namespace visforce::motion

#endif  // VISFORCE_LIBS_MOTION_INSERT_H_
