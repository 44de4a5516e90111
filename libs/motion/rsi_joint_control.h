// Joint-position control of a KUKA robot over RSI, as a pure state machine:
// one call per controller telegram, no sockets, threads or clock, so it is
// tested against the twin's KR C4 model in lockstep and run unchanged by
// visforce-motion on the RSI server's thread.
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

// Moves: MoveJoints plans a synchronized trapezoid (libs/trajectory) from the
// commanded axes to the target within the KR210 limits scaled by a speed
// fraction, and steps it one RSI cycle per telegram (a missed cycle slows
// the move instead of making the setpoint jump). A move ends
//   done   — setpoint at the target and every measured axis within
//            arrival_tolerance_rad of it;
//   failed — Stop() (a decelerating stop: every joint brakes at its
//            acceleration limit on the move's line, synchronized), the
//            measured axes more than max_following_error_rad off the
//            commanded ones, more than max_missed_cycles cycles missed in one
//            IPOC step, an RSI restart, LinkLost(), a telegram that cannot
//            be trusted, or no arrival within settle_timeout_s.
// Every failure but Stop() leaves the control in kFault with the setpoint
// frozen where it was (the robot holds; nothing jumps) until the next
// explicit command.
//
// Telegrams that cannot be trusted (no AIPos, a non-finite or out-of-range
// axis) get an error from OnTelegram; the RSI server answers those with the
// Stop flag, so the robot never moves on bad data.
#ifndef VISFORCE_LIBS_MOTION_RSI_JOINT_CONTROL_H_
#define VISFORCE_LIBS_MOTION_RSI_JOINT_CONTROL_H_

#include <cstdint>
#include <deque>
#include <optional>
#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "libs/drivers/rsi/rsi_codec.h"
#include "libs/kinematics/kr210.h"
#include "libs/trajectory/joint_trajectory.h"

namespace visforce::motion {

enum class ControlMode {
  kNoSession,  // no telegram yet
  kIdle,       // holding the commanded axes
  kMoving,     // a move is being stepped
  kStopping,   // Stop(): braking to rest
  kFault,      // a move failed; holding; cleared by the next command
};
const char* ControlModeName(ControlMode mode);

struct RsiJointControlOptions {
  // The controller's cycle, s (0.004 or 0.012).
  double cycle_s = 0.004;
  kinematics::Kr210Parameters kinematics;
  // Joint accelerations per unit of max speed (libs/trajectory), 1/s; a
  // Stop() brakes at these full accelerations.
  double acceleration_per_speed = trajectory::kDefaultAccelerationPerSpeed;
  // The controller's limit of consecutive late replies before it stops RSI
  // (see "Sessions" above); >= 1.
  int controller_max_late_packets = 10;
  // IPOC steps of more than 1 + this many cycles during a move fail it.
  int max_missed_cycles = 2;
  double arrival_tolerance_rad = 2e-4;  // 0.011 deg
  double settle_timeout_s = 1.0;
  double max_following_error_rad = 2.0 * kinematics::kDegToRad;
  // Accepted slack of a measured axis outside its limits (encoder noise).
  double axis_range_slack_rad = 0.5 * kinematics::kDegToRad;
};

enum class MoveResult { kRunning, kDone, kFailed };

struct MoveRecord {
  uint64_t id = 0;
  MoveResult result = MoveResult::kRunning;
  // Why it failed, for a person (empty when done or running).
  std::string message;
  geometry::Joints target{};
  double planned_duration_s = 0;
  // RSI cycles stepped since the move started (x cycle_s = its time).
  uint64_t cycles = 0;
  uint64_t start_ipoc = 0;  // first telegram of the move (0 until then)
  uint64_t end_ipoc = 0;    // telegram that ended it
};

struct ControlStatus {
  ControlMode mode = ControlMode::kNoSession;
  uint64_t sessions = 0;  // RSI sessions seen
  uint64_t telegrams = 0;
  uint64_t ipoc = 0;  // of the last telegram
  std::optional<drivers::rsi::RobotState> last_telegram;
  geometry::Joints session_start{};
  geometry::Joints commanded{};   // session_start + AK
  geometry::Joints correction{};  // the AK of the last reply
  std::string last_fault;
  std::optional<MoveRecord> move;  // the running or the last move
};

class RsiJointControl {
 public:
  // InvalidArgument naming the option.
  static absl::StatusOr<RsiJointControl> Create(
      const RsiJointControlOptions& options);

  // The reply to one telegram (the RSI server fills in the IPOC). An error
  // means the telegram cannot be trusted; the server then answers Stop.
  absl::StatusOr<drivers::rsi::SensorReply> OnTelegram(
      const drivers::rsi::RobotState& telegram);

  // Starts a joint move; returns its id. FailedPrecondition without an RSI
  // session, while a move runs, or when the measured axes are more than
  // max_following_error_rad from the commanded ones (the move would start
  // from where the robot is not); InvalidArgument for a target outside the
  // joint limits (naming the axis) or a speed fraction outside (0, 1].
  absl::StatusOr<uint64_t> MoveJoints(const geometry::Joints& target,
                                      double speed_fraction);

  // A decelerating stop of the running move (no-op when none runs).
  void Stop(absl::string_view reason);

  // The caller saw no telegram for too long: fails a running move and
  // freezes the setpoint (the session is kept: if the controller is still
  // running when telegrams resume, the same AK holds it where it is).
  void LinkLost(absl::string_view why);

  const ControlStatus& status() const { return status_; }
  // The move with this id: running, or one of the last 16 that ended.
  std::optional<MoveRecord> FindMove(uint64_t id) const;
  const RsiJointControlOptions& options() const { return options_; }

 private:
  explicit RsiJointControl(const RsiJointControlOptions& options,
                           trajectory::JointLimits full_limits);
  void StartSession(const drivers::rsi::RobotState& telegram,
                    const geometry::Joints& measured);
  void Fail(const std::string& message, uint64_t ipoc);
  // Ends the running move with `result` and keeps it in history_.
  void EndMove(MoveResult result, std::string message, uint64_t ipoc);
  void Step(const geometry::Joints& measured, uint64_t ipoc);

  RsiJointControlOptions options_;
  trajectory::JointLimits full_limits_;  // speed fraction 1
  ControlStatus status_;
  uint64_t next_move_id_ = 1;
  // The running move's trajectory, or the braking profile of a stop.
  std::optional<trajectory::JointTrajectory> trajectory_;
  double move_time_s_ = 0;  // along trajectory_ (or the brake)
  double settle_time_s_ = 0;
  struct Brake {
    geometry::Joints from{}, velocity{};
    double duration_s = 0, time_s = 0;
    std::string reason;
  };
  std::optional<Brake> brake_;
  std::deque<MoveRecord> history_;  // ended moves, newest last
};

// "A1 10.000 deg, ..." for messages.
std::string JointsToString(const geometry::Joints& q);

}  // namespace visforce::motion

#endif  // VISFORCE_LIBS_MOTION_RSI_JOINT_CONTROL_H_
