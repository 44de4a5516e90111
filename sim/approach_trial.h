// One visually guided approach on the lockstep twin (sim/lockstep_motion.h),
// the way the cell runs it: the robot holds the twin's TRUE workpiece
// `standoff_m` in front of its true at-contact pose (the pins' tips
// `start_clearance_m` below the hole rims, aligned), and libs/motion's
// Approach law (the code visforce-motion runs) brings it onto the pins,
// open loop on the robot's own FK or closed loop on the tracked ee_body.
//
// What the law is given is what the services would have: the target is
// the true seated pose of the tool (the grasp as probing measured it) as
// the tracker sees the mount through the hand-eye, and the hand-eye is the
// twin's truth times a seeded error of hand_eye_error_m / _rad on each of
// X_world_base and X_tool_eebody (the sizes sim/hand_eye_twin_test.cc
// measures for a 12-pose calibration on the twin). The robot's absolute
// error, the tracker's bias field and correlated noise are the scenario's.
//
// Judged against the truth: the pins' lateral offsets when the law ends
// (CellPhysics::PinStates) and the twin's true contact wrench.
#ifndef VISFORCE_SIM_APPROACH_TRIAL_H_
#define VISFORCE_SIM_APPROACH_TRIAL_H_

#include <cstdint>
#include <functional>
#include <optional>

#include "absl/status/statusor.h"
#include "libs/motion/approach.h"
#include "libs/motion/motion_types.h"
#include "sim/insertion_trial.h"
#include "sim/lockstep_motion.h"
#include "sim/scenario.pb.h"

namespace visforce::sim {

struct ApproachTrialSpec {
  // The scenario's seed is replaced by this one (0: keep it): the robot's
  // error, the tracker's bias and the hand-eye error are drawn from it.
  uint64_t seed = 0;
  bool closed_loop = true;
  double standoff_m = 0.050;
  double start_clearance_m = 0.0002;
  double hand_eye_error_m = 0.3e-3;
  double hand_eye_error_rad = 0.03 * kinematics::kDegToRad;
  // Law parameters (target, hand-eye, payload and closed_loop are filled in
  // by the trial).
  motion::ApproachParams params;
  double max_s = 30.0;  // simulated
  // Called after every cycle of the law (fault injection, diagnostics);
  // the argument is the time since the law started.
  std::function<void(LockstepMotion&, double)> observer;
  // Then insert from the approach's contact, as the job does
  // (InsertFromHere with this spec; its seed is the trial's): only when
  // the approach ended done.
  std::optional<InsertionTrialSpec> then_insert;
};

struct ApproachTrialResult {
  motion::MoveSnapshot move;  // the law's end (result, stop)
  double time_s = 0;          // from its start to its end
  // Worst pin lateral offset (truth) at the start and when the law ended.
  double start_pin_error_m = 0;
  double end_pin_error_m = 0;
  // RSI cycles from the law's start: the first one whose true contact
  // |F| (cycle mean) exceeded contact_force_n (-1: none), and the one the
  // law ended on.
  int64_t force_crossed_cycle = -1;
  // The same for the F/T sensor's latest record at each telegram (raw, less
  // its reading at rest before the law): what a wrist sensor reports. On
  // the twin it lags the contact at the pins by a few cycles at an impact:
  // the stiff contact chatters at the physics step (0.5 ms) and the 1 kHz
  // sensor samples it in phase, seeing mostly the low half.
  int64_t sensor_crossed_cycle = -1;
  int64_t end_cycle = 0;
  // Largest true |F| over the law (cycle means).
  double peak_force_n = 0;
  // How far the true tool moved from the law's end to 0.3 s later.
  double coast_m = 0;
  // How far the commanded axes moved over those 0.3 s, rad.
  double setpoint_moved_rad = 0;
  // The insertion after it (spec.then_insert), from 0.3 s after the
  // approach ended.
  std::optional<InsertionTrialResult> insertion;
};

absl::StatusOr<ApproachTrialResult> RunApproachTrial(
    const Scenario& scenario, const ApproachTrialSpec& spec);

}  // namespace visforce::sim

#endif  // VISFORCE_SIM_APPROACH_TRIAL_H_
