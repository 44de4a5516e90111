// The law behind MoveJoints, MoveLinear and ExecuteTrajectory (moves.h): a
// joint path planned whole off the RSI thread, one setpoint per RSI cycle,
// then settling on the last one. Internal to libs/motion.
#ifndef VISFORCE_LIBS_MOTION_PATH_LAW_H_
#define VISFORCE_LIBS_MOTION_PATH_LAW_H_

#include <vector>

#include "libs/motion/motion_law.h"
#include "libs/motion/motion_types.h"

namespace visforce::motion {

class PathLaw : public MotionLaw {
 public:
  // path[0] is the commanded axes at the start, path[k] the setpoint k
  // cycles later; at least one element.
  PathLaw(MotionKind kind, bool cartesian, std::vector<Joints> path,
          double duration_s);

  MotionKind kind() const override { return kind_; }
  double planned_duration_s() const override { return duration_s_; }
  const Joints& start_joints() const override { return path_.front(); }
  bool cartesian() const override { return cartesian_; }
  Joints target() const override { return path_.back(); }
  MotionPhase phase() const override { return phase_; }
  LawStep Step(const CycleState& state) override;

  const std::vector<Joints>& path() const { return path_; }

 private:
  MotionKind kind_;
  bool cartesian_;
  std::vector<Joints> path_;
  double duration_s_;
  MotionPhase phase_ = MotionPhase::kMoving;
  double settle_time_s_ = 0;
};

}  // namespace visforce::motion

#endif  // VISFORCE_LIBS_MOTION_PATH_LAW_H_
