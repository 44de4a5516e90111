#include "libs/motion/motion_types.h"

#include <cmath>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"

namespace visforce::motion {
namespace {

constexpr double kRadToDeg = 180.0 / kinematics::kPi;

std::string Axis(int32_t index) { return absl::StrCat("A", index + 1); }

}  // namespace

const char* StopReasonName(StopReason reason) {
  switch (reason) {
    case StopReason::kNone:
      return "none";
    case StopReason::kRequested:
      return "requested";
    case StopReason::kFollowingError:
      return "following_error";
    case StopReason::kMissedCycles:
      return "missed_cycles";
    case StopReason::kRsiRestart:
      return "rsi_restart";
    case StopReason::kLinkLost:
      return "link_lost";
    case StopReason::kUntrustedTelegram:
      return "untrusted_telegram";
    case StopReason::kWrenchStale:
      return "wrench_stale";
    case StopReason::kTrackingStale:
      return "tracking_stale";
    case StopReason::kForceLimit:
      return "force_limit";
    case StopReason::kTorqueLimit:
      return "torque_limit";
    case StopReason::kJointLimit:
      return "joint_limit";
    case StopReason::kSpeedLimit:
      return "speed_limit";
    case StopReason::kWorkspaceLimit:
      return "workspace_limit";
    case StopReason::kStrokeExceeded:
      return "stroke_exceeded";
    case StopReason::kTimeExceeded:
      return "time_exceeded";
    case StopReason::kNoProgress:
      return "no_progress";
    case StopReason::kBeyondCapture:
      return "beyond_capture";
    case StopReason::kToolMismatch:
      return "tool_mismatch";
    case StopReason::kNoContact:
      return "no_contact";
    case StopReason::kNotArrived:
      return "not_arrived";
    case StopReason::kSingularity:
      return "singularity";
    case StopReason::kCollision:
      return "collision";
    case StopReason::kSensorFault:
      return "sensor_fault";
    case StopReason::kCount:
      break;
  }
  return "unknown";
}

std::string FormatStop(const StopDetail& s) {
  std::string what;
  switch (s.reason) {
    case StopReason::kNone:
      return "none";
    case StopReason::kRequested:
      what = "stop requested";
      break;
    case StopReason::kFollowingError:
      what = absl::StrFormat(
          "following error: %s is %.3f deg from its setpoint (limit %.3f "
          "deg); the robot does not follow the corrections",
          Axis(s.index), s.value * kRadToDeg, s.limit * kRadToDeg);
      break;
    case StopReason::kMissedCycles:
      what = absl::StrFormat(
          "RSI missed %.0f cycles in a row during the motion (limit %.0f)",
          s.value, s.limit);
      break;
    case StopReason::kRsiRestart:
      what = "RSI restarted during the motion";
      break;
    case StopReason::kLinkLost:
      what = absl::StrFormat("RSI link lost: no telegram for %.1f ms",
                             s.value * 1e3);
      break;
    case StopReason::kUntrustedTelegram:
      what = s.index < 0
                 ? std::string("a telegram carried no AIPos (actual axes)")
                 : absl::StrFormat(
                       "a telegram's %s %.3f deg is not a finite value within "
                       "its range",
                       Axis(s.index), s.value * kRadToDeg);
      break;
    case StopReason::kWrenchStale:
      what = std::isfinite(s.value)
                 ? absl::StrFormat(
                       "the F/T wrench is %.1f ms old (limit %.1f ms): the "
                       "sensor stream stalled",
                       s.value * 1e3, s.limit * 1e3)
                 : std::string("no F/T wrench: is sensor streaming?");
      break;
    case StopReason::kTrackingStale:
      what = std::isfinite(s.value)
                 ? absl::StrFormat(
                       "no valid ee_body pose for %.1f ms (limit %.1f ms): "
                       "the tracker lost the body",
                       s.value * 1e3, s.limit * 1e3)
                 : std::string("no ee_body pose: is tracking streaming?");
      break;
    case StopReason::kForceLimit:
      what = absl::StrFormat("contact |F| %.1f N above the abort limit %.1f N",
                             s.value, s.limit);
      break;
    case StopReason::kTorqueLimit:
      what =
          absl::StrFormat("contact |T| %.2f N·m above the abort limit %.2f N·m",
                          s.value, s.limit);
      break;
    case StopReason::kJointLimit:
      what = absl::StrFormat("setpoint %s %.3f deg beyond its limit %.3f deg",
                             Axis(s.index), s.value * kRadToDeg,
                             s.limit * kRadToDeg);
      break;
    case StopReason::kSpeedLimit:
      what = absl::StrFormat(
          "setpoint %s moves at %.2f deg/s, above its max %.2f deg/s",
          Axis(s.index), s.value * kRadToDeg, s.limit * kRadToDeg);
      break;
    case StopReason::kWorkspaceLimit:
      what = s.index >= 0 && s.index < 3
                 ? absl::StrFormat(
                       "tool %c %.4f m outside the workspace (limit %.4f m)",
                       "xyz"[s.index], s.value, s.limit)
                 : absl::StrFormat(
                       "the tracker sees the tool %.2f mm from where the "
                       "robot puts it (limit %.2f mm): check the hand-eye "
                       "calibration and the rigid body",
                       s.value * 1e3, s.limit * 1e3);
      break;
    case StopReason::kStrokeExceeded:
      what = absl::StrFormat(
          "inserted %.2f mm, beyond the max stroke %.2f mm: no seat found",
          s.value * 1e3, s.limit * 1e3);
      break;
    case StopReason::kTimeExceeded:
      what = absl::StrFormat("ran %.2f s, longer than the timeout %.2f s",
                             s.value, s.limit);
      break;
    case StopReason::kNoProgress:
      what = absl::StrFormat(
          "stuck at depth %.2f mm, short of the seat at %.2f mm, on the "
          "pins: jammed",
          s.value * 1e3, s.limit * 1e3);
      break;
    case StopReason::kBeyondCapture:
      what = absl::StrFormat(
          "blocked at depth %.2f mm, short of the seat at %.2f mm, before "
          "the holes took the pins' lead-ins: a pin stands outside its "
          "lead-in (beyond capture)",
          s.value * 1e3, s.limit * 1e3);
      break;
    case StopReason::kToolMismatch:
      what = absl::StrFormat(
          "tool mismatch: FK(AIPos)·X_flange_tool is %.3f mm / %.4f deg from "
          "RIst",
          s.value * 1e3, s.limit * kRadToDeg);
      break;
    case StopReason::kNoContact:
      what = absl::StrFormat(
          "no contact: reached %.2f mm past the target without touching",
          s.value * 1e3);
      break;
    case StopReason::kNotArrived:
      what = absl::StrFormat(
          "the robot did not arrive: %s is still %.4f deg from the target "
          "(tolerance %.4f deg)",
          Axis(s.index), s.value * kRadToDeg, s.limit * kRadToDeg);
      break;
    case StopReason::kSingularity:
      what = absl::StrFormat(
          "near a singularity (smallest Jacobian singular value %.3g, limit "
          "%.3g)",
          s.value, s.limit);
      break;
    case StopReason::kCollision:
      what = absl::StrFormat(
          "the F/T reading changed by %.0f N since the motion started, more "
          "than the %.0f N the payload turning with the sensor explains: a "
          "collision? Check the cell before moving again",
          s.value, s.limit);
      break;
    case StopReason::kSensorFault:
      what = absl::StrFormat(
          "the F/T sensor reports status 0x%08x (0x00010000: saturated): "
          "overload or a sensor fault; check the cell and the sensor",
          static_cast<uint32_t>(s.value));
      break;
    case StopReason::kCount:
      what = "unknown";
      break;
  }
  return absl::StrCat(StopReasonName(s.reason), ": ", what, " (IPOC ", s.ipoc,
                      ")");
}

const char* MotionKindName(MotionKind kind) {
  switch (kind) {
    case MotionKind::kNone:
      return "none";
    case MotionKind::kJoints:
      return "joints";
    case MotionKind::kLinear:
      return "linear";
    case MotionKind::kTrajectory:
      return "trajectory";
    case MotionKind::kApproach:
      return "approach";
    case MotionKind::kInsert:
      return "insert";
  }
  return "unknown";
}

const char* MotionPhaseName(MotionPhase phase) {
  switch (phase) {
    case MotionPhase::kNone:
      return "none";
    case MotionPhase::kMoving:
      return "moving";
    case MotionPhase::kSettling:
      return "settling";
    case MotionPhase::kBraking:
      return "braking";
    case MotionPhase::kGuided:
      return "guided";
    case MotionPhase::kSlow:
      return "slow";
    case MotionPhase::kContact:
      return "contact";
    case MotionPhase::kInserting:
      return "inserting";
    case MotionPhase::kSeating:
      return "seating";
    case MotionPhase::kSeated:
      return "seated";
    case MotionPhase::kBackingOff:
      return "backing_off";
  }
  return "unknown";
}

const char* MoveResultName(MoveResult result) {
  switch (result) {
    case MoveResult::kRunning:
      return "running";
    case MoveResult::kDone:
      return "done";
    case MoveResult::kFailed:
      return "failed";
  }
  return "unknown";
}

const char* ControlModeName(ControlMode mode) {
  switch (mode) {
    case ControlMode::kNoSession:
      return "no RSI session";
    case ControlMode::kIdle:
      return "idle";
    case ControlMode::kMoving:
      return "moving";
    case ControlMode::kStopping:
      return "stopping";
    case ControlMode::kFault:
      return "fault";
  }
  return "?";
}

const char* StartRefusalName(StartRefusal refusal) {
  switch (refusal) {
    case StartRefusal::kNone:
      return "none";
    case StartRefusal::kNoSession:
      return "no_session";
    case StartRefusal::kMoveRunning:
      return "move_running";
    case StartRefusal::kNoLaw:
      return "no_law";
    case StartRefusal::kSetpointMoved:
      return "setpoint_moved";
    case StartRefusal::kToolMismatch:
      return "tool_mismatch";
  }
  return "unknown";
}

PoseValue ToPoseValue(const Eigen::Isometry3d& X) {
  PoseValue out;
  out.p_m = ToVec3(X.translation());
  const Eigen::Quaterniond q(X.rotation());
  out.q_wxyz = {q.w(), q.x(), q.y(), q.z()};
  return out;
}

Eigen::Isometry3d ToIsometry(const PoseValue& pose) {
  Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
  X.linear() = Eigen::Quaterniond(pose.q_wxyz[0], pose.q_wxyz[1],
                                  pose.q_wxyz[2], pose.q_wxyz[3])
                   .normalized()
                   .toRotationMatrix();
  X.translation() = ToVector3d(pose.p_m);
  return X;
}

}  // namespace visforce::motion
