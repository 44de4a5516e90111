// A control law: one motion (a joint move, a linear move, a trajectory, the
// guided approach, the insertion) as a state machine stepped once per RSI
// telegram by RsiControl. Laws are built off the RSI thread by the
// Prepare* functions (libs/motion/moves.h, approach.h, insert.h), which
// validate and allocate everything they need; Step() then runs on the RSI
// thread and must not allocate, lock, log or format text.
//
// RsiControl owns the generic parts: RSI sessions, missed cycles, following
// error, the decelerating Stop(), LinkLost(), untrusted telegrams, and the
// setpoint monitors every law is subject to (joint range, joint speed,
// workspace). A law only computes its next setpoint and says when it is done
// or why it failed.
#ifndef VISFORCE_LIBS_MOTION_MOTION_LAW_H_
#define VISFORCE_LIBS_MOTION_MOTION_LAW_H_

#include <Eigen/Geometry>
#include <cstdint>

#include "libs/drivers/rsi/rsi_codec.h"
#include "libs/kinematics/kr210.h"
#include "libs/motion/cell_model.h"
#include "libs/motion/motion_types.h"

namespace visforce::motion {

// What a law sees in one cycle. References are valid during Step() only.
struct CycleState {
  uint64_t ipoc = 0;
  double cycle_s = 0.004;
  // RSI cycles since the previous telegram (1 normally; more after missed
  // cycles, within RsiControlOptions::max_missed_cycles).
  int cycles = 1;
  // Cycles this law has been stepped, counting this one (1 at the first).
  uint64_t law_cycles = 0;
  const drivers::rsi::RobotState* telegram = nullptr;
  Joints measured{};   // AIPos
  Joints commanded{};  // the setpoint of the previous cycle
  const CycleInputs* inputs = nullptr;
  const CellModel* cell = nullptr;
  const kinematics::Kr210Kinematics* kinematics = nullptr;
};

// The outcome of one Step().
struct LawStep {
  MoveResult result = MoveResult::kRunning;
  // Why, when result is kFailed; a law that backs off before failing keeps
  // result kRunning with the reason here and phase kBackingOff.
  StopDetail stop;
  // The new setpoint (must be set every cycle; holding = commanded).
  Joints setpoint{};
  // Guided laws fill a record every cycle.
  bool has_record = false;
  MotionRecord record;
  // The contact wrench the law used this cycle (for the snapshot).
  bool has_wrench = false;
  Vec3 F_tool{};
  Vec3 T_tool{};
  double wrench_age_s = 0;
  bool has_guidance = false;
  double guidance_age_s = 0;
};

class MotionLaw {
 public:
  virtual ~MotionLaw() = default;

  virtual MotionKind kind() const = 0;
  // Planned time of a path law; 0 for open-ended laws.
  virtual double planned_duration_s() const { return 0; }
  // The commanded axes the law was prepared from: Start() refuses the law
  // (kSetpointMoved) when the control's commanded axes differ from these by
  // more than kStartToleranceRad.
  virtual const Joints& start_joints() const = 0;
  // Cartesian laws are refused while the tool check fails.
  virtual bool cartesian() const = 0;
  // The joint target for the snapshot (path laws), else zeros.
  virtual Joints target() const { return Joints{}; }
  virtual MotionPhase phase() const = 0;

  // One RSI cycle. No allocation, no locks, no text.
  virtual LawStep Step(const CycleState& state) = 0;

  static constexpr double kStartToleranceRad = 1e-6;
};

}  // namespace visforce::motion

#endif  // VISFORCE_LIBS_MOTION_MOTION_LAW_H_
