// MuJoCo physics of the cell twin (docs/ARCHITECTURE.md §5 "The twin at the
// wire").
//
// Model (built as MJCF text from the scenario, see model_xml.h):
//  - The robot is not simulated link by link. Its joint state (SetJoints,
//    the encoder angles the KR C4 reports) goes through the forward
//    kinematics of the true robot (sim/twin_errors.h RobotTruth: its link
//    lengths, axis zeros and repeatability term, not the nominal KR210's)
//    to a kinematic "servo target" body at the sensor frame,
//    X_world_base * FK_true(q, travel) * X_flange_sensor, whose pose and
//    velocity are set before every step (travel: how far each axis has
//    moved since Create, which the repeatability term follows). A free body "sensor_body"
//    (0.5 kg: the robot side of the F/T sensor, not measured) is welded to
//    it by a soft-constraint weld: the weld is the robot's structural
//    compliance (spring and damper between the commanded motion and the
//    payload), ~8e6 N/m, so the payload sags some 40 um under its weight
//    and a steady motion is followed without lag (the damper acts on the
//    velocity relative to the command; a MuJoCo mocap body has no velocity
//    and would make the payload trail by 2 timeconst * speed).
//  - The workpiece is a child body of sensor_body without a joint (rigid),
//    at the true grasp (the scenario's X_tool_workpiece times the drawn
//    grasp offset, TwinErrors::X_tool_workpiece).
//    Its F/T site sits at the sensor frame, so MuJoCo's force/torque sensors
//    there measure the whole interaction between the workpiece and the robot:
//    payload gravity, inertia and contact.
//  - Collision geometry: the workpiece mounting face is a plate of boxes with
//    the pin-hole regions left open, each pin hole bored by a ring of
//    PhysicsOptions::hole_ring_boxes (12) wall boxes forming a polygon whose
//    inscribed circle is the physics bore: the scenario diameter, widened to
//    pin diameter + min_pin_clearance_m (0.1 mm) if the scenario gives less
//    (a Ø7 pin in a Ø7 hole becomes Ø7.1: 50 um radial clearance, more than
//    the payload's 38-45 um sag on the servo). The other holes have no
//    geometry. The mount is a box; each pin one convex mesh generated in code
//    (a 32-gon prism for the shank and a frustum for the conical lead-in up
//    to the tip diameter), so there is no seam where the cone meets the
//    shank. Collision filter: plate-mount, plate-pin, bore-pin only.
//    Contacts are much stiffer than the weld (micrometre penetrations), so
//    the cell's stiffness is the servo's (measured 7.7e6 N/m along the tool
//    axis) however many contact points there are.
//  - The probe is not simulated: SetProbePose places it (the operator's hand);
//    it has no collision geometry.
//
// Sign convention of F_sensor (the ATI convention): the wrench that the load
// (the tool side) applies to the sensor, at the sensor origin, in the sensor
// frame. A payload of mass m with centre of mass c (sensor frame) at rest and
// free of contact reads F = m R_world_sensor^T g_world, T = c x F; an
// external force f pushing on the workpiece adds f (and its moment). MuJoCo's
// own sensor gives the force the parent exerts on the child, so F_sensor is
// its negative.
//
// Timing: after Step(), poses are those at time_s(); wrenches and contacts
// are the ones MuJoCo solved during that step (acting over it).
// Deterministic: same scenario and call sequence, same numbers.
// Not thread-safe; one owner drives it.
#ifndef VISFORCE_SIM_PHYSICS_CELL_PHYSICS_H_
#define VISFORCE_SIM_PHYSICS_CELL_PHYSICS_H_

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <array>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "libs/geometry/spatial.h"
#include "libs/kinematics/kr210.h"
#include "sim/cell_truth.h"
#include "sim/physics/model_xml.h"
#include "sim/scenario.pb.h"
#include "sim/twin_errors.h"

namespace visforce::sim {

// The state of one guide pin relative to its workpiece hole.
struct PinState {
  std::string hole;  // mount hole name = workpiece hole name
  // Workpiece hole centre (on the workpiece face) minus the pin axis point
  // at the same height, perpendicular to the pin axis, in the mount frame
  // (z = 0), metres.
  Eigen::Vector3d lateral_offset_mount = Eigen::Vector3d::Zero();
  double lateral_offset_m = 0;  // its norm
  // Height of the workpiece hole centre above the mount face along the pin
  // axis, metres (0 when the faces touch).
  double gap_m = 0;
  // Pin height minus gap: how far the pin reaches into the hole, metres
  // (negative: the tip is still below the workpiece face).
  double engagement_m = 0;
  // Angle between the workpiece hole axis and the pin axis, radians.
  double tilt_rad = 0;
  // Pin tip inside the hole: engagement > 0 and the offset within the
  // physics bore radius.
  bool engaged = false;
  // Engaged and gap below kSeatedGapM.
  bool seated = false;
};

// A hole's true centre and axis (out of its face) in world.
struct HoleTruth {
  std::string name;
  Eigen::Vector3d p_world = Eigen::Vector3d::Zero();
  Eigen::Vector3d axis_world = Eigen::Vector3d::UnitZ();
  double diameter_m = 0;
};

class CellPhysics : public CellTruth {
 public:
  // Faces within this along the pin axis count as touching (leaves room for
  // a small tilt of the workpiece on the face).
  static constexpr double kSeatedGapM = 3e-4;

  // Validates the scenario (ValidateScenario), checks what the physics needs
  // beyond it (pin-hole regions inside the plate and apart), builds and
  // compiles the MuJoCo model, places the robot at robot.initial_joints and
  // lets the payload settle on the servo for kSettleS (time then restarts at
  // 0). InvalidArgument naming the field, or Internal with MuJoCo's message.
  static absl::StatusOr<std::unique_ptr<CellPhysics>> Create(
      const Scenario& scenario, const PhysicsOptions& options = {});

  ~CellPhysics() override;
  CellPhysics(const CellPhysics&) = delete;
  CellPhysics& operator=(const CellPhysics&) = delete;

  static constexpr double kSettleS = 0.05;

  // New joint state A1..A6, radians (the robot's actual axis positions).
  // The commanded flange moves linearly in joint space from the current
  // joint state to `q` over `ramp_s` (rounded to whole physics steps; 0 = a
  // jump at the next step), then holds. InvalidArgument if a value is not
  // finite or ramp_s < 0. Joint limits are not checked here (the controller
  // model does).
  absl::Status SetJoints(const geometry::Joints& q, double ramp_s = 0);
  // The arm between the axes and the flange as a low-pass: with hz > 0 the
  // servo target follows the (ramped) joint state through three cascaded
  // first-order lags of corner `hz` (in simulated time), so that axes
  // arriving in steps move the payload smoothly, as a real arm's structure
  // does; at rest it sits exactly on the joints. 0 (the default) = off, the
  // target is the ramped joint state. A jump (SetJoints with ramp 0) is not
  // smoothed. InvalidArgument unless hz is finite and >= 0.
  absl::Status SetArmSmoothing(double hz);
  // The joint state driving the servo target now, and the one it ramps to.
  const geometry::Joints& joints() const { return q_now_; }
  const geometry::Joints& target_joints() const { return q_to_; }

  // The twin's errors drawn from the scenario: the true robot, the true
  // grasp, the tracker bias (the tracker device draws the same).
  const TwinErrors& errors() const { return errors_; }
  // Accumulated |dq| of each axis of the servo target since Create, rad
  // (RobotTruth's repeatability term follows it).
  const geometry::Joints& travel() const { return travel_; }

  // One physics step of physics_step_s.
  void Step();
  // Steps until time_s() reaches the time of the previous StepFor target
  // plus `seconds` (whole steps; the remainder carries over, so repeated
  // calls do not drift). Negative or non-finite: no steps.
  void StepFor(double seconds);

  double time_s() const override;
  double step_s() const;

  // "ee_body", "probe_body", "tool", "sensor", "workpiece" (at the true
  // grasp), "mount", "flange" (the simulated flange, rigid with the sensor
  // body: it differs from the commanded one by the servo's sag),
  // "flange_command" (X_world_base * FK_true(q, travel), the servo's
  // target) and
  // "base" (kBodies). NotFound for any other name.
  absl::StatusOr<Eigen::Isometry3d> X_world(
      const std::string& body) const override;
  static constexpr std::array<const char*, 9> kBodies = {
      "ee_body",  "probe_body", "tool",           "sensor", "workpiece",
      "mount",    "flange",     "flange_command", "base"};

  // See the sign convention at the top. Gravity + inertia + contact, no
  // bias, no noise: the mean over the last PhysicsOptions::sensor_average_s
  // of steps (the sensor's front end).
  geometry::Wrench F_sensor() const override;

  // The sum of all contact forces on the workpiece (what the mount and pins
  // exert on it), reduced to the tool origin and expressed in the tool frame
  // — the paper's Fig. 11 "external force on the load".
  geometry::Wrench F_contact_tool() const;
  // Same, in world, reduced to the workpiece frame origin.
  geometry::Wrench F_contact_world_at_workpiece() const;
  // Number of active contacts touching the workpiece.
  int contact_count() const;
  // True if MuJoCo ran out of contact or constraint rows in any step since
  // Create (PhysicsOptions::max_contacts / max_constraint_rows; contacts
  // beyond them are dropped), for tests.
  bool BuffersOverflowed() const;

  // One contact on the workpiece, for tests and reports.
  struct ContactInfo {
    std::string workpiece_geom;
    std::string other_geom;
    Eigen::Vector3d p_world = Eigen::Vector3d::Zero();
    // Normal pointing into the workpiece (the direction the other body
    // pushes it), world.
    Eigen::Vector3d normal_world = Eigen::Vector3d::UnitZ();
    // Force on the workpiece, world.
    Eigen::Vector3d force_world = Eigen::Vector3d::Zero();
    double penetration_m = 0;
  };
  std::vector<ContactInfo> Contacts() const;

  // The probe is positioned by the caller (operator actions live elsewhere).
  absl::Status SetProbePose(const Eigen::Isometry3d& X_world_probebody);

  std::vector<PinState> PinStates() const;
  // True hole centres and axes in world, in scenario order.
  std::vector<HoleTruth> WorkpieceHolesWorld() const;
  std::vector<HoleTruth> MountHolesWorld() const;

  // The physics parameters in use (bore diameters, contact and weld
  // parameters) and the generated MJCF, for reports and debugging.
  const ModelInfo& model_info() const { return info_; }
  const std::string& mjcf() const { return xml_; }

  const Scenario& scenario() const { return scenario_; }

 private:
  struct MjState;
  CellPhysics() = default;

  // Servo target at the pose of joints q_at, moving towards q_next (one step
  // later); the axes travel from travel_ by |q_next - q_at|.
  void ApplyServoTarget(const geometry::Joints& q_at, const geometry::Joints& q_next);
  Eigen::Isometry3d ServoTargetPose(const geometry::Joints& q,
                                    const geometry::Joints& travel) const;
  Eigen::Isometry3d SensorPoseWorld() const;
  void ComputeContactWrenchWorld(Eigen::Vector3d* f_world,
                                 Eigen::Vector3d* t_world_at_wp) const;

  Scenario scenario_;
  // The scenario's frames but X_tool_workpiece, which is the true grasp.
  ScenarioFrames frames_;
  TwinErrors errors_;
  ModelInfo info_;
  std::string xml_;
  std::unique_ptr<MjState> mj_;
  // MuJoCo's sensor reading of the last steps (F_sensor's window), newest
  // at sensor_next_ - 1.
  std::vector<geometry::Wrench> sensor_window_;
  size_t sensor_next_ = 0;
  void RecordSensor();

  geometry::Joints q_now_{};
  geometry::Joints q_from_{};
  geometry::Joints q_to_{};
  geometry::Joints q_ramp_{};  // the ramp's state before the arm's low-pass
  std::array<geometry::Joints, 3> arm_{};  // the low-pass's stages
  double arm_alpha_ = 0;                   // per step; 0 = off
  geometry::Joints travel_{};
  long ramp_steps_ = 0;
  long ramp_done_ = 0;
  double step_target_s_ = 0;
  Eigen::Isometry3d X_world_probebody_ = Eigen::Isometry3d::Identity();
};

}  // namespace visforce::sim

#endif  // VISFORCE_SIM_PHYSICS_CELL_PHYSICS_H_
