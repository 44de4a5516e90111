// What the laws' hand-stepped tests share (approach_test, insert_test): the
// scenario's tool on the KR210 (0.32 m along flange x, Ry(90 deg)) and an
// idle, tool-checked controller at the scenario's start.
#ifndef VISFORCE_LIBS_MOTION_LAW_TEST_CELL_H_
#define VISFORCE_LIBS_MOTION_LAW_TEST_CELL_H_

#include <Eigen/Geometry>

#include "libs/kinematics/kr210.h"
#include "libs/motion/cell_model.h"
#include "libs/motion/motion_types.h"

namespace visforce::motion::testing {

inline constexpr Joints kInitialJoints = {-0.2256025, -1.2373490, 2.0653887,
                                          -0.4356625, -0.8766134, 0.2894394};

inline CellModel ScenarioToolCell() {
  CellModel cell;
  cell.X_flange_tool.translation() = Eigen::Vector3d(0.32, 0, 0);
  cell.X_flange_tool.linear() =
      Eigen::AngleAxisd(90 * kinematics::kDegToRad, Eigen::Vector3d::UnitY())
          .toRotationMatrix();
  return cell;
}

inline ControlSnapshot IdleSnapshot(const Joints& q = kInitialJoints) {
  ControlSnapshot s;
  s.mode = ControlMode::kIdle;
  s.has_telegram = true;
  s.measured = s.commanded = q;
  s.max_following_error_rad = 2 * kinematics::kDegToRad;
  s.tool.checked = s.tool.ok = true;
  return s;
}

}  // namespace visforce::motion::testing

#endif  // VISFORCE_LIBS_MOTION_LAW_TEST_CELL_H_
