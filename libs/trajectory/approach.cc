#include "libs/trajectory/approach.h"

#include <algorithm>
#include <cmath>
#include <tuple>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "libs/geometry/transform.h"

namespace visforce::trajectory {
namespace {

constexpr double kRadToDeg = 180.0 / kinematics::kPi;
// Fewest IK steps along the stand-off -> contact line.
constexpr int kMinLineSteps = 10;

Eigen::VectorXd ToVector(const geometry::Joints& q) {
  Eigen::VectorXd v(geometry::kNumJoints);
  for (int i = 0; i < geometry::kNumJoints; ++i) v(i) = q[i];
  return v;
}

Eigen::Isometry3d Along(const Eigen::Vector3d& n, double distance_m) {
  return Eigen::Isometry3d(Eigen::Translation3d(distance_m * n));
}

absl::Status CheckPositive(double v, absl::string_view name,
                           absl::string_view unit) {
  if (std::isfinite(v) && v > 0) return absl::OkStatus();
  return absl::InvalidArgumentError(
      absl::StrCat(name, ": ", v, unit, " must be positive and finite"));
}

absl::Status CheckOptions(const ApproachOptions& o) {
  if (!std::isfinite(o.speed_fraction) || !(o.speed_fraction > 0) ||
      o.speed_fraction > 1) {
    return absl::InvalidArgumentError(absl::StrCat(
        "speed_fraction: ", o.speed_fraction, " is outside (0, 1]"));
  }
  if (absl::Status s = CheckPositive(o.standoff_m, "standoff_m", " m");
      !s.ok()) {
    return s;
  }
  const double norm = o.insertion_axis_tool.norm();
  if (!o.insertion_axis_tool.allFinite() || std::abs(norm - 1) > 1e-3) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "insertion_axis_tool: (%g, %g, %g) has length %g, need a unit vector "
        "(the insertion direction in the tool frame)",
        o.insertion_axis_tool.x(), o.insertion_axis_tool.y(),
        o.insertion_axis_tool.z(), norm));
  }
  for (const auto& [v, name, unit] :
       {std::make_tuple(o.acceleration_per_speed, "acceleration_per_speed",
                        " 1/s"),
        std::make_tuple(o.sample_period_s, "sample_period_s", " s"),
        std::make_tuple(o.line_step_m, "line_step_m", " m"),
        std::make_tuple(o.max_joint_step_rad, "max_joint_step_rad", " rad"),
        std::make_tuple(o.current_pose_tolerance_m, "current_pose_tolerance_m",
                        " m"),
        std::make_tuple(o.current_pose_tolerance_rad,
                        "current_pose_tolerance_rad", " rad")}) {
    if (absl::Status s = CheckPositive(v, name, unit); !s.ok()) return s;
  }
  return geometry::CheckTransform(o.X_flange_tool, "X_flange_tool");
}

// Unreachable (OutOfRange from the IK) is a precondition of the plan, not a
// malformed request; other IK errors pass through.
absl::Status Unreachable(const absl::Status& ik, const std::string& what) {
  if (ik.code() != absl::StatusCode::kOutOfRange) return ik;
  return absl::FailedPreconditionError(absl::StrCat(what, ": ", ik.message()));
}

}  // namespace

absl::StatusOr<ApproachPlan> PlanApproach(
    const kinematics::Kr210Kinematics& kinematics,
    const geometry::Joints& current_joints,
    const std::optional<Eigen::Isometry3d>& X_base_tool_current,
    const Eigen::Isometry3d& X_base_tool_target,
    const ApproachOptions& options) {
  if (absl::Status s = CheckOptions(options); !s.ok()) return s;
  if (absl::Status s =
          geometry::CheckTransform(X_base_tool_target, "X_base_tool_target");
      !s.ok()) {
    return s;
  }
  if (absl::Status s = kinematics.CheckJointLimits(current_joints); !s.ok()) {
    return absl::InvalidArgumentError(
        absl::StrCat("current_joints: ", s.message()));
  }
  absl::StatusOr<Eigen::Isometry3d> X_fk =
      kinematics.Forward(current_joints, options.X_flange_tool);
  if (!X_fk.ok()) return X_fk.status();
  Eigen::Isometry3d X_current = *X_fk;
  if (X_base_tool_current.has_value()) {
    if (absl::Status s = geometry::CheckTransform(*X_base_tool_current,
                                                  "X_base_tool_current");
        !s.ok()) {
      return s;
    }
    const geometry::PoseError e =
        geometry::PoseDifference(*X_fk, *X_base_tool_current);
    if (e.translation_m > options.current_pose_tolerance_m ||
        e.rotation_rad > options.current_pose_tolerance_rad) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "X_base_tool_current: differs from the forward kinematics of "
          "current_joints by %.3f mm and %.3f deg (tolerance %.3f mm, %.3f "
          "deg): check the tool definition (X_flange_tool) against the "
          "controller's $TOOL, or send matching joints and pose",
          e.translation_m * 1e3, e.rotation_rad * kRadToDeg,
          options.current_pose_tolerance_m * 1e3,
          options.current_pose_tolerance_rad * kRadToDeg));
    }
    X_current = *X_base_tool_current;
  }

  kinematics::IkOptions ik;
  ik.X_flange_tool = options.X_flange_tool;
  const Eigen::Vector3d n = options.insertion_axis_tool.normalized();
  const Eigen::Isometry3d X_standoff =
      X_base_tool_target * Along(n, -options.standoff_m);
  absl::StatusOr<geometry::Joints> q_standoff =
      kinematics.InverseNearest(X_standoff, current_joints, ik);
  if (!q_standoff.ok()) {
    return Unreachable(
        q_standoff.status(),
        absl::StrFormat("stand-off (%.1f mm before the target along the "
                        "insertion axis) is out of reach",
                        options.standoff_m * 1e3));
  }

  // Walk the stand-off -> contact line with the IK, nearest to the previous
  // step each time.
  const int steps = std::max(
      kMinLineSteps,
      static_cast<int>(std::ceil(options.standoff_m / options.line_step_m)));
  geometry::Joints q = *q_standoff;
  for (int k = 1; k <= steps; ++k) {
    const double before_m =
        options.standoff_m * (1.0 - static_cast<double>(k) / steps);
    const double prev_before_m =
        options.standoff_m * (1.0 - static_cast<double>(k - 1) / steps);
    absl::StatusOr<geometry::Joints> next = kinematics.InverseNearest(
        X_base_tool_target * Along(n, -before_m), q, ik);
    if (!next.ok()) {
      return Unreachable(
          next.status(),
          k == steps ? std::string("contact (the target) is out of reach")
                     : absl::StrFormat("the stand-off -> contact line leaves "
                                       "the reach %.1f mm before contact",
                                       before_m * 1e3));
    }
    for (int i = 0; i < geometry::kNumJoints; ++i) {
      const double step = std::abs((*next)[i] - q[i]);
      if (step > options.max_joint_step_rad) {
        return absl::FailedPreconditionError(absl::StrFormat(
            "the stand-off -> contact line cannot be followed smoothly: A%d "
            "moves %.1f deg between %.1f and %.1f mm before contact (at most "
            "%.1f deg per step): a singularity or a change of IK branch lies "
            "on the line; choose another target configuration or insertion "
            "axis",
            i + 1, step * kRadToDeg, prev_before_m * 1e3, before_m * 1e3,
            options.max_joint_step_rad * kRadToDeg));
      }
    }
    q = *next;
  }
  const geometry::Joints q_contact = q;

  absl::StatusOr<JointLimits> limits =
      Kr210Limits(kinematics.parameters(), options.speed_fraction,
                  options.acceleration_per_speed);
  if (!limits.ok()) return limits.status();
  absl::StatusOr<JointTrajectory> trajectory = JointTrajectory::Plan(
      {ToVector(current_joints), ToVector(*q_standoff)}, *limits);
  if (!trajectory.ok()) return trajectory.status();
  absl::StatusOr<std::vector<JointState>> samples =
      trajectory->Sample(options.sample_period_s);
  if (!samples.ok()) return samples.status();

  std::vector<ApproachWaypoint> waypoints = {
      {"current", X_current, geometry::KukaFromTransform(X_current),
       current_joints},
      {"standoff", X_standoff, geometry::KukaFromTransform(X_standoff),
       *q_standoff},
      {"contact", X_base_tool_target,
       geometry::KukaFromTransform(X_base_tool_target), q_contact},
  };
  const double duration = trajectory->duration_s();
  return ApproachPlan{std::move(waypoints), std::move(*trajectory),
                      std::move(*samples), duration};
}

}  // namespace visforce::trajectory
