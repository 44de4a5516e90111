#include "libs/motion/moves.h"

#include <algorithm>
#include <cmath>
#include <string>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "libs/geometry/rotation.h"
#include "libs/motion/cartesian.h"
#include "libs/motion/path_law.h"
#include "libs/motion/rsi_control.h"

namespace visforce::motion {
namespace {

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

absl::Status CheckTarget(const Joints& q, const kinematics::Kr210Parameters& p,
                         absl::string_view what) {
  for (int i = 0; i < kNumJoints; ++i) {
    const auto& l = p.limits[i];
    if (!std::isfinite(q[i])) {
      return absl::InvalidArgumentError(
          absl::StrCat(what, " A", i + 1, " is not a finite number"));
    }
    if (q[i] < l.lower_rad || q[i] > l.upper_rad) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "%s A%d: %.3f deg is outside its range [%.3f, %.3f] deg", what, i + 1,
          q[i] * kRadToDeg, l.lower_rad * kRadToDeg, l.upper_rad * kRadToDeg));
    }
  }
  return absl::OkStatus();
}

// Every sample within the joint ranges and every cycle's step within the
// axis speeds; InvalidArgument naming the time and axis.
absl::Status CheckPath(const std::vector<Joints>& path, double cycle_s,
                       const kinematics::Kr210Parameters& p,
                       absl::string_view what) {
  for (size_t k = 0; k < path.size(); ++k) {
    for (int i = 0; i < kNumJoints; ++i) {
      const auto& l = p.limits[i];
      const double q = path[k][i];
      if (!std::isfinite(q) || q < l.lower_rad - trajectory::kLimitSlackRad ||
          q > l.upper_rad + trajectory::kLimitSlackRad) {
        return absl::InvalidArgumentError(absl::StrFormat(
            "%s at t = %.3f s: A%d %.3f deg is outside its range [%.3f, "
            "%.3f] deg",
            what, k * cycle_s, i + 1, q * kRadToDeg, l.lower_rad * kRadToDeg,
            l.upper_rad * kRadToDeg));
      }
      if (k > 0) {
        const double speed = std::abs(q - path[k - 1][i]) / cycle_s;
        if (speed > l.max_speed_rad_s * (1 + 1e-6)) {
          return absl::InvalidArgumentError(absl::StrFormat(
              "%s at t = %.3f s: A%d moves at %.2f deg/s, above its max "
              "speed %.2f deg/s",
              what, k * cycle_s, i + 1, speed * kRadToDeg,
              l.max_speed_rad_s * kRadToDeg));
        }
      }
    }
  }
  return absl::OkStatus();
}

double MaxDifference(const Joints& a, const Joints& b, int* axis) {
  double worst = 0;
  for (int i = 0; i < kNumJoints; ++i) {
    const double d = std::abs(a[i] - b[i]);
    if (d > worst) {
      worst = d;
      if (axis != nullptr) *axis = i;
    }
  }
  return worst;
}

// A normalized trapezoid s(t): 0 -> 1 over duration_s, accelerating for
// ramp_s at both ends.
struct Trapezoid {
  double duration_s = 0;
  double ramp_s = 0;
  double At(double t) const {
    if (duration_s <= 0) return 1.0;
    const double vp = 1.0 / (duration_s - ramp_s);
    const double a = vp / ramp_s;
    if (t <= 0) return 0;
    if (t >= duration_s) return 1.0;
    if (t < ramp_s) return 0.5 * a * t * t;
    if (t <= duration_s - ramp_s)
      return 0.5 * a * ramp_s * ramp_s + vp * (t - ramp_s);
    const double r = duration_s - t;
    return 1.0 - 0.5 * a * r * r;
  }
};

// The shortest trapezoid covering `distance` at peak speed `speed` with
// acceleration speed / kLinearRampS (a triangle when it is short).
Trapezoid ShortestTrapezoid(double distance, double speed) {
  Trapezoid t;
  if (distance <= 0) return t;
  const double a = speed / kLinearRampS;
  if (distance >= speed * kLinearRampS) {
    t.ramp_s = kLinearRampS;
    t.duration_s = distance / speed + kLinearRampS;
  } else {
    t.ramp_s = std::sqrt(distance / a);
    t.duration_s = 2 * t.ramp_s;
  }
  return t;
}

std::string Millimetres(const Eigen::Vector3d& p) {
  return absl::StrFormat("(%.1f, %.1f, %.1f) mm", p.x() * 1e3, p.y() * 1e3,
                         p.z() * 1e3);
}

struct LinearPath {
  std::vector<Joints> joints;  // [0] = the start
  double duration_s = 0;
  // The fastest axis step over its max speed (> 1: too fast), and its axis.
  double speed_ratio = 0;
  int speed_axis = 0;
  // Too short to reach its peak speed: the peak goes with sqrt(speed).
  bool triangle = false;
};

// A cycle's step larger than this is a jump of the IK solution, not motion.
constexpr double kBranchJumpRad = 5.0 * kinematics::kDegToRad;

// The tool line from X_start to X_target sampled every cycle_s, each point
// solved nearest the previous one; InvalidArgument naming the first point
// that is unreachable, beyond a joint range, near a singularity or where
// the solution jumps.
absl::StatusOr<LinearPath> PlanLinearPath(
    const kinematics::Kr210Kinematics& kin, const CellModel& cell,
    const Joints& q_start, const Eigen::Isometry3d& X_start,
    const Eigen::Isometry3d& X_target, double v_mps, double w_rad_s,
    double cycle_s) {
  const Eigen::Vector3d dp = X_target.translation() - X_start.translation();
  const Eigen::Vector3d dr =
      geometry::LogSO3(X_start.linear().transpose() * X_target.linear());
  const Trapezoid by_length = ShortestTrapezoid(dp.norm(), v_mps);
  const Trapezoid by_angle = ShortestTrapezoid(dr.norm(), w_rad_s);
  const Trapezoid profile =
      by_length.duration_s >= by_angle.duration_s ? by_length : by_angle;
  if (profile.duration_s > kMaxPathDurationS) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "the linear move would take %.0f s, longer than %.0f s: raise the "
        "speeds",
        profile.duration_s, kMaxPathDurationS));
  }
  const int n =
      static_cast<int>(std::ceil(profile.duration_s / cycle_s - 1e-9));
  LinearPath out;
  out.duration_s = profile.duration_s;
  out.triangle = profile.ramp_s < kLinearRampS;
  out.joints.reserve(n + 1);
  out.joints.push_back(q_start);
  const kinematics::Kr210Parameters& p = kin.parameters();
  for (int k = 1; k <= n; ++k) {
    const double t = std::min(k * cycle_s, profile.duration_s);
    const double s = profile.At(t);
    Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
    X.translation() = X_start.translation() + s * dp;
    X.linear() = X_start.linear() * geometry::ExpSO3(s * dr);
    const auto where = [&] {
      return absl::StrFormat("at t = %.3f s (%.1f%% along, tool at %s)", t,
                             100 * s, Millimetres(X.translation()));
    };
    Joints q{};
    if (!SolveNear(kin, cell, X, out.joints.back(), &q, /*iterations=*/8)) {
      kinematics::IkOptions ik;
      ik.X_flange_tool = cell.X_flange_tool;
      const absl::Status reach = kin.CheckReachable(X, ik);
      return absl::InvalidArgumentError(absl::StrCat(
          "the linear path is unreachable ", where(), ": ",
          reach.ok() ? "not without changing the arm's configuration"
                     : reach.message()));
    }
    for (int i = 0; i < kNumJoints; ++i) {
      const auto& l = p.limits[i];
      if (q[i] < l.lower_rad - trajectory::kLimitSlackRad ||
          q[i] > l.upper_rad + trajectory::kLimitSlackRad) {
        return absl::InvalidArgumentError(absl::StrFormat(
            "the linear path crosses a joint limit %s: A%d %.3f deg is "
            "outside its range [%.3f, %.3f] deg",
            where(), i + 1, q[i] * kRadToDeg, l.lower_rad * kRadToDeg,
            l.upper_rad * kRadToDeg));
      }
      const double step = std::abs(q[i] - out.joints.back()[i]);
      if (step > kBranchJumpRad) {
        return absl::InvalidArgumentError(absl::StrFormat(
            "the linear path's joint solution jumps %s: A%d by %.1f deg in "
            "one cycle (a change of arm configuration near a singularity)",
            where(), i + 1, step * kRadToDeg));
      }
      const double ratio = step / cycle_s / l.max_speed_rad_s;
      if (ratio > out.speed_ratio) {
        out.speed_ratio = ratio;
        out.speed_axis = i;
      }
    }
    if (const Singularity sing = CheckSingularity(p, cell, q);
        sing != Singularity::kNone) {
      return absl::InvalidArgumentError(absl::StrCat(
          "the linear path comes near a singularity ", where(), ": ",
          SingularityName(sing), ", joints ", JointsToString(q)));
    }
    out.joints.push_back(q);
  }
  return out;
}

}  // namespace

absl::Status CheckReadyForCommand(const CellModel& /*cell*/,
                                  const ControlSnapshot& snapshot) {
  if (snapshot.mode == ControlMode::kNoSession) {
    return absl::FailedPreconditionError(
        "no RSI session: no telegram from the controller yet; start the RSI "
        "program on the controller (or the cell twin) first");
  }
  if (snapshot.mode == ControlMode::kMoving ||
      snapshot.mode == ControlMode::kStopping) {
    return absl::FailedPreconditionError(absl::StrCat(
        MotionKindName(snapshot.move.kind), " move ", snapshot.move.id,
        " is still ", ControlModeName(snapshot.mode),
        "; wait for it to end or call Stop"));
  }
  if (snapshot.has_telegram) {
    int axis = 0;
    const double off =
        MaxDifference(snapshot.measured, snapshot.commanded, &axis);
    if (off > snapshot.max_following_error_rad) {
      return absl::FailedPreconditionError(absl::StrFormat(
          "the robot is not where motion holds it: A%d is %.3f deg from the "
          "commanded axes (limit %.3f deg); is the RSI program applying the "
          "corrections? Restarting RSI re-bases on where the robot stands",
          axis + 1, off * kRadToDeg,
          snapshot.max_following_error_rad * kRadToDeg));
    }
  }
  return absl::OkStatus();
}

absl::StatusOr<CartesianStart> PrepareCartesianStart(
    const CellModel& cell, const ControlSnapshot& snapshot) {
  if (absl::Status s = CheckReadyForCommand(cell, snapshot); !s.ok()) {
    return s;
  }
  if (absl::Status s = CheckToolForCommand(snapshot); !s.ok()) return s;
  absl::StatusOr<kinematics::Kr210Kinematics> kin =
      kinematics::Kr210Kinematics::Create(cell.kinematics);
  if (!kin.ok()) return kin.status();
  absl::StatusOr<Eigen::Isometry3d> X =
      kin->Forward(snapshot.commanded, cell.X_flange_tool);
  if (!X.ok()) return X.status();
  return CartesianStart{*std::move(kin), *X};
}

absl::Status CheckPositive(double v, const char* name) {
  if (std::isfinite(v) && v > 0) return absl::OkStatus();
  return absl::InvalidArgumentError(
      absl::StrCat(name, ": ", v, " must be > 0"));
}

absl::Status CheckPayloadFinite(const force::Payload& payload) {
  if (payload.mass_kg >= 0 && payload.p_sensor_com.allFinite() &&
      payload.bias.force.allFinite() && payload.bias.torque.allFinite()) {
    return absl::OkStatus();
  }
  return absl::InvalidArgumentError(
      "payload: mass must be >= 0 and every value finite");
}

absl::Status CheckToolForCommand(const ControlSnapshot& snapshot) {
  const ToolCheck& t = snapshot.tool;
  if (!t.checked) {
    return absl::FailedPreconditionError(
        "the tool cannot be checked: the controller's telegrams carry no "
        "RIst (add RIst and AIPos to the SEND section of RSI_Ethernet.xml); "
        "Cartesian commands need it");
  }
  if (t.ok) return absl::OkStatus();
  const auto pose = [](const PoseValue& p) {
    const Eigen::Isometry3d X = ToIsometry(p);
    const Eigen::Vector3d rpy = X.linear().eulerAngles(2, 1, 0) * kRadToDeg;
    return absl::StrFormat(
        "(%.2f, %.2f, %.2f) mm, A/B/C (%.2f, %.2f, %.2f) deg", p.p_m[0] * 1e3,
        p.p_m[1] * 1e3, p.p_m[2] * 1e3, rpy[0], rpy[1], rpy[2]);
  };
  return absl::FailedPreconditionError(absl::StrFormat(
      "tool mismatch: motion's FK(AIPos)·X_flange_tool is %s but the "
      "controller reports RIst %s (%.3f mm / %.4f deg apart; tolerance 0.5 "
      "mm / 0.05 deg): motion's X_flange_tool and the controller's $TOOL "
      "disagree; fix one before any Cartesian command",
      pose(t.X_base_tool_fk), pose(t.X_base_tool_rist),
      t.position_error_m * 1e3, t.angle_error_rad * kRadToDeg));
}

absl::StatusOr<std::unique_ptr<MotionLaw>> PrepareMoveJoints(
    const CellModel& cell, const ControlSnapshot& snapshot,
    const Joints& target, double speed_fraction) {
  if (snapshot.mode == ControlMode::kNoSession ||
      snapshot.mode == ControlMode::kMoving ||
      snapshot.mode == ControlMode::kStopping) {
    return CheckReadyForCommand(cell, snapshot);
  }
  if (!(speed_fraction > 0 && speed_fraction <= 1)) {
    return absl::InvalidArgumentError(
        absl::StrCat("speed_fraction: ", speed_fraction, " is outside (0, 1]"));
  }
  if (absl::Status s = CheckTarget(target, cell.kinematics, "target");
      !s.ok()) {
    return s;
  }
  if (absl::Status s = CheckReadyForCommand(cell, snapshot); !s.ok()) {
    return s;
  }
  absl::StatusOr<trajectory::JointLimits> limits = trajectory::Kr210Limits(
      cell.kinematics, speed_fraction, cell.acceleration_per_speed);
  if (!limits.ok()) return limits.status();
  // The commanded axes may sit a hair outside a limit (a session started at
  // the limit); plan without the position box, the target is checked above.
  limits->lower_rad.resize(0);
  limits->upper_rad.resize(0);
  absl::StatusOr<trajectory::JointTrajectory> plan =
      trajectory::JointTrajectory::Plan(
          {ToVector(snapshot.commanded), ToVector(target)}, *limits);
  if (!plan.ok()) return plan.status();
  if (plan->duration_s() > kMaxPathDurationS) {
    return absl::InvalidArgumentError(
        absl::StrFormat("the move would take %.0f s, longer than %.0f s: raise "
                        "speed_fraction",
                        plan->duration_s(), kMaxPathDurationS));
  }
  absl::StatusOr<std::vector<trajectory::JointState>> samples =
      plan->Sample(snapshot.cycle_s);
  if (!samples.ok()) return samples.status();
  std::vector<Joints> path;
  path.reserve(samples->size());
  for (const trajectory::JointState& s : *samples) {
    path.push_back(FromVector(s.position_rad));
  }
  path.front() = snapshot.commanded;
  path.back() = target;
  return std::make_unique<PathLaw>(MotionKind::kJoints, /*cartesian=*/false,
                                   std::move(path), plan->duration_s());
}

absl::StatusOr<std::unique_ptr<MotionLaw>> PrepareMoveLinear(
    const CellModel& cell, const ControlSnapshot& snapshot,
    const Eigen::Isometry3d& X_base_tool_target, double v_max_mps,
    double w_max_rad_s) {
  if (snapshot.mode == ControlMode::kNoSession ||
      snapshot.mode == ControlMode::kMoving ||
      snapshot.mode == ControlMode::kStopping) {
    return CheckReadyForCommand(cell, snapshot);
  }
  if (!(std::isfinite(v_max_mps) && v_max_mps > 0 &&
        v_max_mps <= kMaxLinearSpeedMps)) {
    return absl::InvalidArgumentError(
        absl::StrCat("max_linear_speed_mps: ", v_max_mps, " is outside (0, ",
                     kMaxLinearSpeedMps, "] m/s"));
  }
  if (!(std::isfinite(w_max_rad_s) && w_max_rad_s > 0 &&
        w_max_rad_s <= kMaxAngularSpeedRadS)) {
    return absl::InvalidArgumentError(
        absl::StrCat("max_angular_speed_radps: ", w_max_rad_s,
                     " is outside (0, ", kMaxAngularSpeedRadS, "] rad/s"));
  }
  if (absl::Status s = geometry::CheckRotation(X_base_tool_target.linear(),
                                               "X_base_tool_target");
      !s.ok() || !X_base_tool_target.translation().allFinite()) {
    return absl::InvalidArgumentError(
        s.ok() ? "X_base_tool_target: the translation is not finite"
               : s.message());
  }
  absl::StatusOr<CartesianStart> start = PrepareCartesianStart(cell, snapshot);
  if (!start.ok()) return start.status();
  // The KR210's joint speeds bound the profile: plan, find the fastest axis
  // against its limit, slow everything by that ratio and plan again.
  double v = v_max_mps, w = w_max_rad_s;
  for (int attempt = 0;; ++attempt) {
    absl::StatusOr<LinearPath> path =
        PlanLinearPath(start->kin, cell, snapshot.commanded, start->X_base_tool,
                       X_base_tool_target, v, w, snapshot.cycle_s);
    if (!path.ok()) return path.status();
    if (path->speed_ratio <= 1.0) {
      if (absl::Status s = CheckPath(path->joints, snapshot.cycle_s,
                                     cell.kinematics, "the linear path");
          !s.ok()) {
        return s;
      }
      const double duration = path->duration_s;
      return std::make_unique<PathLaw>(MotionKind::kLinear,
                                       /*cartesian=*/true,
                                       std::move(path->joints), duration);
    }
    if (attempt == 8) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "the linear path cannot be slowed to the KR210's joint speeds "
          "(still %.2f times A%d's limit): it passes too close to a "
          "singularity",
          path->speed_ratio, path->speed_axis + 1));
    }
    const double slower = path->triangle ? path->speed_ratio * path->speed_ratio
                                         : path->speed_ratio;
    v /= slower * 1.01;
    w /= slower * 1.01;
  }
}

absl::StatusOr<std::unique_ptr<MotionLaw>> PrepareTrajectory(
    const CellModel& cell, const ControlSnapshot& snapshot,
    const trajectory::JointTrajectory& trajectory, double start_tolerance_rad) {
  if (trajectory.num_joints() != kNumJoints) {
    return absl::InvalidArgumentError(absl::StrCat(
        "the trajectory has ", trajectory.num_joints(), " joints, not 6"));
  }
  if (trajectory.duration_s() > kMaxPathDurationS) {
    return absl::InvalidArgumentError(
        absl::StrFormat("the trajectory takes %.0f s, longer than %.0f s",
                        trajectory.duration_s(), kMaxPathDurationS));
  }
  std::vector<TimedJoints> samples;
  const double dt = snapshot.cycle_s;
  const int n = static_cast<int>(std::ceil(trajectory.duration_s() / dt));
  samples.reserve(n + 1);
  for (int k = 0; k <= n; ++k) {
    const double t = std::min(k * dt, trajectory.duration_s());
    samples.push_back({t, FromVector(trajectory.Evaluate(t).position_rad)});
    if (t >= trajectory.duration_s()) break;
  }
  if (samples.size() < 2) {
    samples.push_back(samples.front());
    samples.back().time_s = dt;
  }
  return PrepareTrajectory(cell, snapshot, samples, start_tolerance_rad);
}

absl::StatusOr<std::unique_ptr<MotionLaw>> PrepareTrajectory(
    const CellModel& cell, const ControlSnapshot& snapshot,
    const std::vector<TimedJoints>& samples, double start_tolerance_rad) {
  if (absl::Status s = CheckReadyForCommand(cell, snapshot); !s.ok()) {
    return s;
  }
  if (!(std::isfinite(start_tolerance_rad) && start_tolerance_rad >= 0)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "start_tolerance_rad: ", start_tolerance_rad, " must be >= 0"));
  }
  if (samples.size() < 2) {
    return absl::InvalidArgumentError("a trajectory needs at least 2 points");
  }
  for (size_t k = 0; k < samples.size(); ++k) {
    const double t = samples[k].time_s;
    if (!std::isfinite(t) || (k == 0 && t != 0) ||
        (k > 0 && !(t > samples[k - 1].time_s))) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "points[%d].time_s = %g: times must start at 0 and increase "
          "strictly (points[%d] is at %g s)",
          k, t, k == 0 ? 0 : k - 1, k == 0 ? 0.0 : samples[k - 1].time_s));
    }
    if (absl::Status s = CheckTarget(samples[k].q, cell.kinematics,
                                     absl::StrCat("points[", k, "]"));
        !s.ok()) {
      return s;
    }
  }
  int axis = 0;
  const double off =
      MaxDifference(samples.front().q, snapshot.commanded, &axis);
  if (off > start_tolerance_rad) {
    return absl::FailedPreconditionError(absl::StrFormat(
        "the trajectory does not start at the robot: its first point's A%d "
        "is %.4f deg from the commanded axes (start tolerance %.4f deg); "
        "plan it from the current joints",
        axis + 1, off * kRadToDeg, start_tolerance_rad * kRadToDeg));
  }
  const double duration = samples.back().time_s;
  if (duration > kMaxPathDurationS) {
    return absl::InvalidArgumentError(
        absl::StrFormat("the trajectory takes %.0f s, longer than %.0f s",
                        duration, kMaxPathDurationS));
  }
  // Linear interpolation at the RSI cycle; the first setpoint is the
  // commanded axes (the start offset, within the tolerance, goes in the
  // first cycle).
  const double dt = snapshot.cycle_s;
  const int n = static_cast<int>(std::ceil(duration / dt - 1e-9));
  std::vector<Joints> path;
  path.reserve(n + 1);
  path.push_back(snapshot.commanded);
  size_t seg = 0;
  for (int k = 1; k <= n; ++k) {
    const double t = std::min(k * dt, duration);
    while (seg + 2 < samples.size() && samples[seg + 1].time_s < t) ++seg;
    const TimedJoints& a = samples[seg];
    const TimedJoints& b = samples[seg + 1];
    const double s =
        std::clamp((t - a.time_s) / (b.time_s - a.time_s), 0.0, 1.0);
    Joints q{};
    for (int i = 0; i < kNumJoints; ++i) q[i] = a.q[i] + s * (b.q[i] - a.q[i]);
    path.push_back(q);
  }
  if (absl::Status s = CheckPath(path, dt, cell.kinematics, "the trajectory");
      !s.ok()) {
    return s;
  }
  return std::make_unique<PathLaw>(MotionKind::kTrajectory,
                                   /*cartesian=*/false, std::move(path),
                                   duration);
}

}  // namespace visforce::motion
