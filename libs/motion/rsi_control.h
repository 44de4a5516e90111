// Robot motion over KUKA RSI as a pure state machine: one call per
// controller telegram, no sockets, threads or clock, so it runs in the
// lockstep twin (sim/lockstep.h) for tests and unchanged on visforce-motion's
// RSI thread. It runs every motion: the law (libs/motion/motion_law.h) that
// Start() hands it computes the setpoint, RsiControl does the rest.
//
// Correction semantics: the "absolute" AXISCORR setup documented in
// libs/drivers/rsi/rsi_codec.h. The controller moves its axes to
//   commanded = session_start + AK
// where session_start is the axis position when RSI was switched on. We take
// session_start from the first telegram's ASPos (the setpoint, exact, and
// equal to the actual axes when RSI starts) or, without ASPos, its AIPos,
// and answer every telegram with AK = commanded − session_start, so holding
// still is "send the same AK again", never "send zero".
//
// Sessions: the first telegram starts a session, and so does a telegram
// after the controller must have stopped RSI: an IPOC that goes backwards, a
// <Delay> count that went down, or an IPOC step that leaves at least
// controller_max_late_packets cycles unanswered (a KR C4 stops RSI after that
// many consecutive late replies, so such a gap cannot be a session that is
// still running). A new session re-bases AK on the axes, so AK restarts at
// zero. controller_max_late_packets must be the controller's own limit (its
// RSI ETHERNET object configuration): set lower, a running session would be
// taken for a new one and the robot sent back to its old start; set higher,
// a quick restart would be missed and the old correction applied twice.
//
// A motion ends done when its law says so, or failed with a StopReason:
//   the law's own (see moves.h, approach.h, insert.h);
//   kRequested       — Stop(): a decelerating stop, every axis braking at
//                      its acceleration limit from the setpoint's last
//                      velocity, synchronized, on the motion's line; ends
//                      idle;
//   kFollowingError  — a measured axis more than max_following_error_rad
//                      off the commanded one (value rad, index axis);
//   kMissedCycles    — more than max_missed_cycles cycles missed in one IPOC
//                      step (value: cycles missed);
//   kRsiRestart      — a new RSI session during the motion;
//   kLinkLost        — LinkLost() (value: seconds without a telegram);
//   kUntrustedTelegram — no AIPos, or a non-finite / out-of-range axis
//                      (index axis, value rad); OnTelegram also errs;
//   kJointLimit      — a setpoint axis outside its range (index, value rad,
//                      limit rad);
//   kSpeedLimit      — a setpoint axis step faster than the KR210's max
//                      speed for that axis (index, value rad/s, limit);
//   kWorkspaceLimit  — the tool setpoint outside the cell's workspace box
//                      (index: coordinate, value m, limit m).
// Every failure but kRequested leaves the control in kFault with the
// setpoint frozen where it was (the robot holds; nothing jumps) until the
// next Start; a law that backs off first does so before it fails.
//
// Telegrams that cannot be trusted (no AIPos, a non-finite or out-of-range
// axis) get an error from OnTelegram; the RSI server answers those with the
// Stop flag, so the robot never moves on bad data.
//
// OnTelegram does not allocate, lock or format text in any cycle once the
// session runs (tests count allocations); errors for untrusted telegrams
// are the exception (they stop the robot anyway).
#ifndef VISFORCE_LIBS_MOTION_RSI_CONTROL_H_
#define VISFORCE_LIBS_MOTION_RSI_CONTROL_H_

#include <array>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "libs/drivers/rsi/rsi_codec.h"
#include "libs/kinematics/kr210.h"
#include "libs/motion/cell_model.h"
#include "libs/motion/motion_law.h"
#include "libs/motion/motion_types.h"
#include "libs/realtime/spsc_ring.h"
#include "libs/trajectory/joint_trajectory.h"

namespace visforce::motion {

struct RsiControlOptions {
  // The controller's cycle, s (0.004 or 0.012).
  double cycle_s = 0.004;
  CellModel cell;
  // The controller's limit of consecutive late replies before it stops RSI
  // (see "Sessions" above); >= 1.
  int controller_max_late_packets = 10;
  // IPOC steps of more than 1 + this many cycles during a motion fail it.
  int max_missed_cycles = 2;
  double max_following_error_rad = 2.0 * kinematics::kDegToRad;
  // Accepted slack of a measured axis outside its limits (encoder noise).
  double axis_range_slack_rad = 0.5 * kinematics::kDegToRad;
  // Capacity of the record ring (MotionRecord per guided cycle).
  size_t record_capacity = 8192;
  // Collision guard over every motion, with no payload model needed: the
  // raw F/T reading (fresh: at most max_guard_wrench_age_s old) may change
  // from its value when the motion started by this much plus what the
  // static load turning with the sensor explains (2·|F₀|·sin(Δθ/2), Δθ the
  // sensor's rotation since then, |F₀| the start reading with its bias: an
  // upper bound); beyond, or with a non-zero sensor status word, the
  // motion fails (kCollision, kSensorFault; either on two consecutive
  // cycles, so that one odd sample does not stop it) and the robot holds.
  // Newtons; 0 turns the guard off (both checks). It is a crash guard, not
  // a contact limit (the guided laws have their own, 80 N by default): the
  // real-time twin's F/T reading rings at hundreds of newtons and more
  // when the robot moves (no contact in its truth; its configs turn the
  // guard off); the crashes it is for read kilonewtons (2.5 kN on a pin
  // rim, 110 kN into the mount, the sensor saturated at 2.1 kN).
  double collision_force_n = 1500;
  double max_guard_wrench_age_s = 0.05;
};

class RsiControl {
 public:
  // InvalidArgument naming the option.
  static absl::StatusOr<std::unique_ptr<RsiControl>> Create(
      const RsiControlOptions& options);

  // The reply to one telegram (the RSI server fills in the IPOC). An error
  // means the telegram cannot be trusted; the server then answers Stop.
  absl::StatusOr<drivers::rsi::SensorReply> OnTelegram(
      const drivers::rsi::RobotState& telegram, const CycleInputs& inputs);

  // Starts a prepared law (RSI thread). Returns its move id, or 0 when
  // refused (no session, a motion running, the commanded axes moved since
  // the law was prepared, a Cartesian law while the tool check fails); the
  // reason is in snapshot().last_command. The law that is replaced (the
  // previous motion's, or `law` itself when refused) comes back in
  // *retired for the caller to free off the RSI thread.
  uint64_t Start(std::unique_ptr<MotionLaw> law,
                 std::unique_ptr<MotionLaw>* retired);

  // A decelerating stop of the running motion (no-op when none runs).
  // reason is what the move's result says (kRequested normally).
  void Stop(StopReason reason = StopReason::kRequested);

  // The caller saw no telegram for `silent_s`: fails a running motion and
  // freezes the setpoint (the session is kept: if the controller is still
  // running when telegrams resume, the same AK holds it where it is).
  void LinkLost(double silent_s = 0);

  const ControlSnapshot& snapshot() const { return snapshot_; }
  // The running motion or one of the last kHistory that ended.
  std::optional<MoveSnapshot> FindMove(uint64_t id) const;
  static constexpr int kHistory = 16;

  // The consumer end of the record ring (one consumer thread).
  realtime::SpscRing<MotionRecord>& records() { return records_; }

  const RsiControlOptions& options() const { return options_; }
  const CellModel& cell() const { return options_.cell; }
  const kinematics::Kr210Kinematics& kinematics() const { return kin_; }

 private:
  RsiControl(const RsiControlOptions& options, kinematics::Kr210Kinematics kin,
             trajectory::JointLimits full_limits);

  void StartSession(const drivers::rsi::RobotState& telegram,
                    const Joints& measured);
  // Ends the running motion with `result` and keeps it in history_.
  void EndMove(MoveResult result, const StopDetail& stop);
  // Ends it failed; kFault, the setpoint frozen.
  void Fail(const StopDetail& stop);
  void Step(const drivers::rsi::RobotState& telegram, const CycleInputs& inputs,
            int cycles);
  // The setpoint monitors; false (and failed) when one trips.
  bool CheckSetpoint(const Joints& setpoint, uint64_t ipoc);
  void UpdatePoses(const drivers::rsi::RobotState& telegram);

  RsiControlOptions options_;
  kinematics::Kr210Kinematics kin_;
  trajectory::JointLimits full_limits_;  // speed fraction 1
  ControlSnapshot snapshot_;
  realtime::SpscRing<MotionRecord> records_;
  std::unique_ptr<MotionLaw> law_;
  std::array<MoveSnapshot, kHistory> history_{};
  int history_size_ = 0;
  int history_next_ = 0;
  uint64_t next_move_id_ = 1;
  std::optional<int64_t> last_late_telegrams_;  // <Delay> of the last one
  struct Brake {
    Joints from{}, velocity{};
    double duration_s = 0, time_s = 0;
    StopReason reason = StopReason::kRequested;
  };
  Brake brake_;
  // The collision guard's reference: the first fresh reading of the
  // running motion and the sensor's orientation in base then.
  static constexpr int kGuardCycles = 2;
  struct Guard {
    bool armed = false;
    int faulted = 0, over = 0;  // consecutive cycles
    Eigen::Vector3d F0 = Eigen::Vector3d::Zero();
    Eigen::Matrix3d R0 = Eigen::Matrix3d::Identity();
  };
  Guard guard_;
  // False (and the motion failed) when the guard trips.
  bool CheckCollision(const CycleInputs& inputs, const Joints& measured,
                      uint64_t ipoc);
  Joints previous_commanded_{};  // the setpoint a cycle before commanded
};

// "A1 10.000 deg, ..." for messages.
std::string JointsToString(const Joints& q);

}  // namespace visforce::motion

#endif  // VISFORCE_LIBS_MOTION_RSI_CONTROL_H_
