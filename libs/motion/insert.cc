#include "libs/motion/insert.h"

#include "libs/motion/moves.h"

namespace visforce::motion {

absl::StatusOr<std::unique_ptr<MotionLaw>> PrepareInsert(
    const CellModel& cell, const ControlSnapshot& snapshot,
    const InsertParams& /*params*/) {
  if (absl::Status s = CheckReadyForCommand(cell, snapshot); !s.ok()) {
    return s;
  }
  return absl::UnimplementedError("Insert is not implemented yet");
}

}  // namespace visforce::motion
