#include "libs/motion/path_law.h"

#include <cmath>
#include <utility>

#include "libs/motion/moves.h"

namespace visforce::motion {

PathLaw::PathLaw(MotionKind kind, bool cartesian, std::vector<Joints> path,
                 double duration_s)
    : kind_(kind),
      cartesian_(cartesian),
      path_(std::move(path)),
      duration_s_(duration_s) {}

LawStep PathLaw::Step(const CycleState& state) {
  LawStep out;
  const uint64_t k = state.law_cycles;
  if (k + 1 < path_.size()) {
    out.setpoint = path_[k];
    return out;
  }
  phase_ = MotionPhase::kSettling;
  out.setpoint = path_.back();
  double off = 0;
  int axis = 0;
  for (int i = 0; i < geometry::kNumJoints; ++i) {
    const double d = std::abs(state.measured[i] - path_.back()[i]);
    if (d > off) {
      off = d;
      axis = i;
    }
  }
  if (off <= kArrivalToleranceRad) {
    out.result = MoveResult::kDone;
    return out;
  }
  settle_time_s_ += state.cycle_s;
  if (settle_time_s_ > kSettleTimeoutS) {
    out.result = MoveResult::kFailed;
    out.stop = StopDetail{StopReason::kNotArrived, off, kArrivalToleranceRad,
                          axis, state.ipoc};
  }
  return out;
}

}  // namespace visforce::motion
