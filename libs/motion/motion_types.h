// The plain values that cross the RSI thread's boundary: the inputs of one
// cycle (CycleInputs), why a motion stopped (StopReason + StopDetail), the
// per-cycle record of a guided motion (MotionRecord) and the published
// state (ControlSnapshot). Everything published is trivially copyable and
// holds no strings, so the RSI thread copies it through realtime::SeqLock /
// realtime::SpscRing without allocating; messages for a person are made off
// that thread (FormatStop).
//
// Frames and units as everywhere (SI; X_A_B is the pose of B in A): "base"
// is the robot base ($ROBROOT), "tool" the robot tool frame owned by motion
// (z out of the workpiece mounting face, the paper's Fig. 11 frame),
// "sensor" the F/T sensor frame, "world" the tracker's frame.
#ifndef VISFORCE_LIBS_MOTION_MOTION_TYPES_H_
#define VISFORCE_LIBS_MOTION_MOTION_TYPES_H_

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <type_traits>

#include "libs/geometry/spatial.h"
#include "libs/kinematics/kr210.h"

namespace visforce::motion {

using Joints = geometry::Joints;
using Vec3 = std::array<double, 3>;

// ---------------------------------------------------------------------------
// Inputs of one RSI cycle, filled by the caller at the telegram's arrival
// from the latest sample of each stream (motion's slots, or the lockstep
// harness). Ages are "telegram arrival minus sample arrival", seconds.

struct WrenchInput {
  geometry::Wrench F_sensor;  // raw reading, bias included, in "sensor"
  double age_s = 0;
  uint64_t sequence = 0;  // the sensor's sample counter (RDT ft_sequence)
  uint32_t status_word = 0;  // the sensor's status (0 = healthy)
};

struct PoseInput {
  Eigen::Isometry3d X_world_body = Eigen::Isometry3d::Identity();  // ee_body
  bool valid = false;  // the tracker's tracking_valid
  double age_s = 0;
  uint64_t frame = 0;  // the tracker's frame number
};

struct CycleInputs {
  std::optional<WrenchInput> wrench;
  std::optional<PoseInput> guidance;
};

// ---------------------------------------------------------------------------
// Why a motion stopped. Stable snake_case names (StopReasonName) are metric
// labels and wire values; append new reasons at the end (before kCount).
enum class StopReason : uint8_t {
  kNone,               // none (done, running)
  kRequested,          // Stop() (an operator, the coordinator, shutdown)
  kFollowingError,     // measured axes too far from the commanded ones
  kMissedCycles,       // more than max_missed_cycles cycles in one IPOC step
  kRsiRestart,         // the controller restarted RSI during the motion
  kLinkLost,           // LinkLost(): no telegram for too long
  kUntrustedTelegram,  // a telegram without AIPos or with a bad axis
  kWrenchStale,        // wrench older than max age, or none at all
  kTrackingStale,      // guidance pose older / invalid for longer than the gap
  kForceLimit,         // contact |F| above the abort limit
  kTorqueLimit,        // contact |T| above the abort limit
  kJointLimit,         // a setpoint axis outside its range
  kSpeedLimit,         // a setpoint axis step faster than its max speed
  kWorkspaceLimit,     // tool outside the workspace, or guidance beyond
                       // max_correction_m from the robot's own pose
  kStrokeExceeded,     // insertion deeper than max_stroke_m
  kTimeExceeded,       // motion longer than its timeout
  kNoProgress,         // insertion stuck short of the seat with side load
  kBeyondCapture,      // pin outside the lead-in: blocked flat, no guidance
  kToolMismatch,       // FK(AIPos)·X_flange_tool differs from RIst
  kNoContact,          // approach reached its end without contact
  kNotArrived,         // joint move: not within tolerance after settling
  kSingularity,        // differential IK near a singular configuration
  kCollision,          // the raw F/T reading changed more than a turning
                       // payload explains (RsiControlOptions::collision_force_n)
  kSensorFault,        // the F/T sensor's status word is not 0 (saturated)
  kCount,
};
inline constexpr int kStopReasonCount = static_cast<int>(StopReason::kCount);
// "none", "requested", "following_error", ... (the enumerator in snake_case).
const char* StopReasonName(StopReason reason);

// A stop in numbers (no text on the RSI thread). Which fields mean what per
// reason is listed by FormatStop; unused ones stay 0 / -1.
struct StopDetail {
  StopReason reason = StopReason::kNone;
  double value = 0;    // the offending value (N, N·m, s, m, rad, cycles, ...)
  double limit = 0;    // the limit it broke, same unit
  int32_t index = -1;  // axis (0..5) or component, where one applies
  uint64_t ipoc = 0;   // telegram at which it happened
};
// The message for a person, e.g. "force_limit: contact |F| 83.2 N above the
// abort limit 80.0 N (IPOC 1004820)".
std::string FormatStop(const StopDetail& stop);

// ---------------------------------------------------------------------------
enum class MotionKind : uint8_t {
  kNone,
  kJoints,      // MoveJoints
  kLinear,      // MoveLinear
  kTrajectory,  // ExecuteTrajectory
  kApproach,    // visually guided approach
  kInsert,      // pin-guided insertion
};
const char* MotionKindName(MotionKind kind);  // "joints", "linear", ...

enum class MotionPhase : uint8_t {
  kNone,
  kMoving,      // following a planned path (joints, linear, trajectory)
  kSettling,    // path done, waiting for the axes to arrive
  kBraking,     // decelerating stop after Stop()
  kGuided,      // approach: closing on the tracked target at speed
  kSlow,        // approach: within slow_distance_m of the target
  kContact,     // approach ended on contact
  kInserting,   // insert: hybrid force/position along the pins
  kSeating,     // insert: faces meeting, axial force settling at the push
  kSeated,      // insert ended seated
  kBackingOff,  // insert (or approach) aborted: retracting along the axis
};
const char* MotionPhaseName(MotionPhase phase);  // "moving", "guided", ...

enum class MoveResult : uint8_t { kRunning, kDone, kFailed };
const char* MoveResultName(MoveResult result);  // "running", "done", "failed"

enum class ControlMode : uint8_t {
  kNoSession,  // no telegram yet
  kIdle,       // holding the commanded axes
  kMoving,     // a law is being stepped
  kStopping,   // Stop(): braking to rest
  kFault,      // a motion failed; holding; cleared by the next Start
};
const char* ControlModeName(ControlMode mode);

// Why Start() refused a law (the snapshot's last_command).
enum class StartRefusal : uint8_t {
  kNone,
  kNoSession,      // no RSI session yet
  kMoveRunning,    // a motion is running or braking
  kNoLaw,          // a null law
  kSetpointMoved,  // the commanded axes moved since the law was prepared
  kToolMismatch,   // a Cartesian law while the tool check fails
};
const char* StartRefusalName(StartRefusal refusal);

// ---------------------------------------------------------------------------
// A pose as plain numbers (Eigen types are not trivially copyable).
struct PoseValue {
  Vec3 p_m{};                                // translation, m
  std::array<double, 4> q_wxyz{1, 0, 0, 0};  // unit quaternion
};
PoseValue ToPoseValue(const Eigen::Isometry3d& X);
Eigen::Isometry3d ToIsometry(const PoseValue& pose);

inline Vec3 ToVec3(const Eigen::Vector3d& v) { return {v.x(), v.y(), v.z()}; }
inline Eigen::Vector3d ToVector3d(const Vec3& v) { return {v[0], v[1], v[2]}; }

// The live tool check: FK(AIPos)·X_flange_tool against the controller's own
// RIst. A wrong X_flange_tool (motion's or the controller's $TOOL) shows as
// a mismatch, and every Cartesian command is refused while it lasts.
struct ToolCheck {
  bool checked = false;  // a telegram with AIPos and RIst was seen
  bool ok = false;       // checked and within both tolerances
  double position_error_m = 0;
  double angle_error_rad = 0;
  PoseValue X_base_tool_fk;    // FK(AIPos)·X_flange_tool
  PoseValue X_base_tool_rist;  // RIst
};

// One cycle of a guided motion (Approach, Insert), pushed into
// RsiControl::records(). F/T are the gravity-compensated contact wrench on
// the workpiece reduced to the tool origin, V/W the tool's commanded
// velocity, all in "tool" (the paper's Fig. 11 F, T, V, W).
struct MotionRecord {
  uint64_t move_id = 0;
  uint64_t ipoc = 0;
  // The controller's late-packet count (<Delay D>, this RSI session) on the
  // cycle's telegram; -1 when it sends none.
  int64_t controller_late_telegrams = -1;
  MotionKind kind = MotionKind::kNone;
  MotionPhase phase = MotionPhase::kNone;
  Vec3 F_tool{};               // N
  Vec3 T_tool{};               // N·m
  Vec3 V_tool{};               // m/s
  Vec3 W_tool{};               // rad/s
  double depth_m = 0;          // insert: travel along tool z since the start
  double remaining_m = 0;      // approach: axial distance to the target
  double lateral_error_m = 0;  // approach: guided lateral error
  double wrench_age_s = 0;
  double guidance_age_s = 0;  // approach; 0 otherwise
  bool contact = false;       // |F| above the contact / response threshold
  bool seated = false;
  // approach: the setpoint holding for the wrench to settle (at the start,
  // or after a load beyond the slow zone)
  bool holding_load = false;
};
static_assert(std::is_trivially_copyable_v<MotionRecord>);

// The running or the last motion.
struct MoveSnapshot {
  uint64_t id = 0;
  MotionKind kind = MotionKind::kNone;
  MotionPhase phase = MotionPhase::kNone;
  MoveResult result = MoveResult::kRunning;
  StopDetail stop;                // reason kNone while running or when done
  uint64_t cycles = 0;            // RSI cycles stepped (x cycle_s = its time)
  double planned_duration_s = 0;  // 0 when open-ended (approach, insert)
  uint64_t start_ipoc = 0;
  uint64_t end_ipoc = 0;
  Joints target{};  // joint target (joints moves) or the setpoint at the end
};

struct CommandSnapshot {
  uint64_t id = 0;  // move id when accepted, 0 when refused
  bool accepted = false;
  StartRefusal refusal = StartRefusal::kNone;
  uint64_t ipoc = 0;  // of the telegram before the Start
};

// Everything the service publishes about the control; trivially copyable
// (realtime::SeqLock). Joint values in radians.
struct ControlSnapshot {
  ControlMode mode = ControlMode::kNoSession;
  uint64_t ipoc = 0;  // of the last telegram
  uint64_t sessions = 0;
  uint64_t telegrams = 0;
  uint64_t untrusted_telegrams = 0;
  // The control's configuration, for the Prepare* checks.
  double cycle_s = 0.004;
  double max_following_error_rad = 0;
  bool has_telegram = false;
  Joints measured{};       // AIPos of the last telegram
  Joints setpoint{};       // ASPos of the last telegram (the controller's)
  Joints commanded{};      // session_start + AK: what motion commands
  Joints session_start{};  // the axes when the RSI session started
  Joints correction{};     // the AK of the last reply
  bool has_rist = false;
  PoseValue X_base_tool_fk;    // FK(AIPos)·X_flange_tool
  PoseValue X_base_tool_rist;  // RIst
  ToolCheck tool;
  bool has_move = false;
  MoveSnapshot move;
  StopDetail last_fault;  // the last stop that was not kRequested
  // The last contact wrench (gravity compensated, at the tool origin, in
  // "tool") a guided law used, and its age at use.
  bool has_wrench = false;
  Vec3 F_tool{};
  Vec3 T_tool{};
  double wrench_age_s = 0;
  bool has_guidance = false;
  double guidance_age_s = 0;
  std::array<uint64_t, kStopReasonCount> stop_counts{};
  CommandSnapshot last_command;
  uint64_t records_pushed = 0;
  uint64_t records_dropped = 0;  // ring full
};
static_assert(std::is_trivially_copyable_v<ControlSnapshot>);

}  // namespace visforce::motion

#endif  // VISFORCE_LIBS_MOTION_MOTION_TYPES_H_
