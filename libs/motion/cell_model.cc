#include "libs/motion/cell_model.h"

#include <cmath>

#include "absl/strings/str_cat.h"
#include "libs/geometry/kuka.h"
#include "libs/geometry/transform.h"

namespace visforce::motion {

absl::Status ValidateCellModel(const CellModel& cell) {
  if (absl::Status s =
          geometry::CheckTransform(cell.X_flange_tool, "cell.X_flange_tool");
      !s.ok()) {
    return s;
  }
  if (absl::Status s = geometry::CheckTransform(cell.X_flange_sensor,
                                                "cell.X_flange_sensor");
      !s.ok()) {
    return s;
  }
  if (!cell.gravity_base.allFinite() || cell.gravity_base.norm() < 1.0) {
    return absl::InvalidArgumentError(
        "cell.gravity_base must be a finite vector of at least 1 m/s^2 (the "
        "level base's is (0, 0, -9.80665))");
  }
  for (int i = 0; i < 3; ++i) {
    if (!std::isfinite(cell.workspace_min_base[i]) ||
        !std::isfinite(cell.workspace_max_base[i]) ||
        !(cell.workspace_min_base[i] < cell.workspace_max_base[i])) {
      return absl::InvalidArgumentError(
          absl::StrCat("cell.workspace_min_base/max_base: coordinate ", i,
                       " must be finite with min < max"));
    }
  }
  for (const auto& [value, name] :
       {std::pair{cell.acceleration_per_speed, "acceleration_per_speed"},
        std::pair{cell.tool_check_position_m, "tool_check_position_m"},
        std::pair{cell.tool_check_angle_rad, "tool_check_angle_rad"},
        std::pair{cell.wrist_singularity_rad, "wrist_singularity_rad"},
        std::pair{cell.shoulder_singularity_m, "shoulder_singularity_m"},
        std::pair{cell.elbow_singularity_rad, "elbow_singularity_rad"}}) {
    if (!(std::isfinite(value) && value > 0)) {
      return absl::InvalidArgumentError(
          absl::StrCat("cell.", name, ": ", value, " must be > 0"));
    }
  }
  return absl::OkStatus();
}

ToolCheck CheckTool(const kinematics::Kr210Kinematics& kinematics,
                    const CellModel& cell, const Joints& aipos,
                    const drivers::rsi::CartesianPose& rist) {
  ToolCheck out;
  absl::StatusOr<Eigen::Isometry3d> fk =
      kinematics.Forward(aipos, cell.X_flange_tool);
  if (!fk.ok()) return out;
  const Eigen::Isometry3d X_rist = geometry::TransformFromKuka(
      geometry::KukaFrame{rist.x, rist.y, rist.z, rist.a, rist.b, rist.c});
  out.checked = true;
  out.X_base_tool_fk = ToPoseValue(*fk);
  out.X_base_tool_rist = ToPoseValue(X_rist);
  const geometry::PoseError e = geometry::PoseDifference(*fk, X_rist);
  out.position_error_m = e.translation_m;
  out.angle_error_rad = e.rotation_rad;
  out.ok = e.translation_m <= cell.tool_check_position_m &&
           e.rotation_rad <= cell.tool_check_angle_rad;
  return out;
}

geometry::Wrench ContactWrenchInTool(
    const kinematics::Kr210Kinematics& kinematics, const CellModel& cell,
    const force::Payload& payload, const Joints& q,
    const geometry::Wrench& F_sensor_raw) {
  const absl::StatusOr<Eigen::Isometry3d> X_base_flange = kinematics.Forward(q);
  const Eigen::Matrix3d R_base_sensor =
      X_base_flange.ok() ? Eigen::Matrix3d(X_base_flange->linear() *
                                           cell.X_flange_sensor.linear())
                         : Eigen::Matrix3d::Identity();
  const double g = cell.gravity_base.norm();
  // A gravity-aligned frame (z up) seen from base.
  const Eigen::Quaterniond R_gravity_base = Eigen::Quaterniond::FromTwoVectors(
      cell.gravity_base / g, -Eigen::Vector3d::UnitZ());
  const Eigen::Quaterniond R_gravity_sensor =
      R_gravity_base * Eigen::Quaterniond(R_base_sensor);
  const geometry::Wrench w_sensor =
      force::CompensateGravity(F_sensor_raw, payload, R_gravity_sensor, g);
  const Eigen::Isometry3d X_tool_sensor =
      cell.X_flange_tool.inverse() * cell.X_flange_sensor;
  geometry::Wrench out;
  out.force = X_tool_sensor.linear() * w_sensor.force;
  out.torque = X_tool_sensor.linear() * w_sensor.torque +
               X_tool_sensor.translation().cross(out.force);
  return out;
}

}  // namespace visforce::motion
