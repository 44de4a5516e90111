#include "libs/motion/approach.h"

#include "libs/motion/moves.h"

namespace visforce::motion {

absl::StatusOr<std::unique_ptr<MotionLaw>> PrepareApproach(
    const CellModel& cell, const ControlSnapshot& snapshot,
    const ApproachParams& /*params*/) {
  if (absl::Status s = CheckReadyForCommand(cell, snapshot); !s.ok()) {
    return s;
  }
  return absl::UnimplementedError("Approach is not implemented yet");
}

}  // namespace visforce::motion
