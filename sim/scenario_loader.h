// Loading and checking a cell twin scenario (sim/scenario.proto), and the
// truths derived from it that several parts of the twin need (gravity, the
// seated workpiece pose).
//
// A scenario is checked once, at load: every error is InvalidArgument naming
// the field ("workpiece.mass_kg: must be > 0 (got -2)"), so a scenario author
// can fix the file without reading code. Checks (ValidateScenario):
//  - poses: X_world_base, X_tool_eebody and mount.X_world_mount must be set;
//    workpiece.X_tool_workpiece, sensor.X_flange_sensor and
//    robot.X_flange_tool may be left out (identity); every quaternion unit
//    within geometry::kQuaternionNormTolerance, frame ids (if given) the
//    expected ones;
//  - marker layouts (ee_body_markers, probe.markers): at least 3 markers,
//    ball diameter > 0, markers at least a ball diameter apart, not all on
//    one line (some marker >= kMinMarkerLineDistanceM off the line through
//    the farthest pair), and every two inter-marker distances differing by
//    at least kMinMarkerDistanceDifferenceM (the tracker labels markers by
//    their distances; the error names both marker pairs);
//  - workpiece: mass > 0, size > 0, holes named, unique, diameter > 0, on the
//    face (z = 0) and inside it; grasp error sizes >= 0 and millimetre /
//    degree class (sim/twin_errors.h);
//  - mount: size > 0, holes as for the workpiece; workpiece and mount holes
//    pair up by name (each name on both sides) and geometrically (the best
//    face-to-face fit leaves every pair within kHolePairingToleranceM);
//  - pins: stand in an existing mount hole (one pin per hole), diameter > 0
//    and not larger than the paired workpiece hole, shank > 0, lead-in >= 0,
//    tip diameter in [0, diameter);
//  - tracker: depth axis a unit vector, noise >= 0, frame rate 120-360 Hz,
//    latency >= 0; bias rms >= 0 (<= 1 cm) with 0 < min <= max wavelength
//    and <= 16 components, correlated_fraction in [0, 1) with a correlation
//    time > 0 when it is set;
//  - sensor: bias finite, noise >= 0, rate >= 1000 Hz, counts > 0;
//  - robot: 6 finite initial joints within the KR210 limits, noise >= 0,
//    servo time constant >= 0, RSI cycle in (0, 0.1] s, max_late_replies >= 1;
//    accuracy sizes >= 0 (lengths <= 1 cm, angles <= 0.01 rad), repeatability
//    periods 0 < min <= max when it is set;
//  - physics_step_s in (0, 0.001]; gravity finite (unset: 0, 0, -9.80665).
// Every number must be finite (a NaN fails its check and is named).
#ifndef VISFORCE_SIM_SCENARIO_LOADER_H_
#define VISFORCE_SIM_SCENARIO_LOADER_H_

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstddef>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "sim/scenario.pb.h"

namespace visforce::sim {

// Two inter-marker distances closer than this cannot be told apart by the
// tracker's labelling (Motive asks for distinct distances; a few mm is the
// usual advice for marker placement).
inline constexpr double kMinMarkerDistanceDifferenceM = 0.003;
// A layout whose markers all lie within this of one line has no defined
// rotation about that line.
inline constexpr double kMinMarkerLineDistanceM = 0.01;
// Workpiece and mount hole layouts must agree to this after the best
// face-to-face fit, or the workpiece could never be seated on the pins.
inline constexpr double kHolePairingToleranceM = 0.001;
// Standard gravity, used when the scenario leaves gravity_world unset.
inline constexpr double kStandardGravity = 9.80665;

// Text proto file (.textproto / .pbtxt / anything but .json) or proto JSON
// (.json), parsed and validated. NotFound if the file cannot be opened;
// InvalidArgument "<path>:<line>:<col>: <reason>" on a parse error, or the
// validation error prefixed with the path.
absl::StatusOr<Scenario> LoadScenarioFile(const std::string& path);

// A scenario file a client names (CellSimService.LoadScenario's path):
// `path`, relative to `dir` or absolute, must lie in `dir` once symlinks and
// ".." are resolved, be a regular file and at most `max_bytes`. Errors name
// the field "path" and never quote the file: a file that does not parse
// gets only its line and column. INVALID_ARGUMENT (outside `dir`, not a
// regular file, too big, not a scenario), NOT_FOUND (no such file in it).
absl::StatusOr<Scenario> LoadScenarioFromDirectory(const std::string& dir,
                                                   const std::string& path,
                                                   size_t max_bytes);

// Same, from text in memory; `name` prefixes the error messages.
absl::StatusOr<Scenario> ParseScenarioText(absl::string_view text,
                                           absl::string_view name = "scenario",
                                           bool json = false);

// The checks listed at the top of this file.
absl::Status ValidateScenario(const Scenario& scenario);

// The checks of the twin's error sizes (part of ValidateScenario; the
// error draws in sim/twin_errors.h and the tracker run them too).
// Sinusoids per axis of a tracker bias field, at most.
inline constexpr uint32_t kMaxTrackerBiasComponents = 16;
absl::Status ValidateRobotAccuracy(const RobotAccuracy& accuracy);
absl::Status ValidateGraspError(const GraspError& grasp);
// tracker.bias, tracker.correlated_fraction and tracker.correlation_time_s.
absl::Status ValidateTrackerErrors(const TrackerModel& tracker);

// gravity_world, or (0, 0, -kStandardGravity) when unset. m/s^2, world.
Eigen::Vector3d GravityWorld(const Scenario& scenario);

// The rigid transforms of a validated scenario, as Eigen.
struct ScenarioFrames {
  Eigen::Isometry3d X_world_base;
  Eigen::Isometry3d X_tool_eebody;
  Eigen::Isometry3d X_tool_workpiece;
  Eigen::Isometry3d X_world_mount;
  Eigen::Isometry3d X_flange_sensor;
  Eigen::Isometry3d X_flange_tool;
};
absl::StatusOr<ScenarioFrames> GetFrames(const Scenario& scenario);

// The workpiece pose on the mount when seated: the rigid transform that puts
// every workpiece hole onto the mount hole of the same name, face to face
// (workpiece z = -mount z), least squares over all holes.
struct SeatedPose {
  Eigen::Isometry3d X_mount_workpiece;
  // Per hole, in workpiece hole order: |X_mount_workpiece * p_wp - p_mount|.
  std::vector<std::string> hole_names;
  std::vector<double> residual_m;
  double max_residual_m = 0;
};
// InvalidArgument if the names do not pair up or there are fewer than 2
// holes; does not apply kHolePairingToleranceM (ValidateScenario does).
absl::StatusOr<SeatedPose> ComputeSeatedPose(const Scenario& scenario);

// The robot tool pose (X_base_tool) that seats the workpiece:
// X_world_base^-1 * X_world_mount * X_mount_workpiece * X_tool_workpiece^-1.
absl::StatusOr<Eigen::Isometry3d> SeatedToolInBase(const Scenario& scenario);

}  // namespace visforce::sim

#endif  // VISFORCE_SIM_SCENARIO_LOADER_H_
