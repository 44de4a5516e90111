#include "sim/devices/robot_controller.h"

#include <algorithm>
#include <cmath>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "libs/drivers/rsi/kuka_frame.h"
#include "libs/geometry/kuka.h"
#include "libs/geometry/proto_conversions.h"
#include "sim/devices/seeding.h"

namespace visforce::sim::devices {
namespace {

constexpr double kRadToDeg = 180.0 / kinematics::kPi;

drivers::rsi::CartesianPose ToRsiPose(const Eigen::Isometry3d& X) {
  return drivers::rsi::ToCartesianPose(geometry::KukaFromTransform(X));
}

}  // namespace

const char* StopReasonName(StopReason reason) {
  switch (reason) {
    case StopReason::kNone:
      return "none";
    case StopReason::kStopFlag:
      return "stop flag";
    case StopReason::kTooManyLateReplies:
      return "too many late replies";
    case StopReason::kJointLimit:
      return "joint limit";
    case StopReason::kRequested:
      return "requested";
  }
  return "unknown";
}

absl::StatusOr<RobotController> RobotController::Create(
    const RobotModel& model, uint64_t seed,
    const RobotControllerOptions& options) {
  if (!std::isfinite(model.rsi_cycle_s()) || model.rsi_cycle_s() <= 0) {
    return absl::InvalidArgumentError(absl::StrCat(
        "robot.rsi_cycle_s must be > 0 (0.004 or 0.012 on a KR C4), got ",
        model.rsi_cycle_s()));
  }
  if (!std::isfinite(model.servo_time_constant_s()) ||
      model.servo_time_constant_s() < 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("robot.servo_time_constant_s must be >= 0, got ",
                     model.servo_time_constant_s()));
  }
  if (!std::isfinite(model.joint_stddev_rad()) ||
      model.joint_stddev_rad() < 0) {
    return absl::InvalidArgumentError(absl::StrCat(
        "robot.joint_stddev_rad must be >= 0, got ", model.joint_stddev_rad()));
  }
  if (model.max_late_replies() < 1) {
    return absl::InvalidArgumentError(
        "robot.max_late_replies must be >= 1 (RSI stops after that many late "
        "replies in a row)");
  }
  absl::StatusOr<kinematics::Kr210Kinematics> kin =
      kinematics::Kr210Kinematics::Create(options.kinematics);
  if (!kin.ok()) return kin.status();
  absl::StatusOr<geometry::Joints> initial =
      geometry::FromProto(model.initial_joints(), "robot.initial_joints");
  if (!initial.ok()) return initial.status();
  if (absl::Status s = kin->CheckJointLimits(*initial); !s.ok()) {
    return absl::InvalidArgumentError(
        absl::StrCat("robot.initial_joints: ", s.message()));
  }
  Eigen::Isometry3d X_flange_tool = Eigen::Isometry3d::Identity();
  if (model.has_x_flange_tool()) {
    absl::StatusOr<Eigen::Isometry3d> X = geometry::FromProto(
        model.x_flange_tool(), "robot.X_flange_tool", "flange", "tool");
    if (!X.ok()) return X.status();
    X_flange_tool = *X;
  }
  return RobotController(model, seed, options, *std::move(kin), X_flange_tool,
                         *initial);
}

RobotController::RobotController(const RobotModel& model, uint64_t seed,
                                 const RobotControllerOptions& options,
                                 kinematics::Kr210Kinematics kin,
                                 const Eigen::Isometry3d& X_flange_tool,
                                 const geometry::Joints& initial)
    : options_(options),
      kin_(std::move(kin)),
      X_flange_tool_(X_flange_tool),
      cycle_s_(model.rsi_cycle_s()),
      cycle_ms_(std::max<uint64_t>(
          1, static_cast<uint64_t>(std::llround(model.rsi_cycle_s() * 1e3)))),
      tau_s_(model.servo_time_constant_s()),
      joint_stddev_rad_(model.joint_stddev_rad()),
      max_late_replies_(model.max_late_replies()),
      rng_(MakeDeviceRng(seed, kRobotStream)) {
  status_.ipoc = options.initial_ipoc;
  status_.start = initial;
  status_.commanded = initial;
  status_.actual = initial;
}

Eigen::Isometry3d RobotController::X_base_tool(
    const geometry::Joints& q) const {
  // Joints are finite by construction (initial checked, corrections parsed
  // finite and clamped), so FK cannot fail here.
  absl::StatusOr<Eigen::Isometry3d> X = kin_.Forward(q, X_flange_tool_);
  return X.ok() ? *X : Eigen::Isometry3d::Identity();
}

drivers::rsi::RobotState RobotController::Telegram() {
  drivers::rsi::RobotState t;
  t.type = "KUKA";
  t.actual_pose = ToRsiPose(X_base_tool(status_.actual));
  t.setpoint_pose = ToRsiPose(X_base_tool(status_.commanded));
  std::normal_distribution<double> noise(0.0, 1.0);
  drivers::rsi::AxisVector reported;
  for (int i = 0; i < 6; ++i) {
    reported[i] = status_.actual[i] + joint_stddev_rad_ * noise(rng_);
  }
  t.actual_axes = reported;
  t.setpoint_axes = status_.commanded;
  t.late_telegrams = static_cast<int64_t>(status_.session_late_replies);
  t.ipoc = status_.ipoc;
  return t;
}

void RobotController::ApplyCorrection(const drivers::rsi::AxisVector& ak) {
  const auto& limits = kin_.parameters().limits;
  geometry::Joints target;
  std::string fault;
  for (int i = 0; i < 6; ++i) {
    target[i] = status_.start[i] + ak[i];
    const double lo = limits[i].lower_rad, hi = limits[i].upper_rad;
    if (target[i] < lo || target[i] > hi) {
      absl::StrAppend(
          &fault, fault.empty() ? "" : "; ",
          absl::StrFormat("A%d commanded %.3f deg is outside [%.1f, %.1f] deg "
                          "(start %.3f + AK %.3f deg), clamped",
                          i + 1, target[i] * kRadToDeg, lo * kRadToDeg,
                          hi * kRadToDeg, status_.start[i] * kRadToDeg,
                          ak[i] * kRadToDeg));
      target[i] = std::clamp(target[i], lo, hi);
    }
  }
  status_.correction = ak;
  status_.commanded = target;
  if (!fault.empty()) {
    ++status_.joint_limit_faults;
    status_.last_fault =
        absl::StrCat("IPOC ", status_.ipoc, ": joint limit: ", fault);
    if (options_.stop_on_joint_limit) {
      Stop(StopReason::kJointLimit, status_.last_fault);
    }
  }
}

RsiState RobotController::EndCycle(const drivers::rsi::SensorReply* reply) {
  if (running()) {
    const bool on_time = reply != nullptr && reply->ipoc == status_.ipoc;
    if (reply != nullptr && !on_time) ++status_.wrong_ipoc_replies;
    if (on_time) {
      ++status_.replies;
      status_.consecutive_late_replies = 0;
      if (reply->cartesian_correction.has_value()) {
        ++status_.ignored_cartesian_corrections;
      }
      if (reply->stop) {
        Stop(StopReason::kStopFlag,
             absl::StrCat("IPOC ", status_.ipoc,
                          ": the reply set the stop "
                          "flag",
                          reply->message.empty() ? "" : " (EStr: ",
                          reply->message, reply->message.empty() ? "" : ")"));
      } else if (reply->axis_correction.has_value()) {
        ApplyCorrection(*reply->axis_correction);
      }
    } else {
      ++status_.late_replies;
      ++status_.session_late_replies;
      ++status_.consecutive_late_replies;
      if (status_.consecutive_late_replies >= max_late_replies_) {
        Stop(StopReason::kTooManyLateReplies,
             absl::StrCat("IPOC ", status_.ipoc, ": ",
                          status_.consecutive_late_replies,
                          " consecutive cycles without an on-time reply "
                          "(limit ",
                          max_late_replies_, ")"));
      }
    }
  }
  ServoStep();
  ++status_.cycles;
  status_.ipoc += cycle_ms_;
  status_.time_s = static_cast<double>(status_.cycles) * cycle_s_;
  return status_.state;
}

void RobotController::ServoStep() {
  const auto& limits = kin_.parameters().limits;
  const double alpha = tau_s_ > 0 ? 1.0 - std::exp(-cycle_s_ / tau_s_) : 1.0;
  for (int i = 0; i < 6; ++i) {
    const double max_step = limits[i].max_speed_rad_s * cycle_s_;
    const double step =
        std::clamp((status_.commanded[i] - status_.actual[i]) * alpha,
                   -max_step, max_step);
    status_.actual[i] += step;
  }
}

void RobotController::Stop(StopReason reason, const std::string& message) {
  if (!running()) return;
  status_.state = RsiState::kStopped;
  status_.stop_reason = reason;
  status_.stop_message = message;
  status_.commanded = status_.actual;  // hold where it is
}

void RobotController::RequestStop(const std::string& why) {
  Stop(StopReason::kRequested,
       absl::StrCat("IPOC ", status_.ipoc, ": stop requested: ", why));
}

void RobotController::Restart() {
  if (running()) return;  // a running RSI program cannot be started again
  status_.state = RsiState::kRunning;
  status_.stop_reason = StopReason::kNone;
  status_.stop_message.clear();
  status_.consecutive_late_replies = 0;
  status_.session_late_replies = 0;
  status_.start = status_.actual;
  status_.commanded = status_.actual;
  status_.correction = geometry::Joints{};
}

}  // namespace visforce::sim::devices
