// Allocation-free Cartesian helpers for the guided laws (internal to
// libs/motion): differential IK from the previous setpoint, the
// singularity measures, and twists.
#ifndef VISFORCE_LIBS_MOTION_CARTESIAN_H_
#define VISFORCE_LIBS_MOTION_CARTESIAN_H_

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "libs/kinematics/kr210.h"
#include "libs/motion/cell_model.h"
#include "libs/motion/motion_types.h"

namespace visforce::motion {

using Vector6d = Eigen::Matrix<double, 6, 1>;

// How close q is to a singular configuration, against the cell's limits:
// the wrist (|A5|), the shoulder (wrist centre distance from the A1 axis)
// and the elbow (A3 from the stretched forearm). The first one breached,
// or kNone.
enum class Singularity { kNone, kWrist, kShoulder, kElbow };
Singularity CheckSingularity(const kinematics::Kr210Parameters& p,
                             const CellModel& cell, const Joints& q);
const char* SingularityName(Singularity s);

// Joints reaching X_base_tool (through cell.X_flange_tool) by Newton steps
// on the geometric Jacobian from `q_near` (at most `iterations`); false if
// it does not converge to 1e-9 m / 1e-9 rad or meets a singular Jacobian.
// Meant for small steps (one cycle of a guided motion). No allocation.
bool SolveNear(const kinematics::Kr210Kinematics& kinematics,
               const CellModel& cell, const Eigen::Isometry3d& X_base_tool,
               const Joints& q_near, Joints* q, int iterations = 4);

// X · exp([v; w] dt) with the twist in X's own frame (a body twist).
Eigen::Isometry3d ApplyBodyTwist(const Eigen::Isometry3d& X,
                                 const Eigen::Vector3d& v,
                                 const Eigen::Vector3d& w, double dt);

// v clamped to norm `max` (same direction).
Eigen::Vector3d ClampNorm(const Eigen::Vector3d& v, double max);

}  // namespace visforce::motion

#endif  // VISFORCE_LIBS_MOTION_CARTESIAN_H_
