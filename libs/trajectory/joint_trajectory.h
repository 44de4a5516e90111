// Time-parameterised joint-space trajectories through joint waypoints under
// per-joint velocity and acceleration limits.
//
// Each segment (waypoint k -> k+1) is a straight line in joint space,
//   q(t) = (1 - s(t)) q_k + s(t) q_k+1,   s: 0 -> 1,
// with a trapezoidal (or, for short moves, triangular) profile on s. Every
// joint therefore starts, reaches its peak speed, and stops at the same
// instants (synchronized, like a KUKA PTP motion), and the path stays on the
// line, so a trajectory between waypoints inside the joint box stays inside
// it. The profile is the time-optimal one for that line:
//   d_i = q_k+1,i - q_k,i,   V = min_i v_i / |d_i|,   A = min_i a_i / |d_i|
//   V^2 >= A (no cruise):  T = 2 / sqrt(A),        peak ds/dt = sqrt(A)
//   otherwise:             T = 1 / V + V / A,      ramp time V / A
// so |dq_i/dt| = |d_i| ds/dt <= v_i and |d2q_i/dt2| = |d_i| |s''| <= a_i,
// with equality for the limiting joint. The robot stops at every waypoint
// (velocity 0 there); the approach planner needs exactly that (it stops at
// the stand-off before the guided segment).
#ifndef VISFORCE_LIBS_TRAJECTORY_JOINT_TRAJECTORY_H_
#define VISFORCE_LIBS_TRAJECTORY_JOINT_TRAJECTORY_H_

#include <Eigen/Core>
#include <cstddef>
#include <vector>

#include "absl/status/statusor.h"
#include "libs/kinematics/kr210.h"

namespace visforce::trajectory {

// Limits of an n-joint robot, radians and seconds.
struct JointLimits {
  // Per joint, > 0 and finite.
  Eigen::VectorXd max_velocity_rad_s;
  Eigen::VectorXd max_acceleration_rad_s2;
  // Optional position box: both empty (unbounded) or both of size n with
  // lower <= upper. Waypoints outside it by more than kLimitSlackRad are
  // refused.
  Eigen::VectorXd lower_rad;
  Eigen::VectorXd upper_rad;
};

// Rounding at a position limit (e.g. an IK solution on the limit).
inline constexpr double kLimitSlackRad = 1e-9;

// Default KR210 acceleration limit per unit of max joint speed, 1/s: each
// joint reaches its max speed in 0.4 s. KUKA publishes no joint
// accelerations; the controller's own ramps with a heavy payload take
// ~0.3-0.5 s to full speed, so this is conservative for a 30 kg workpiece
// on a 210 kg robot. Tune against $ACC_AXIS of the real controller.
inline constexpr double kDefaultAccelerationPerSpeed = 2.5;

// Slowest speed fraction planned: 1% of the data-sheet speeds still moves
// a joint its whole range within minutes, not for ever (1e-300 planned
// 4.7e297 s and held the robot).
inline constexpr double kMinSpeedFraction = 0.01;

// KR210 limits from the kinematics parameters: max speeds (data sheet) and
// max accelerations (acceleration_per_speed x max speed), both scaled by
// speed_fraction in [kMinSpeedFraction, 1]; the joint ranges as the
// position box. InvalidArgument naming the argument if speed_fraction is
// outside [kMinSpeedFraction, 1]
// or acceleration_per_speed is not positive and finite.
absl::StatusOr<JointLimits> Kr210Limits(
    const kinematics::Kr210Parameters& parameters, double speed_fraction,
    double acceleration_per_speed = kDefaultAccelerationPerSpeed);

// Position, velocity and acceleration of every joint at one time.
struct JointState {
  double time_s = 0;                    // from the trajectory start
  Eigen::VectorXd position_rad;         // q
  Eigen::VectorXd velocity_rad_s;       // dq/dt
  Eigen::VectorXd acceleration_rad_s2;  // d2q/dt2
};

// Timing of one segment (waypoint k -> k+1).
struct Segment {
  double start_time_s = 0;
  double duration_s = 0;  // 0 for a segment that does not move
  // Length of the acceleration ramp (= deceleration ramp), s. Equal to
  // duration_s / 2 for a triangular profile.
  double ramp_time_s = 0;
  // Peak ds/dt (1/s) and |d2s/dt2| (1/s^2) of the path parameter.
  double peak_rate_per_s = 0;
  double rate_acceleration_per_s2 = 0;
  // The joints whose velocity / acceleration limit sets the profile; -1 for
  // a segment that does not move. With a triangular profile the velocity
  // limit is not reached and velocity_limiting_joint is -1.
  int velocity_limiting_joint = -1;
  int acceleration_limiting_joint = -1;
};

inline constexpr std::size_t kDefaultMaxSamples = 1000000;

class JointTrajectory {
 public:
  // At least 2 waypoints, each of the limits' size, finite, within the
  // position box if there is one; limits as documented above. Joints that
  // move by at most 1e-12 rad in a segment do not constrain its timing.
  // Errors are InvalidArgument naming the waypoint and joint
  // ("waypoints[2][joint 4]: 3.2 rad is 0.1 rad above its upper limit").
  static absl::StatusOr<JointTrajectory> Plan(
      const std::vector<Eigen::VectorXd>& waypoints, const JointLimits& limits);

  int num_joints() const { return static_cast<int>(waypoints_[0].size()); }
  double duration_s() const { return duration_s_; }
  const std::vector<Eigen::VectorXd>& waypoints() const { return waypoints_; }
  const std::vector<Segment>& segments() const { return segments_; }
  // Time at which waypoint k is reached (0 for the first).
  double WaypointTime(int k) const;

  // The state at time_s, clamped to [0, duration_s]. At the start and end
  // the positions are exactly the first / last waypoint (the last one for a
  // trajectory of zero duration); at every waypoint the velocity is 0.
  JointState Evaluate(double time_s) const;

  // States at 0, period, 2 period, ... and a last one exactly at duration_s
  // (the last interval is at most one period). One state for a trajectory
  // of zero duration. InvalidArgument if period_s is not positive and
  // finite or more than max_samples states would be needed.
  absl::StatusOr<std::vector<JointState>> Sample(
      double period_s, std::size_t max_samples = kDefaultMaxSamples) const;

 private:
  JointTrajectory() = default;

  std::vector<Eigen::VectorXd> waypoints_;
  std::vector<Segment> segments_;
  double duration_s_ = 0;
};

}  // namespace visforce::trajectory

#endif  // VISFORCE_LIBS_TRAJECTORY_JOINT_TRAJECTORY_H_
