#include "libs/motion/cartesian.h"

#include <cmath>

#include <Eigen/LU>

#include "libs/geometry/rotation.h"

namespace visforce::motion {

Singularity CheckSingularity(const kinematics::Kr210Parameters& p,
                             const CellModel& cell, const Joints& q) {
  if (std::abs(q[4]) < cell.wrist_singularity_rad) return Singularity::kWrist;
  // The forearm is stretched (or folded) when the wrist centre lies on the
  // line of the upper arm: A3 = atan2(a3, d4) (the link offset), mod pi.
  const double stretched = std::atan2(p.a3_m, p.d4_m);
  const double d = std::remainder(q[2] - stretched, kinematics::kPi);
  if (std::abs(d) < cell.elbow_singularity_rad) return Singularity::kElbow;
  // Wrist centre distance from the A1 axis, in the arm's plane.
  const double c2 = std::cos(q[1]);
  const double c23 = std::cos(q[1] + q[2]), s23 = std::sin(q[1] + q[2]);
  // Along link-1 x: a1 + a2 cos(A2) + d4 cos(A2 + A3) + a3 sin(A2 + A3)
  // (KUKA's A2/A3 rotate about +Y: positive angles tilt the arm down).
  const double reach = p.a1_m + p.a2_m * c2 + p.d4_m * c23 + p.a3_m * s23;
  if (std::abs(reach) < cell.shoulder_singularity_m) {
    return Singularity::kShoulder;
  }
  return Singularity::kNone;
}

const char* SingularityName(Singularity s) {
  switch (s) {
    case Singularity::kNone:
      return "none";
    case Singularity::kWrist:
      return "wrist (A5 near 0)";
    case Singularity::kShoulder:
      return "shoulder (wrist centre on the A1 axis)";
    case Singularity::kElbow:
      return "elbow (forearm stretched)";
  }
  return "?";
}

bool SolveNear(const kinematics::Kr210Kinematics& kinematics,
               const CellModel& cell, const Eigen::Isometry3d& X_base_tool,
               const Joints& q_near, Joints* q, int iterations) {
  Joints x = q_near;
  for (int it = 0; it < iterations; ++it) {
    const absl::StatusOr<Eigen::Isometry3d> fk =
        kinematics.Forward(x, cell.X_flange_tool);
    if (!fk.ok()) return false;
    Vector6d e;
    e.head<3>() = X_base_tool.translation() - fk->translation();
    e.tail<3>() =
        geometry::LogSO3(X_base_tool.linear() * fk->linear().transpose());
    if (e.head<3>().norm() < 1e-9 && e.tail<3>().norm() < 1e-9) {
      *q = x;
      return true;
    }
    const absl::StatusOr<kinematics::Jacobian> J =
        kinematics.GeometricJacobian(x, cell.X_flange_tool);
    if (!J.ok()) return false;
    const Eigen::Matrix<double, 6, 6> Jm = *J;
    const Eigen::PartialPivLU<Eigen::Matrix<double, 6, 6>> lu(Jm);
    if (!(std::abs(lu.determinant()) > 1e-12)) return false;
    const Vector6d dq = lu.solve(e);
    for (int i = 0; i < geometry::kNumJoints; ++i) x[i] += dq[i];
  }
  const absl::StatusOr<Eigen::Isometry3d> fk =
      kinematics.Forward(x, cell.X_flange_tool);
  if (!fk.ok()) return false;
  const double ep = (X_base_tool.translation() - fk->translation()).norm();
  const double er = geometry::AngleBetween(X_base_tool.linear(), fk->linear());
  if (ep > 1e-8 || er > 1e-8) return false;
  *q = x;
  return true;
}

Eigen::Isometry3d ApplyBodyTwist(const Eigen::Isometry3d& X,
                                 const Eigen::Vector3d& v,
                                 const Eigen::Vector3d& w, double dt) {
  Eigen::Isometry3d step = Eigen::Isometry3d::Identity();
  step.linear() = geometry::ExpSO3(w * dt);
  step.translation() = v * dt;
  Eigen::Isometry3d out = X * step;
  // Keep the rotation orthonormal over many small steps.
  out.linear() = Eigen::Quaterniond(out.linear()).normalized().toRotationMatrix();
  return out;
}

Eigen::Vector3d ClampNorm(const Eigen::Vector3d& v, double max) {
  const double n = v.norm();
  return n > max && n > 0 ? Eigen::Vector3d(v * (max / n)) : v;
}

}  // namespace visforce::motion
