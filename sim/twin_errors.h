// The errors the product exists to correct, as the twin's truth: drawn once
// per scenario seed from the sizes in sim/scenario.proto (each from its own
// random stream, so changing one leaves the others as they were), used by
// the physics (the robot it moves, the grasp) and the tracker (its bias
// field), reported by cellsim's GetGroundTruth, and never told to the
// services.
//
//  - RobotTruth (robot.accuracy): the KR210 the physics moves. Its link
//    lengths and axis zeros differ from the nominal Kr210Parameters, and a
//    joint term that changes as the axes move (three sinusoids per axis of
//    its accumulated travel) gives it a repeatability. The KR C4 model keeps
//    computing RIst with the nominal model, as a real controller does, so
//      X_base_flange_true = FK_true(q + zero_offset + r(travel))
//    differs from FK_nominal(q) by ~0.5-1.5 mm over the cell's work space
//    with the paper_default sizes (twin_errors_test prints the
//    distribution).
//  - The grasp offset (workpiece.grasp): the true X_tool_workpiece is the
//    nominal one times an offset X_{workpiece_nominal}_{workpiece}.
//  - TrackerBias (tracker.bias): a smooth function of the marker position
//    added to every measured marker (TrackerBiasField in the proto).
//
// The scenario loader checks the sizes (ValidateRobotAccuracy etc. in
// sim/scenario_loader.h); the Draw functions check them again.
#ifndef VISFORCE_SIM_TWIN_ERRORS_H_
#define VISFORCE_SIM_TWIN_ERRORS_H_

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <array>
#include <cstdint>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "libs/kinematics/kr210.h"
#include "sim/cell_truth.h"
#include "sim/scenario.pb.h"

namespace visforce::sim {

class RobotTruth {
 public:
  // A perfect robot: nominal parameters, no offsets, no drift.
  RobotTruth();
  // InvalidArgument (naming the robot.accuracy field) for bad sizes.
  static absl::StatusOr<RobotTruth> Draw(const RobotAccuracy& accuracy,
                                         uint64_t seed);

  // The true link lengths (limits and speeds are the nominal ones).
  const kinematics::Kr210Kinematics& kinematics() const { return kin_; }
  // True geometric angle minus encoder angle, per axis, radians.
  const geometry::Joints& zero_offset_rad() const { return zero_offset_rad_; }
  // The repeatability term after each axis has travelled travel_rad
  // (accumulated |dq| since the scenario started; CellPhysics::travel()),
  // radians.
  geometry::Joints RepeatabilityAt(const geometry::Joints& travel_rad) const;
  // The true geometric angles of the axes when the encoders read q.
  geometry::Joints GeometricJoints(const geometry::Joints& q,
                             const geometry::Joints& travel_rad) const;
  // Where the real robot's flange is when the encoders read q (q finite).
  Eigen::Isometry3d X_base_flange(const geometry::Joints& q,
                                  const geometry::Joints& travel_rad) const;
  // The encoder angles that put the real tool at X_base_tool (IK of the
  // true model nearest `near`, at the given travel): what a perfectly
  // calibrated robot program would command. For tests that must start from
  // a known true pose; the services never have this.
  absl::StatusOr<geometry::Joints> EncoderJointsFor(
      const Eigen::Isometry3d& X_base_tool,
      const Eigen::Isometry3d& X_flange_tool, const geometry::Joints& near,
      const geometry::Joints& travel_rad) const;

 private:
  struct Wave {
    double amplitude_rad = 0;
    double per_travel = 0;  // rad of phase per rad of travel
    double phase_rad = 0;
  };
  explicit RobotTruth(kinematics::Kr210Kinematics kin);

  kinematics::Kr210Kinematics kin_;
  geometry::Joints zero_offset_rad_{};
  std::array<std::array<Wave, 3>, 6> drift_{};
};

class TrackerBias {
 public:
  // No bias.
  TrackerBias() = default;
  // InvalidArgument (naming the tracker.bias field) for bad sizes.
  // `depth_axis_world` is the camera depth direction (normalized here).
  static absl::StatusOr<TrackerBias> Draw(
      const TrackerBiasField& field, const Eigen::Vector3d& depth_axis_world,
      uint64_t seed);

  // The bias of a marker measured at p_world, metres, world.
  Eigen::Vector3d At(const Eigen::Vector3d& p_world) const;
  bool empty() const { return waves_.empty(); }

 private:
  struct Wave {
    Eigen::Vector3d k_world = Eigen::Vector3d::Zero();  // rad/m
    double phase_rad = 0;
    Eigen::Vector3d amplitude_world = Eigen::Vector3d::Zero();  // m
  };
  std::vector<Wave> waves_;
};

// X_{workpiece_nominal}_{workpiece}: InvalidArgument (naming the
// workpiece.grasp field) for bad sizes.
absl::StatusOr<Eigen::Isometry3d> DrawGraspOffset(const GraspError& grasp,
                                                  uint64_t seed);

struct TwinErrors {
  RobotTruth robot;
  // X_{workpiece_nominal}_{workpiece}, and the true X_tool_workpiece =
  // nominal * grasp_offset.
  Eigen::Isometry3d grasp_offset = Eigen::Isometry3d::Identity();
  Eigen::Isometry3d X_tool_workpiece = Eigen::Isometry3d::Identity();
  TrackerBias tracker_bias;
};

// All of the above for a validated scenario (InvalidArgument naming the
// field otherwise).
absl::StatusOr<TwinErrors> DrawTwinErrors(const Scenario& scenario);

}  // namespace visforce::sim

#endif  // VISFORCE_SIM_TWIN_ERRORS_H_
