// Kinematics of the KUKA KR 210 R2700 (extra / prime): forward and inverse
// kinematics, reachability, geometric Jacobian and joint-motion time bounds.
//
// Joint convention (KUKA controller values, as on the teach pendant; radians
// in code). The base frame is KUKA $ROBROOT: origin on the A1 axis at the foot,
// +X forward, +Z up. The chain (same as the ROS-Industrial URDF
// kuka_experimental/kuka_kr210_support/urdf/kr210r2700extra_macro.xacro):
//   joint  origin (in the previous link)  axis
//   A1     (0, 0, d1) in base              -Z
//   A2     a1 along link-1 X               +Y
//   A3     a2 along link-2 X               +Y
//   A4     a3 along link-3 Z               -X  (the forearm axis)
//   A5     d4 along link-4 X               +Y
//   A6     d6 along link-5 X               -X
// So: A1 > 0 turns the arm clockwise seen from above (towards -Y); A2 = 0 is
// the upper arm horizontal forward, A2 < 0 raises it, A2 = -90 deg is
// vertical; A3 = 0 is the forearm in line with the upper arm; A5 > 0 tilts
// the flange down at home.
// The flange frame is link 6: KUKA $FLANGE, +X out of the flange (KUKA's
// default tool direction; the URDF's tool0 is this frame turned +90 deg about
// Y, ROS's Z-out habit). At all-zero joints every link frame is parallel to
// the base frame. HOME (0, -90, 90, 0, 0, 0) deg is the usual KUKA home: upper
// arm vertical, forearm horizontal pointing forward, X_base_flange rotation =
// identity, flange at (a1 + d4 + d6, 0, d1 + a2 + a3) = (1.765, 0, 1.784) m.
// (0, -90, 0, 0, 0, 0) deg is the candle (arm straight up).
//
// The wrist is spherical (A4, A5, A6 axes meet at the wrist centre), so there
// are up to 8 geometric IK branches: shoulder front/back (A1 and A1 +- 180)
// x elbow up/down x wrist A5 > 0 / A5 < 0; each joint angle then has its
// multi-turn equivalents q + 2*pi*k within the limits (A1 +-185, A4 and
// A6 +-350 deg), and all of them are returned.
#ifndef VISFORCE_LIBS_KINEMATICS_KR210_H_
#define VISFORCE_LIBS_KINEMATICS_KR210_H_

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <array>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "libs/geometry/spatial.h"

namespace visforce::kinematics {

inline constexpr double kPi = 3.14159265358979323846;
inline constexpr double kDegToRad = kPi / 180.0;

// Joint values are geometry::Joints (libs/geometry/spatial.h): A1..A6 in
// radians, KUKA sign convention (see the top of this file).
// Per-joint weights of the joint-space distance.
using JointWeights = std::array<double, geometry::kNumJoints>;
inline constexpr JointWeights kUniformWeights = {1, 1, 1, 1, 1, 1};

// Rows 0-2: linear velocity of the tool point (m/s per rad/s); rows 3-5:
// angular velocity (rad/s per rad/s); both in the base frame.
using Jacobian = Eigen::Matrix<double, 6, geometry::kNumJoints>;

struct JointLimit {
  double lower_rad = 0;
  double upper_rad = 0;
  double max_speed_rad_s = 0;
};

// Every robot-specific number lives here. Defaults: KR 210 R2700 extra
// (kinematically the same as the KR 210 R2700 prime), from the ROS-Industrial
// description kuka_experimental/kuka_kr210_support/urdf/
// kr210r2700extra_macro.xacro, which agrees with the KUKA data sheet
// dimensions (A2 height 675, A1-A2 offset 350, A2-A3 1150, A3-A4 offset 41,
// A4-A5 1200, A5-flange 215 mm; reach a1 + a2 + d4 = 2700 mm).
// Limits and speeds are the data-sheet / URDF values. Where sources differ we
// keep the more conservative one: A3 upper limit +155 deg (some data sheets
// give +168 deg) and A3 speed 112 deg/s (some give 120 deg/s). Check them
// against the controller's $SOFTN_END / $SOFTP_END and $VEL_AXIS_MA before a
// real cell goes live.
struct Kr210Parameters {
  double d1_m = 0.675;   // base (foot) to A2 height along base Z
  double a1_m = 0.350;   // A1 axis to A2 axis, along link-1 X
  double a2_m = 1.150;   // A2 to A3, along link-2 X
  double a3_m = -0.041;  // A3 to the forearm (A4) axis, along link-3 Z
  double d4_m = 1.200;   // A3 to the wrist centre, along link-3 X (A4 axis)
  double d6_m = 0.215;   // wrist centre to the flange, along link-6 X
  std::array<JointLimit, geometry::kNumJoints> limits = {{
      {-185 * kDegToRad, 185 * kDegToRad, 123 * kDegToRad},  // A1
      {-140 * kDegToRad, -5 * kDegToRad, 115 * kDegToRad},   // A2
      {-120 * kDegToRad, 155 * kDegToRad, 112 * kDegToRad},  // A3
      {-350 * kDegToRad, 350 * kDegToRad, 179 * kDegToRad},  // A4
      {-125 * kDegToRad, 125 * kDegToRad, 172 * kDegToRad},  // A5
      {-350 * kDegToRad, 350 * kDegToRad, 219 * kDegToRad},  // A6
  }};
};

// KUKA HOME: (0, -90, 90, 0, 0, 0) deg.
geometry::Joints HomeJoints();

// Link frames for visualisation, URDF placement: X_base_link[0] is link 1 (at
// the A1 joint origin, height d1) ... X_base_link[5] is link 6 = the flange.
// Frame i's origin lies on the axis of joint i+1.
struct LinkFrames {
  std::array<Eigen::Isometry3d, geometry::kNumJoints> X_base_link;
};

struct IkOptions {
  // Tool on the flange: the IK target is X_base_tool = X_base_flange *
  // X_flange_tool.
  Eigen::Isometry3d X_flange_tool = Eigen::Isometry3d::Identity();
  // Current joints. Used for the free joint at singularities (A1 at the
  // shoulder singularity, A4 at the wrist singularity) and to sort the
  // solutions nearest first. Without it those free joints take 0 and the
  // solutions come in branch order.
  std::optional<geometry::Joints> reference;
  // |A5| below this is treated as the wrist singularity: A5 = 0, A4 = the
  // reference A4, A6 takes the whole rotation about the aligned A4/A6 axes.
  // The snap changes the orientation by at most about this angle.
  double wrist_singularity_tolerance_rad = 1e-6;
  // Wrist centre closer than this to the A1 axis: shoulder singularity, A1 is
  // free and taken from the reference.
  double shoulder_singularity_tolerance_m = 1e-6;
};

struct IkSolutions {
  // All solutions within the joint limits (multi-turn equivalents included),
  // nearest to IkOptions::reference first when one was given. Never empty in
  // an OK result.
  std::vector<geometry::Joints> solutions;
  bool wrist_singular = false;     // A4 taken from the reference
  bool shoulder_singular = false;  // A1 taken from the reference
};

class Kr210Kinematics {
 public:
  // InvalidArgument if a length or limit is not finite, a2/d4 are not
  // positive, d6 is negative, a limit interval is empty or a speed is not
  // positive.
  static absl::StatusOr<Kr210Kinematics> Create(
      const Kr210Parameters& parameters = Kr210Parameters());

  const Kr210Parameters& parameters() const { return p_; }

  // X_base_flange * X_flange_tool. Joints outside the limits are allowed
  // (FK is pure geometry); non-finite joints are InvalidArgument.
  absl::StatusOr<Eigen::Isometry3d> Forward(
      const geometry::Joints& q, const Eigen::Isometry3d& X_flange_tool =
                                     Eigen::Isometry3d::Identity()) const;

  absl::StatusOr<LinkFrames> Frames(const geometry::Joints& q) const;

  // All joint solutions reaching X_base_tool. Errors:
  //  InvalidArgument: target/tool not a rigid transform, reference not finite;
  //  OutOfRange: wrist centre outside the reachable shell (says by how many
  //    metres), or no branch within the joint limits (names the joint and the
  //    violation of the candidate closest to the limits).
  absl::StatusOr<IkSolutions> Inverse(const Eigen::Isometry3d& X_base_tool,
                                      const IkOptions& options = {}) const;

  // The solution nearest to `current` (weighted joint distance); `current`
  // also resolves singularities (overrides options.reference).
  absl::StatusOr<geometry::Joints> InverseNearest(
      const Eigen::Isometry3d& X_base_tool, const geometry::Joints& current,
      IkOptions options = {},
      const JointWeights& weights = kUniformWeights) const;

  // OK if Inverse finds a solution, else its error.
  absl::Status CheckReachable(const Eigen::Isometry3d& X_base_tool,
                              const IkOptions& options = {}) const;

  // OK if every joint is finite and within its limits; otherwise OutOfRange
  // (InvalidArgument for non-finite) naming each offending joint.
  absl::Status CheckJointLimits(const geometry::Joints& q) const;

  // Analytic geometric Jacobian of the tool point (see Jacobian above).
  absl::StatusOr<Jacobian> GeometricJacobian(
      const geometry::Joints& q, const Eigen::Isometry3d& X_flange_tool =
                                     Eigen::Isometry3d::Identity()) const;

  // Lower bound on the time of any joint motion from `from` to `to`: every
  // joint at its max speed, max_i |to_i - from_i| / v_max_i (s).
  absl::StatusOr<double> MinimumMotionTime(const geometry::Joints& from,
                                           const geometry::Joints& to) const;

 private:
  explicit Kr210Kinematics(const Kr210Parameters& p) : p_(p) {}

  Kr210Parameters p_;
};

// sqrt(sum_i w_i (a_i - b_i)^2), rad.
double WeightedJointDistance(const geometry::Joints& a,
                             const geometry::Joints& b,
                             const JointWeights& weights = kUniformWeights);

// The candidate with the smallest WeightedJointDistance to `current`
// (the first on ties). InvalidArgument if `candidates` is empty or a weight
// is negative or not finite.
absl::StatusOr<geometry::Joints> Nearest(
    const std::vector<geometry::Joints>& candidates,
    const geometry::Joints& current,
    const JointWeights& weights = kUniformWeights);

}  // namespace visforce::kinematics

#endif  // VISFORCE_LIBS_KINEMATICS_KR210_H_
