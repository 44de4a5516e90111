#include "libs/motion/rsi_control.h"

#include <algorithm>
#include <cmath>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"

namespace visforce::motion {
namespace {

using geometry::kNumJoints;
constexpr double kRadToDeg = 180.0 / kinematics::kPi;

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

// The first axis that is not finite or outside its range by more than
// `slack`, or -1.
int BadAxis(const Joints& q, const kinematics::Kr210Parameters& p,
            double slack) {
  for (int i = 0; i < kNumJoints; ++i) {
    const auto& l = p.limits[i];
    if (!std::isfinite(q[i]) || q[i] < l.lower_rad - slack ||
        q[i] > l.upper_rad + slack) {
      return i;
    }
  }
  return -1;
}

absl::Status BadAxisError(const Joints& q, const kinematics::Kr210Parameters& p,
                          int i, uint64_t ipoc, const char* element) {
  if (!std::isfinite(q[i])) {
    return absl::InvalidArgumentError(absl::StrCat("telegram IPOC ", ipoc, " ",
                                                   element, " A", i + 1,
                                                   " is not a finite number"));
  }
  const auto& l = p.limits[i];
  return absl::InvalidArgumentError(absl::StrFormat(
      "telegram IPOC %d %s A%d: %.3f deg is outside its range [%.3f, %.3f] "
      "deg",
      ipoc, element, i + 1, q[i] * kRadToDeg, l.lower_rad * kRadToDeg,
      l.upper_rad * kRadToDeg));
}

}  // namespace

std::string JointsToString(const Joints& q) {
  std::vector<std::string> parts;
  for (int i = 0; i < kNumJoints; ++i) {
    parts.push_back(absl::StrFormat("A%d %.3f", i + 1, q[i] * kRadToDeg));
  }
  return absl::StrCat(absl::StrJoin(parts, ", "), " deg");
}

absl::StatusOr<std::unique_ptr<RsiControl>> RsiControl::Create(
    const RsiControlOptions& options) {
  const auto positive = [](double v) { return std::isfinite(v) && v > 0; };
  if (!positive(options.cycle_s)) {
    return absl::InvalidArgumentError(
        absl::StrCat("cycle_s: ", options.cycle_s, " must be > 0"));
  }
  if (!positive(options.max_following_error_rad)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "max_following_error_rad: ", options.max_following_error_rad,
        " must be > 0"));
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
  if (!(options.collision_force_n >= 0) ||
      !(options.max_guard_wrench_age_s > 0)) {
    return absl::InvalidArgumentError(
        "collision_force_n must be >= 0 (0 = off) and "
        "max_guard_wrench_age_s > 0");
  }
  if (options.record_capacity < 1) {
    return absl::InvalidArgumentError("record_capacity must be >= 1");
  }
  if (absl::Status s = ValidateCellModel(options.cell); !s.ok()) return s;
  absl::StatusOr<kinematics::Kr210Kinematics> kin =
      kinematics::Kr210Kinematics::Create(options.cell.kinematics);
  if (!kin.ok()) return kin.status();
  absl::StatusOr<trajectory::JointLimits> full = trajectory::Kr210Limits(
      options.cell.kinematics, 1.0, options.cell.acceleration_per_speed);
  if (!full.ok()) return full.status();
  return std::unique_ptr<RsiControl>(
      new RsiControl(options, *std::move(kin), *std::move(full)));
}

RsiControl::RsiControl(const RsiControlOptions& options,
                       kinematics::Kr210Kinematics kin,
                       trajectory::JointLimits full_limits)
    : options_(options),
      kin_(std::move(kin)),
      full_limits_(std::move(full_limits)),
      records_(options.record_capacity) {
  snapshot_.cycle_s = options.cycle_s;
  snapshot_.max_following_error_rad = options.max_following_error_rad;
}

void RsiControl::StartSession(const drivers::rsi::RobotState& telegram,
                              const Joints& measured) {
  ++snapshot_.sessions;
  snapshot_.session_start = telegram.setpoint_axes.value_or(measured);
  snapshot_.commanded = snapshot_.session_start;
  previous_commanded_ = snapshot_.commanded;
  snapshot_.correction = {};
  if (snapshot_.mode != ControlMode::kFault) {
    snapshot_.mode = ControlMode::kIdle;
  }
}

void RsiControl::EndMove(MoveResult result, const StopDetail& stop) {
  if (!snapshot_.has_move || snapshot_.move.result != MoveResult::kRunning) {
    return;
  }
  MoveSnapshot& m = snapshot_.move;
  m.result = result;
  m.stop = stop;
  m.end_ipoc = stop.ipoc != 0 ? stop.ipoc : snapshot_.ipoc;
  if (result != MoveResult::kDone) {
    if (stop.reason != StopReason::kRequested) snapshot_.last_fault = stop;
    const int r = static_cast<int>(stop.reason);
    if (r >= 0 && r < kStopReasonCount) ++snapshot_.stop_counts[r];
  }
  history_[history_next_] = m;
  history_next_ = (history_next_ + 1) % kHistory;
  history_size_ = std::min(history_size_ + 1, kHistory);
}

std::optional<MoveSnapshot> RsiControl::FindMove(uint64_t id) const {
  if (snapshot_.has_move && snapshot_.move.id == id) return snapshot_.move;
  for (int i = 0; i < history_size_; ++i) {
    if (history_[i].id == id) return history_[i];
  }
  return std::nullopt;
}

void RsiControl::Fail(const StopDetail& stop) {
  if (snapshot_.has_move)
    snapshot_.move.phase =
        law_ != nullptr ? law_->phase() : snapshot_.move.phase;
  EndMove(MoveResult::kFailed, stop);
  snapshot_.mode = ControlMode::kFault;
  // The setpoint stays where it is: the robot holds.
  previous_commanded_ = snapshot_.commanded;
}

absl::StatusOr<drivers::rsi::SensorReply> RsiControl::OnTelegram(
    const drivers::rsi::RobotState& telegram, const CycleInputs& inputs) {
  const uint64_t ipoc = telegram.ipoc;
  const bool running = snapshot_.mode == ControlMode::kMoving ||
                       snapshot_.mode == ControlMode::kStopping;
  absl::Status bad;
  StopDetail untrusted{StopReason::kUntrustedTelegram, 0, 0, -1, ipoc};
  if (!telegram.actual_axes.has_value()) {
    bad = absl::FailedPreconditionError(absl::StrCat(
        "telegram IPOC ", ipoc,
        " carries no AIPos (actual axes); add AIPos to the SEND section of "
        "the controller's RSI_Ethernet.xml"));
  } else if (const int axis =
                 BadAxis(*telegram.actual_axes, options_.cell.kinematics,
                         options_.axis_range_slack_rad);
             axis >= 0) {
    bad = BadAxisError(*telegram.actual_axes, options_.cell.kinematics, axis,
                       ipoc, "AIPos");
    untrusted.index = axis;
    untrusted.value = (*telegram.actual_axes)[axis];
  } else if (telegram.setpoint_axes.has_value()) {
    if (const int axis =
            BadAxis(*telegram.setpoint_axes, options_.cell.kinematics,
                    options_.axis_range_slack_rad);
        axis >= 0) {
      bad = BadAxisError(*telegram.setpoint_axes, options_.cell.kinematics,
                         axis, ipoc, "ASPos");
      untrusted.index = axis;
      untrusted.value = (*telegram.setpoint_axes)[axis];
    }
  }
  if (!bad.ok()) {
    ++snapshot_.untrusted_telegrams;
    if (running) Fail(untrusted);
    return bad;
  }
  const Joints& measured = *telegram.actual_axes;
  ++snapshot_.telegrams;

  const double cycle_ms = options_.cycle_s * 1e3;
  const bool first = snapshot_.mode == ControlMode::kNoSession;
  // The controller's late-packet count (<Delay>) restarts with RSI.
  const bool delay_reset = telegram.late_telegrams.has_value() &&
                           last_late_telegrams_.has_value() &&
                           *telegram.late_telegrams < *last_late_telegrams_;
  // Cycles since the last telegram; cycles - 1 went unanswered.
  const double cycles =
      first || ipoc < snapshot_.ipoc
          ? 0
          : std::round(static_cast<double>(ipoc - snapshot_.ipoc) / cycle_ms);
  if (!first && ipoc == snapshot_.ipoc) {
    // A repeated telegram: answer it the same, step nothing.
  } else if (first || ipoc < snapshot_.ipoc || delay_reset ||
             cycles - 1 >= options_.controller_max_late_packets) {
    if (running) {
      Fail(StopDetail{StopReason::kRsiRestart, static_cast<double>(ipoc),
                      static_cast<double>(snapshot_.ipoc), -1, ipoc});
    }
    StartSession(telegram, measured);
  } else {
    const auto [error, axis] = MaxDifference(measured, snapshot_.commanded);
    if (running && cycles > 1 + options_.max_missed_cycles) {
      Fail(StopDetail{StopReason::kMissedCycles, cycles - 1,
                      static_cast<double>(options_.max_missed_cycles), -1,
                      ipoc});
    } else if (running && error > options_.max_following_error_rad) {
      Fail(StopDetail{StopReason::kFollowingError, error,
                      options_.max_following_error_rad, axis, ipoc});
    } else {
      Step(telegram, inputs, static_cast<int>(cycles));
    }
  }
  snapshot_.ipoc = ipoc;
  snapshot_.has_telegram = true;
  snapshot_.measured = measured;
  snapshot_.setpoint = telegram.setpoint_axes.value_or(snapshot_.commanded);
  last_late_telegrams_ = telegram.late_telegrams;
  UpdatePoses(telegram);

  drivers::rsi::SensorReply reply;
  Joints ak{};
  for (int i = 0; i < kNumJoints; ++i) {
    ak[i] = snapshot_.commanded[i] - snapshot_.session_start[i];
  }
  snapshot_.correction = ak;
  reply.axis_correction = ak;
  return reply;
}

void RsiControl::UpdatePoses(const drivers::rsi::RobotState& telegram) {
  const Joints& q = *telegram.actual_axes;
  if (absl::StatusOr<Eigen::Isometry3d> fk =
          kin_.Forward(q, options_.cell.X_flange_tool);
      fk.ok()) {
    snapshot_.X_base_tool_fk = ToPoseValue(*fk);
  }
  snapshot_.has_rist = telegram.actual_pose.has_value();
  if (snapshot_.has_rist) {
    snapshot_.tool = CheckTool(kin_, options_.cell, q, *telegram.actual_pose);
    snapshot_.X_base_tool_rist = snapshot_.tool.X_base_tool_rist;
  } else {
    snapshot_.tool = ToolCheck{};
  }
}

bool RsiControl::CheckSetpoint(const Joints& setpoint, uint64_t ipoc) {
  const auto& p = options_.cell.kinematics;
  for (int i = 0; i < kNumJoints; ++i) {
    const auto& l = p.limits[i];
    if (!std::isfinite(setpoint[i]) || setpoint[i] < l.lower_rad ||
        setpoint[i] > l.upper_rad) {
      Fail(StopDetail{StopReason::kJointLimit, setpoint[i],
                      setpoint[i] < l.lower_rad ? l.lower_rad : l.upper_rad, i,
                      ipoc});
      return false;
    }
    // One cycle's step against the axis's max speed (1% for rounding).
    const double speed =
        std::abs(setpoint[i] - snapshot_.commanded[i]) / options_.cycle_s;
    if (speed > 1.01 * l.max_speed_rad_s) {
      Fail(StopDetail{StopReason::kSpeedLimit, speed, l.max_speed_rad_s, i,
                      ipoc});
      return false;
    }
  }
  if (law_ != nullptr && law_->cartesian()) {
    const absl::StatusOr<Eigen::Isometry3d> fk =
        kin_.Forward(setpoint, options_.cell.X_flange_tool);
    if (fk.ok()) {
      const Eigen::Vector3d p_base = fk->translation();
      for (int i = 0; i < 3; ++i) {
        if (p_base[i] < options_.cell.workspace_min_base[i] ||
            p_base[i] > options_.cell.workspace_max_base[i]) {
          Fail(StopDetail{StopReason::kWorkspaceLimit, p_base[i],
                          p_base[i] < options_.cell.workspace_min_base[i]
                              ? options_.cell.workspace_min_base[i]
                              : options_.cell.workspace_max_base[i],
                          i, ipoc});
          return false;
        }
      }
    }
  }
  return true;
}

bool RsiControl::CheckCollision(const CycleInputs& inputs,
                                const Joints& measured, uint64_t ipoc) {
  if (options_.collision_force_n <= 0 || !inputs.wrench.has_value() ||
      !(inputs.wrench->age_s <= options_.max_guard_wrench_age_s)) {
    return true;
  }
  const WrenchInput& w = *inputs.wrench;
  // Each condition must hold on kGuardCycles consecutive cycles: a crash
  // persists, a single odd sample (the twin's physics yields 1 ms spikes
  // of over 2 kN) does not stop the robot.
  guard_.faulted = w.status_word != 0 ? guard_.faulted + 1 : 0;
  if (guard_.faulted >= kGuardCycles) {
    Fail(StopDetail{StopReason::kSensorFault,
                    static_cast<double>(w.status_word), 0, -1, ipoc});
    return false;
  }
  if (w.status_word != 0) return true;
  const absl::StatusOr<Eigen::Isometry3d> X_base_flange = kin_.Forward(measured);
  if (!X_base_flange.ok()) return true;
  const Eigen::Matrix3d R =
      X_base_flange->linear() * options_.cell.X_flange_sensor.linear();
  if (!guard_.armed) {
    guard_.armed = true;
    guard_.F0 = w.F_sensor.force;
    guard_.R0 = R;
    return true;
  }
  const double turned = Eigen::AngleAxisd(guard_.R0.transpose() * R).angle();
  const double allowed = options_.collision_force_n +
                         2 * guard_.F0.norm() * std::sin(turned / 2);
  const double change = (w.F_sensor.force - guard_.F0).norm();
  guard_.over = change > allowed ? guard_.over + 1 : 0;
  if (guard_.over >= kGuardCycles) {
    Fail(StopDetail{StopReason::kCollision, change, allowed, -1, ipoc});
    return false;
  }
  return true;
}

void RsiControl::Step(const drivers::rsi::RobotState& telegram,
                      const CycleInputs& inputs, int cycles) {
  const uint64_t ipoc = telegram.ipoc;
  const Joints before = snapshot_.commanded;
  if (snapshot_.mode == ControlMode::kMoving) {
    MoveSnapshot& move = snapshot_.move;
    if (move.start_ipoc == 0) move.start_ipoc = ipoc;
    ++move.cycles;
    if (!CheckCollision(inputs, *telegram.actual_axes, ipoc)) return;
    CycleState state;
    state.ipoc = ipoc;
    state.cycle_s = options_.cycle_s;
    state.cycles = std::max(cycles, 1);
    state.law_cycles = move.cycles;
    state.telegram = &telegram;
    state.measured = *telegram.actual_axes;
    state.commanded = snapshot_.commanded;
    state.inputs = &inputs;
    state.cell = &options_.cell;
    state.kinematics = &kin_;
    const LawStep step = law_->Step(state);
    move.phase = law_->phase();
    if (step.has_wrench) {
      snapshot_.has_wrench = true;
      snapshot_.F_tool = step.F_tool;
      snapshot_.T_tool = step.T_tool;
      snapshot_.wrench_age_s = step.wrench_age_s;
    }
    if (step.has_guidance) {
      snapshot_.has_guidance = true;
      snapshot_.guidance_age_s = step.guidance_age_s;
    }
    if (step.has_record) {
      MotionRecord record = step.record;
      record.move_id = move.id;
      record.ipoc = ipoc;
      record.controller_late_telegrams = telegram.late_telegrams.value_or(-1);
      if (records_.Push(record)) {
        ++snapshot_.records_pushed;
      } else {
        ++snapshot_.records_dropped;
      }
    }
    if (step.result == MoveResult::kFailed) {
      // The law's last setpoint still applies if it is sound (a law that
      // fails holds where it is).
      if (CheckSetpoint(step.setpoint, ipoc)) {
        snapshot_.commanded = step.setpoint;
        Fail(step.stop);
      }
    } else if (CheckSetpoint(step.setpoint, ipoc)) {
      snapshot_.commanded = step.setpoint;
      if (step.result == MoveResult::kDone) {
        move.target = step.setpoint;
        EndMove(MoveResult::kDone,
                StopDetail{StopReason::kNone, 0, 0, -1, ipoc});
        snapshot_.mode = ControlMode::kIdle;
      }
    }
  } else if (snapshot_.mode == ControlMode::kStopping) {
    MoveSnapshot& move = snapshot_.move;
    ++move.cycles;
    Brake& b = brake_;
    b.time_s = std::min(b.time_s + options_.cycle_s, b.duration_s);
    for (int i = 0; i < kNumJoints; ++i) {
      // v (t - t^2 / 2T): velocity falls linearly from v to 0 over T.
      snapshot_.commanded[i] =
          b.from[i] +
          b.velocity[i] * (b.time_s - b.time_s * b.time_s / (2 * b.duration_s));
    }
    if (b.time_s >= b.duration_s) {
      move.target = snapshot_.commanded;
      EndMove(MoveResult::kFailed, StopDetail{b.reason, 0, 0, -1, ipoc});
      snapshot_.mode = ControlMode::kIdle;
    }
  }
  previous_commanded_ = before;
}

uint64_t RsiControl::Start(std::unique_ptr<MotionLaw> law,
                           std::unique_ptr<MotionLaw>* retired) {
  CommandSnapshot& c = snapshot_.last_command;
  c = CommandSnapshot{};
  c.ipoc = snapshot_.ipoc;
  const auto refuse = [&](StartRefusal why) -> uint64_t {
    c.refusal = why;
    if (retired != nullptr) *retired = std::move(law);
    return 0;
  };
  if (law == nullptr) return refuse(StartRefusal::kNoLaw);
  if (snapshot_.mode == ControlMode::kNoSession) {
    return refuse(StartRefusal::kNoSession);
  }
  if (snapshot_.mode == ControlMode::kMoving ||
      snapshot_.mode == ControlMode::kStopping) {
    return refuse(StartRefusal::kMoveRunning);
  }
  if (MaxDifference(law->start_joints(), snapshot_.commanded).first >
      MotionLaw::kStartToleranceRad) {
    return refuse(StartRefusal::kSetpointMoved);
  }
  if (law->cartesian() && !snapshot_.tool.ok) {
    return refuse(StartRefusal::kToolMismatch);
  }
  guard_ = Guard{};
  MoveSnapshot move;
  move.id = next_move_id_++;
  move.kind = law->kind();
  move.phase = law->phase();
  move.planned_duration_s = law->planned_duration_s();
  move.target = law->target();
  if (retired != nullptr) *retired = std::move(law_);
  law_ = std::move(law);
  snapshot_.move = move;
  snapshot_.has_move = true;
  snapshot_.mode = ControlMode::kMoving;
  previous_commanded_ = snapshot_.commanded;
  c.id = move.id;
  c.accepted = true;
  return move.id;
}

void RsiControl::Stop(StopReason reason) {
  if (snapshot_.mode != ControlMode::kMoving) return;  // idle, or braking
  Joints velocity{};
  double duration = 0;
  for (int i = 0; i < kNumJoints; ++i) {
    velocity[i] =
        (snapshot_.commanded[i] - previous_commanded_[i]) / options_.cycle_s;
    duration = std::max(duration, std::abs(velocity[i]) /
                                      full_limits_.max_acceleration_rad_s2[i]);
  }
  snapshot_.move.phase = MotionPhase::kBraking;
  if (duration == 0) {
    EndMove(MoveResult::kFailed, StopDetail{reason, 0, 0, -1, snapshot_.ipoc});
    snapshot_.mode = ControlMode::kIdle;
    return;
  }
  brake_ = Brake{snapshot_.commanded, velocity, duration, 0, reason};
  snapshot_.mode = ControlMode::kStopping;
}

void RsiControl::LinkLost(double silent_s) {
  if (snapshot_.mode == ControlMode::kMoving ||
      snapshot_.mode == ControlMode::kStopping) {
    Fail(StopDetail{StopReason::kLinkLost, silent_s, 0, -1, snapshot_.ipoc});
  }
}

}  // namespace visforce::motion
