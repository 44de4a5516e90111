// What the laws' hand-stepped tests share (approach_test, insert_test): the
// scenario's tool on the KR210 (0.32 m along flange x, Ry(90 deg)), an
// idle, tool-checked controller at the scenario's start, and the open-loop
// stepping of a law.
#ifndef VISFORCE_LIBS_MOTION_LAW_TEST_CELL_H_
#define VISFORCE_LIBS_MOTION_LAW_TEST_CELL_H_

#include <Eigen/Geometry>
#include <cstdint>
#include <functional>

#include "libs/kinematics/kr210.h"
#include "libs/motion/cell_model.h"
#include "libs/motion/motion_law.h"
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

// Steps `law` up to `cycles` times, or until it ends, with each setpoint
// taken as reached (measured = commanded = the previous setpoint, kept in
// `commanded`). `law_cycles` counts the law's cycles across calls (the
// IPOC is one less). `inputs(i, in)` sets cycle i's inputs (i from 0 in
// this call); `seen(step)`, if given, sees each step. Returns the last.
inline LawStep StepOpenLoop(
    MotionLaw& law, const CellModel& cell,
    const kinematics::Kr210Kinematics& kin, int cycles, Joints* commanded,
    uint64_t* law_cycles,
    const std::function<void(int, CycleInputs&)>& inputs,
    const std::function<void(const LawStep&)>& seen = nullptr) {
  CycleInputs in;
  in.wrench = WrenchInput{};
  CycleState s;
  s.inputs = &in;
  s.cell = &cell;
  s.kinematics = &kin;
  LawStep out;
  for (int i = 0; i < cycles; ++i) {
    inputs(i, in);
    s.law_cycles = ++*law_cycles;
    s.ipoc = *law_cycles - 1;
    s.measured = s.commanded = *commanded;
    out = law.Step(s);
    *commanded = out.setpoint;
    if (seen) seen(out);
    if (out.result != MoveResult::kRunning) break;
  }
  return out;
}

}  // namespace visforce::motion::testing

#endif  // VISFORCE_LIBS_MOTION_LAW_TEST_CELL_H_
