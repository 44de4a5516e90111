// Path laws: MoveJoints, MoveLinear and ExecuteTrajectory. Each is planned
// whole when prepared (off the RSI thread) into one joint setpoint per RSI
// cycle, so stepping it is a table look-up: one cycle per telegram (a missed
// cycle slows the move instead of making the setpoint jump). A path law
// ends
//   done   — its last setpoint reached and every measured axis within
//            kArrivalToleranceRad of it;
//   failed — kNotArrived if that takes longer than kSettleTimeoutS after
//            the last setpoint, or any of RsiControl's stops.
//
// Prepare* validate against the control's published state (the snapshot:
// the session, the commanded axes the path starts from, the tool check) and
// the cell model, and refuse with a message a person can act on:
//   FailedPrecondition — no RSI session, a motion running, the robot not
//                        where motion holds it, the tool check failing
//                        (Cartesian moves: both poses in the message);
//   InvalidArgument    — the request itself: a target outside the joint
//                        ranges (names the axis), an unreachable or
//                        singular path (names the point along it and why),
//                        a speed outside its range.
#ifndef VISFORCE_LIBS_MOTION_MOVES_H_
#define VISFORCE_LIBS_MOTION_MOVES_H_

#include <Eigen/Geometry>
#include <memory>

#include "absl/status/statusor.h"
#include "libs/motion/cell_model.h"
#include "libs/motion/motion_law.h"
#include "libs/motion/motion_types.h"
#include "libs/trajectory/joint_trajectory.h"

namespace visforce::motion {

inline constexpr double kArrivalToleranceRad = 2e-4;  // 0.011 deg
inline constexpr double kSettleTimeoutS = 1.0;
// The longest path a law holds (one setpoint per cycle): 10 minutes.
inline constexpr double kMaxPathDurationS = 600.0;

// A synchronized trapezoid in joint space (libs/trajectory) from the
// commanded axes to `target` within the KR210 limits scaled by
// speed_fraction in (0, 1].
absl::StatusOr<std::unique_ptr<MotionLaw>> PrepareMoveJoints(
    const CellModel& cell, const ControlSnapshot& snapshot,
    const Joints& target, double speed_fraction);

// Defaults of MoveLinear's speeds (a request may give less, never more
// than the KR210 allows along the path).
inline constexpr double kDefaultLinearSpeedMps = 0.25;
inline constexpr double kDefaultAngularSpeedRadS = 0.5;
// The most a request may ask for (the KR210's TCP can do about 2 m/s).
inline constexpr double kMaxLinearSpeedMps = 2.0;
inline constexpr double kMaxAngularSpeedRadS = 3.0;
// Along the path, accelerations are speed / kLinearRampS.
inline constexpr double kLinearRampS = 0.4;

// The tool on a straight line in "base" from its commanded pose
// (FK(commanded)·X_flange_tool) to X_base_tool_target, the rotation
// interpolated about one axis (slerp), with one synchronized trapezoid on
// path length (peak v_max_mps) and rotation angle (peak w_max_rad_s); IK
// every cycle nearest the previous joints. If the KR210's joint speeds
// would be exceeded somewhere, the whole profile is slowed to keep them.
// Refused before anything moves if any cycle's point is unreachable, would
// cross a joint limit or come near a singularity, or the IK solution jumps
// (a branch change) between two cycles.
absl::StatusOr<std::unique_ptr<MotionLaw>> PrepareMoveLinear(
    const CellModel& cell, const ControlSnapshot& snapshot,
    const Eigen::Isometry3d& X_base_tool_target,
    double v_max_mps = kDefaultLinearSpeedMps,
    double w_max_rad_s = kDefaultAngularSpeedRadS);

// A planned joint trajectory (planning's PlanApproach), sampled every RSI
// cycle. Refused if its first point is more than start_tolerance_rad from
// the commanded axes (the message gives the axis, the offset and the
// tolerance), its waypoints are not strictly increasing in time, or it
// breaks a joint range or speed limit (names the waypoint/time and axis).
inline constexpr double kDefaultStartToleranceRad = 0.1 * kinematics::kDegToRad;
absl::StatusOr<std::unique_ptr<MotionLaw>> PrepareTrajectory(
    const CellModel& cell, const ControlSnapshot& snapshot,
    const trajectory::JointTrajectory& trajectory,
    double start_tolerance_rad = kDefaultStartToleranceRad);

// A trajectory given as timed joint samples (e.g. from a proto): times
// strictly increasing from 0, linear interpolation between them at the RSI
// cycle. Same checks as above.
struct TimedJoints {
  double time_s = 0;
  Joints q{};
};
absl::StatusOr<std::unique_ptr<MotionLaw>> PrepareTrajectory(
    const CellModel& cell, const ControlSnapshot& snapshot,
    const std::vector<TimedJoints>& samples,
    double start_tolerance_rad = kDefaultStartToleranceRad);

// The checks every Prepare* shares: an RSI session, no motion running, the
// measured axes near the commanded ones. FailedPrecondition saying which.
absl::Status CheckReadyForCommand(const CellModel& cell,
                                  const ControlSnapshot& snapshot);
// For Cartesian commands in addition: the tool check passes, else
// FailedPrecondition with both poses (FK(AIPos)·X_flange_tool and RIst).
absl::Status CheckToolForCommand(const ControlSnapshot& snapshot);

// What every Cartesian Prepare* starts from: both checks above, then the
// cell's kinematics and the commanded axes' tool pose in base (the robot's
// own FK).
struct CartesianStart {
  kinematics::Kr210Kinematics kin;
  Eigen::Isometry3d X_base_tool = Eigen::Isometry3d::Identity();
};
absl::StatusOr<CartesianStart> PrepareCartesianStart(
    const CellModel& cell, const ControlSnapshot& snapshot);

// The parameter checks the force laws share: InvalidArgument naming the
// field unless `v` is finite and > 0; unless the payload's mass is >= 0
// and every value of it finite.
absl::Status CheckPositive(double v, const char* name);
absl::Status CheckPayloadFinite(const force::Payload& payload);

}  // namespace visforce::motion

#endif  // VISFORCE_LIBS_MOTION_MOVES_H_
