// One insertion trial on the lockstep twin (sim/lockstep_motion.h), the way
// the cell runs it: the robot brings the twin's TRUE workpiece to a pose
// off its seat (a lateral offset across the mount face and a rotation about
// the face centre), at contact height (the first workpiece hole's rim
// `start_clearance_m` above its pin's tip), then libs/motion's Insert law
// (the same code visforce-motion runs) pushes it home. The seat depth the
// law is given is what motion would compute from planning's target: the
// nominal model (nominal kinematics and grasp), not the twin's truth.
//
// Judged against the truth: seated means the law ended done AND both pins
// are seated in the physics (CellPhysics::PinStates). Forces are the twin's
// true contact wrench on the workpiece at the tool origin in "tool",
// averaged over each 4 ms RSI cycle (single 0.5 ms physics steps of the
// stiff face chatter; the per-step maxima are reported beside them).
#ifndef VISFORCE_SIM_INSERTION_TRIAL_H_
#define VISFORCE_SIM_INSERTION_TRIAL_H_

#include <Eigen/Geometry>
#include <cstdint>
#include <functional>
#include <random>
#include <vector>

#include "absl/status/statusor.h"
#include "libs/motion/insert.h"
#include "libs/motion/motion_types.h"
#include "sim/lockstep_motion.h"
#include "sim/scenario.pb.h"
#include "sim/scenario_loader.h"

namespace visforce::sim {

struct InsertionTrialSpec {
  // The scenario's seed is replaced by this one (0: keep it), so every
  // trial has its own robot error, grasp offset and sensor noise.
  uint64_t seed = 0;
  // Offset of the true workpiece from its seated pose, in the seated
  // workpiece frame: across the face (m) and rotation about the face
  // centre (rad, applied as Rz * Ry * Rx).
  double dx_m = 0, dy_m = 0;
  double rx_rad = 0, ry_rad = 0, rz_rad = 0;
  // Extra distance along the mount normal (0: the first rim this far above
  // its pin tip).
  double start_clearance_m = 0.0002;
  // Give the law the guide pins' nominal positions in the tool frame
  // (NominalGuidePinsInTool), as the coordinator does from the job's spec.
  bool guide_pins = true;
  // The job's error in the seat depth it gives Insert (its target is
  // registered from the probed holes): sigma of a normal draw, seeded by
  // `seed`, added to the true seat as the controller will read it. 0.5 mm:
  // the twin's end-to-end target is within 1.1 mm of the truth in all
  // three axes together (tests/procedures_e2e_test.cc), registration rms
  // 0.62 mm in the demo.
  double seat_depth_sigma_m = 0.0005;
  // Law parameters (payload, seat depth and guide pins are filled in by
  // the trial).
  motion::InsertParams params;
  double max_s = 60.0;  // simulated
  // Called after every cycle of the law (diagnostics), may be empty.
  std::function<void(LockstepMotion&)> observer;
};

struct InsertionTrialResult {
  bool law_done = false;     // the law ended done (seated)
  bool pins_seated = false;  // both pins seated in the physics
  motion::StopDetail stop;   // when the law failed
  double time_s = 0;         // from the start of the law to its end
  // Peak true contact wrench (cycle means), and the per-step maxima.
  double peak_lateral_n = 0;
  double peak_torque_nm = 0;
  double peak_push_n = 0;  // axial, onto the mount
  double peak_step_force_n = 0;
  // The largest |F| of the true contact wrench over the whole trial (cycle
  // means): for "force never above the abort limit".
  double peak_force_n = 0;
  // Where the peak |T| and the peak push came: time from the start of the
  // law (s), the law's depth (m) and phase then (diagnostics).
  double peak_torque_at_s = 0, peak_torque_depth_m = 0;
  double peak_push_at_s = 0, peak_push_depth_m = 0;
  motion::MotionPhase peak_torque_phase = motion::MotionPhase::kInserting;
  // The peak |T| cycle's physics steps without contact (the contact
  // chattering then: bouncing on and off within the 4 ms cycle), and the
  // peak |T| over the cycles that did not chatter (every step in contact,
  // or none loaded): how much of the peak a resting contact carries.
  int peak_torque_free_steps = 0;
  double peak_resting_torque_nm = 0;
  motion::MotionPhase peak_push_phase = motion::MotionPhase::kInserting;
  // Worst pin lateral offset at the start, m (truth).
  double start_pin_offset_m = 0;
  // Depth the law travelled, and along the axis since the end of the push
  // (back-off: how far the workpiece retracted), m.
  double depth_m = 0;
  double final_depth_m = 0;
  double seat_depth_m = 0;  // what the law was given
  // Where the true seat is, as the controller's FK reads it (truth).
  double true_seat_depth_m = 0;
  bool backed_off = false;  // a kBackingOff phase was recorded
  // Where the law saw the push when it ended done: the centre of pressure
  // (T_y, -T_x) / push of its wrench (F_tool, T_tool) averaged over the
  // last seat_dwell_s, in the tool's xy plane, as its distance from the
  // tool axis and from the nearest guide pin (nominal, as the law has
  // them), m; -1 when the law did not end done or had no push there.
  double seat_cop_radius_m = -1;
  double seat_cop_to_pin_m = -1;
  // Contact chatter: of the cycles with a step above 5 N of contact, the
  // share that also had a step without contact (LockstepMotion
  // cycle_contact_free_steps), and of all their steps the share without.
  int loaded_cycles = 0;
  double chatter_cycle_share = 0;
  double chatter_step_share = 0;
};

// The workpiece holes that take the mount's pins, in the tool frame of the
// nominal grasp (what the services know; the true grasp differs).
absl::StatusOr<std::vector<Eigen::Vector3d>> NominalGuidePinsInTool(
    const Scenario& scenario);

absl::StatusOr<InsertionTrialResult> RunInsertionTrial(
    const Scenario& scenario, const InsertionTrialSpec& spec);

// The insertion from wherever `lm` has the workpiece now (RunInsertionTrial
// once it has brought it to its start; or after an approach, from its
// contact): the seat depth, payload and pins as the job gives them, the law
// run to its end and judged by the truth. `seated` is the scenario's
// (ComputeSeatedPose of lm.scenario()); of `spec`, the pose fields are not
// used.
absl::StatusOr<InsertionTrialResult> InsertFromHere(
    LockstepMotion& lm, const SeatedPose& seated,
    const InsertionTrialSpec& spec);

// The Monte-Carlo draw: the workpiece centre in a disc of
// `radius_m` across the face, rotations uniform in +-tilt_rad about the
// face's in-plane axes and +-twist_rad about its normal, redrawn until both
// pins' lateral offsets (truth) are within `radius_m`, seed per trial.
InsertionTrialSpec DrawInsertionTrial(const Scenario& scenario,
                                      std::mt19937_64& rng, double radius_m,
                                      double tilt_rad, double twist_rad);
// `n` such draws from one generator seeded with `seed`: the same seed, the
// same trials (bench/insertion_bench --seed and the Monte-Carlo test).
std::vector<InsertionTrialSpec> DrawInsertionTrials(const Scenario& scenario,
                                                    int n, uint64_t seed,
                                                    double radius_m,
                                                    double tilt_rad,
                                                    double twist_rad);

}  // namespace visforce::sim

#endif  // VISFORCE_SIM_INSERTION_TRIAL_H_
