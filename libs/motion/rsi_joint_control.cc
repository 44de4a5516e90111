#include "libs/motion/rsi_joint_control.h"

#include <algorithm>
#include <cmath>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"

namespace visforce::motion {
namespace {

using geometry::Joints;
using geometry::kNumJoints;
constexpr double kRadToDeg = 180.0 / kinematics::kPi;

Eigen::VectorXd ToVector(const Joints& q) {
  return Eigen::Map<const Eigen::VectorXd>(q.data(), kNumJoints);
}

Joints FromVector(const Eigen::VectorXd& v) {
  Joints q{};
  for (int i = 0; i < kNumJoints; ++i) q[i] = v[i];
  return q;
}

// Largest |a - b| over the axes, and which axis.
std::pair<double, int> MaxDifference(const Joints& a, const Joints& b) {
  double worst = 0;
  int axis = 0;
  for (int i = 0; i < kNumJoints; ++i) {
    const double d = std::abs(a[i] - b[i]);
    if (d > worst) {
      worst = d;
      axis = i;
    }
  }
  return {worst, axis};
}

absl::Status CheckAxes(const Joints& q, const kinematics::Kr210Parameters& p,
                       double slack, absl::string_view what) {
  for (int i = 0; i < kNumJoints; ++i) {
    const auto& l = p.limits[i];
    if (!std::isfinite(q[i])) {
      return absl::InvalidArgumentError(
          absl::StrCat(what, " A", i + 1, " is not a finite number"));
    }
    if (q[i] < l.lower_rad - slack || q[i] > l.upper_rad + slack) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "%s A%d: %.3f deg is outside its range [%.3f, %.3f] deg", what,
          i + 1, q[i] * kRadToDeg, l.lower_rad * kRadToDeg,
          l.upper_rad * kRadToDeg));
    }
  }
  return absl::OkStatus();
}

}  // namespace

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

std::string JointsToString(const Joints& q) {
  std::vector<std::string> parts;
  for (int i = 0; i < kNumJoints; ++i) {
    parts.push_back(absl::StrFormat("A%d %.3f", i + 1, q[i] * kRadToDeg));
  }
  return absl::StrCat(absl::StrJoin(parts, ", "), " deg");
}

absl::StatusOr<RsiJointControl> RsiJointControl::Create(
    const RsiJointControlOptions& options) {
  const auto positive = [](double v) { return std::isfinite(v) && v > 0; };
  if (!positive(options.cycle_s)) {
    return absl::InvalidArgumentError(
        absl::StrCat("cycle_s: ", options.cycle_s, " must be > 0"));
  }
  for (const auto& [value, name] :
       {std::pair{options.arrival_tolerance_rad, "arrival_tolerance_rad"},
        std::pair{options.settle_timeout_s, "settle_timeout_s"},
        std::pair{options.max_following_error_rad,
                  "max_following_error_rad"}}) {
    if (!positive(value)) {
      return absl::InvalidArgumentError(
          absl::StrCat(name, ": ", value, " must be > 0"));
    }
  }
  if (options.controller_max_late_packets < 1) {
    return absl::InvalidArgumentError(absl::StrCat(
        "controller_max_late_packets: ", options.controller_max_late_packets,
        " must be >= 1 (the controller's own limit)"));
  }
  if (options.max_missed_cycles < 0) {
    return absl::InvalidArgumentError("max_missed_cycles must be >= 0");
  }
  if (!(options.axis_range_slack_rad >= 0)) {
    return absl::InvalidArgumentError("axis_range_slack_rad must be >= 0");
  }
  absl::StatusOr<trajectory::JointLimits> full = trajectory::Kr210Limits(
      options.kinematics, 1.0, options.acceleration_per_speed);
  if (!full.ok()) return full.status();
  return RsiJointControl(options, *std::move(full));
}

RsiJointControl::RsiJointControl(const RsiJointControlOptions& options,
                                 trajectory::JointLimits full_limits)
    : options_(options), full_limits_(std::move(full_limits)) {}

void RsiJointControl::StartSession(const drivers::rsi::RobotState& telegram,
                                   const Joints& measured) {
  ++status_.sessions;
  status_.session_start = telegram.setpoint_axes.value_or(measured);
  status_.commanded = status_.session_start;
  status_.correction = {};
  if (status_.mode != ControlMode::kFault) status_.mode = ControlMode::kIdle;
}

void RsiJointControl::EndMove(MoveResult result, std::string message,
                              uint64_t ipoc) {
  if (!status_.move.has_value() ||
      status_.move->result != MoveResult::kRunning) {
    return;
  }
  status_.move->result = result;
  status_.move->message = std::move(message);
  status_.move->end_ipoc = ipoc;
  history_.push_back(*status_.move);
  if (history_.size() > 16) history_.pop_front();
}

std::optional<MoveRecord> RsiJointControl::FindMove(uint64_t id) const {
  if (status_.move.has_value() && status_.move->id == id) return status_.move;
  for (const MoveRecord& m : history_) {
    if (m.id == id) return m;
  }
  return std::nullopt;
}

void RsiJointControl::Fail(const std::string& message, uint64_t ipoc) {
  EndMove(MoveResult::kFailed, message, ipoc);
  trajectory_.reset();
  brake_.reset();
  status_.mode = ControlMode::kFault;
  status_.last_fault = message;
}

absl::StatusOr<drivers::rsi::SensorReply> RsiJointControl::OnTelegram(
    const drivers::rsi::RobotState& telegram) {
  const uint64_t ipoc = telegram.ipoc;
  const bool running = status_.mode == ControlMode::kMoving ||
                       status_.mode == ControlMode::kStopping;
  absl::Status bad;
  if (!telegram.actual_axes.has_value()) {
    bad = absl::FailedPreconditionError(absl::StrCat(
        "telegram IPOC ", ipoc,
        " carries no AIPos (actual axes); add AIPos to the SEND section of "
        "the controller's RSI_Ethernet.xml"));
  } else {
    bad = CheckAxes(*telegram.actual_axes, options_.kinematics,
                    options_.axis_range_slack_rad,
                    absl::StrCat("telegram IPOC ", ipoc, " AIPos"));
    if (bad.ok() && telegram.setpoint_axes.has_value()) {
      bad = CheckAxes(*telegram.setpoint_axes, options_.kinematics,
                      options_.axis_range_slack_rad,
                      absl::StrCat("telegram IPOC ", ipoc, " ASPos"));
    }
  }
  if (!bad.ok()) {
    if (running) Fail(std::string(bad.message()), ipoc);
    return bad;
  }
  const Joints& measured = *telegram.actual_axes;
  ++status_.telegrams;

  const double cycle_ms = options_.cycle_s * 1e3;
  const bool first = status_.mode == ControlMode::kNoSession;
  // The controller's late-packet count (<Delay>) restarts with RSI.
  const bool delay_reset = telegram.late_telegrams.has_value() &&
                           status_.last_telegram.has_value() &&
                           status_.last_telegram->late_telegrams.has_value() &&
                           *telegram.late_telegrams <
                               *status_.last_telegram->late_telegrams;
  // Cycles since the last telegram; cycles - 1 went unanswered.
  const double cycles =
      first || ipoc < status_.ipoc
          ? 0
          : std::round(static_cast<double>(ipoc - status_.ipoc) / cycle_ms);
  if (!first && ipoc == status_.ipoc) {
    // A repeated telegram: answer it the same, step nothing.
  } else if (first || ipoc < status_.ipoc || delay_reset ||
             cycles - 1 >= options_.controller_max_late_packets) {
    if (running) {
      Fail(absl::StrCat("RSI restarted during the move (IPOC ", status_.ipoc,
                        " -> ", ipoc, ")"),
           ipoc);
    }
    StartSession(telegram, measured);
  } else {
    const auto [error, axis] = MaxDifference(measured, status_.commanded);
    if (running && cycles > 1 + options_.max_missed_cycles) {
      Fail(absl::StrCat("RSI missed ", cycles - 1,
                        " cycles in a row during the move (IPOC ",
                        status_.ipoc, " -> ", ipoc, "; limit ",
                        options_.max_missed_cycles, ")"),
           ipoc);
    } else if (running && error > options_.max_following_error_rad) {
      Fail(absl::StrFormat(
               "following error: A%d is %.3f deg from its setpoint at IPOC "
               "%d (limit %.3f deg); the robot does not follow the "
               "corrections",
               axis + 1, error * kRadToDeg, ipoc,
               options_.max_following_error_rad * kRadToDeg),
           ipoc);
    } else {
      Step(measured, ipoc);
    }
  }
  status_.ipoc = ipoc;
  status_.last_telegram = telegram;
  drivers::rsi::SensorReply reply;
  Joints ak{};
  for (int i = 0; i < kNumJoints; ++i) {
    ak[i] = status_.commanded[i] - status_.session_start[i];
  }
  status_.correction = ak;
  reply.axis_correction = ak;
  return reply;
}

void RsiJointControl::Step(const Joints& measured, uint64_t ipoc) {
  const double dt = options_.cycle_s;
  if (status_.mode == ControlMode::kMoving) {
    MoveRecord& move = *status_.move;
    if (move.start_ipoc == 0) move.start_ipoc = ipoc;
    ++move.cycles;
    move_time_s_ += dt;
    if (move_time_s_ < trajectory_->duration_s()) {
      status_.commanded =
          FromVector(trajectory_->Evaluate(move_time_s_).position_rad);
      return;
    }
    status_.commanded = move.target;
    const auto [off, axis] = MaxDifference(measured, move.target);
    if (off <= options_.arrival_tolerance_rad) {
      EndMove(MoveResult::kDone, "", ipoc);
      trajectory_.reset();
      status_.mode = ControlMode::kIdle;
      return;
    }
    settle_time_s_ += dt;
    if (settle_time_s_ > options_.settle_timeout_s) {
      Fail(absl::StrFormat("the robot did not arrive: A%d is still %.4f deg "
                           "from the target %.1f s after the setpoint "
                           "reached it (tolerance %.4f deg)",
                           axis + 1, off * kRadToDeg, options_.settle_timeout_s,
                           options_.arrival_tolerance_rad * kRadToDeg),
           ipoc);
    }
    return;
  }
  if (status_.mode == ControlMode::kStopping) {
    MoveRecord& move = *status_.move;
    ++move.cycles;
    Brake& b = *brake_;
    b.time_s = std::min(b.time_s + dt, b.duration_s);
    for (int i = 0; i < kNumJoints; ++i) {
      // v (t - t^2 / 2T): velocity falls linearly from v to 0 over T.
      status_.commanded[i] =
          b.from[i] + b.velocity[i] *
                          (b.time_s - b.time_s * b.time_s / (2 * b.duration_s));
    }
    if (b.time_s >= b.duration_s) {
      EndMove(MoveResult::kFailed, absl::StrCat("stopped: ", b.reason), ipoc);
      brake_.reset();
      status_.mode = ControlMode::kIdle;
    }
  }
}

absl::StatusOr<uint64_t> RsiJointControl::MoveJoints(const Joints& target,
                                                     double speed_fraction) {
  if (status_.mode == ControlMode::kNoSession) {
    return absl::FailedPreconditionError(
        "no RSI session: no telegram from the controller yet; start the RSI "
        "program on the controller (or the cell twin) first");
  }
  if (status_.mode == ControlMode::kMoving ||
      status_.mode == ControlMode::kStopping) {
    return absl::FailedPreconditionError(absl::StrCat(
        "move ", status_.move->id, " to ", JointsToString(status_.move->target),
        " is still ", ControlModeName(status_.mode),
        "; wait for it to end or call Stop"));
  }
  if (!(speed_fraction > 0 && speed_fraction <= 1)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "speed_fraction: ", speed_fraction, " is outside (0, 1]"));
  }
  if (absl::Status s = CheckAxes(target, options_.kinematics, 0, "target");
      !s.ok()) {
    return s;
  }
  // The move starts from the commanded axes: the robot must be there.
  if (status_.last_telegram.has_value() &&
      status_.last_telegram->actual_axes.has_value()) {
    const auto [off, axis] =
        MaxDifference(*status_.last_telegram->actual_axes, status_.commanded);
    if (off > options_.max_following_error_rad) {
      return absl::FailedPreconditionError(absl::StrFormat(
          "the robot is not where motion holds it: A%d is %.3f deg from the "
          "commanded axes (limit %.3f deg); is the RSI program applying the "
          "corrections? Restarting RSI re-bases on where the robot stands",
          axis + 1, off * kRadToDeg,
          options_.max_following_error_rad * kRadToDeg));
    }
  }
  absl::StatusOr<trajectory::JointLimits> limits = trajectory::Kr210Limits(
      options_.kinematics, speed_fraction, options_.acceleration_per_speed);
  if (!limits.ok()) return limits.status();
  // The commanded axes may sit a hair outside a limit (a session started at
  // the limit); plan without the position box, the target is checked above.
  limits->lower_rad.resize(0);
  limits->upper_rad.resize(0);
  absl::StatusOr<trajectory::JointTrajectory> plan =
      trajectory::JointTrajectory::Plan(
          {ToVector(status_.commanded), ToVector(target)}, *limits);
  if (!plan.ok()) return plan.status();
  trajectory_ = *std::move(plan);
  brake_.reset();
  move_time_s_ = 0;
  settle_time_s_ = 0;
  MoveRecord move;
  move.id = next_move_id_++;
  move.target = target;
  move.planned_duration_s = trajectory_->duration_s();
  status_.move = move;
  status_.mode = ControlMode::kMoving;
  return move.id;
}

void RsiJointControl::Stop(absl::string_view reason) {
  if (status_.mode != ControlMode::kMoving) return;  // idle, or braking
  Joints velocity{};
  if (move_time_s_ < trajectory_->duration_s()) {
    velocity = FromVector(trajectory_->Evaluate(move_time_s_).velocity_rad_s);
  }
  double duration = 0;
  for (int i = 0; i < kNumJoints; ++i) {
    duration = std::max(duration, std::abs(velocity[i]) /
                                      full_limits_.max_acceleration_rad_s2[i]);
  }
  trajectory_.reset();
  const std::string why = reason.empty() ? "Stop requested" : std::string(reason);
  if (duration == 0) {
    EndMove(MoveResult::kFailed, absl::StrCat("stopped: ", why), status_.ipoc);
    status_.mode = ControlMode::kIdle;
    return;
  }
  brake_ = Brake{status_.commanded, velocity, duration, 0, why};
  status_.mode = ControlMode::kStopping;
}

void RsiJointControl::LinkLost(absl::string_view why) {
  if (status_.mode == ControlMode::kMoving ||
      status_.mode == ControlMode::kStopping) {
    Fail(absl::StrCat("RSI link lost: ", why), status_.ipoc);
  }
}

}  // namespace visforce::motion
