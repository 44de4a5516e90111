#include "libs/trajectory/joint_trajectory.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/string_view.h"

namespace visforce::trajectory {
namespace {

// A joint moving less than this in a segment does not constrain its timing
// (v_i / |d_i| would overflow for a denormal d_i).
constexpr double kStationaryRad = 1e-12;

absl::Status CheckPositiveVector(const Eigen::VectorXd& v, int n,
                                 absl::string_view name) {
  if (v.size() != n) {
    return absl::InvalidArgumentError(
        absl::StrFormat("%s has %d values for %d joints", name, v.size(), n));
  }
  for (int i = 0; i < n; ++i) {
    if (!std::isfinite(v(i)) || !(v(i) > 0)) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "%s[joint %d] = %g: must be positive and finite", name, i, v(i)));
    }
  }
  return absl::OkStatus();
}

absl::Status CheckLimits(const JointLimits& limits) {
  const int n = static_cast<int>(limits.max_velocity_rad_s.size());
  if (n < 1) {
    return absl::InvalidArgumentError(
        "max_velocity_rad_s is empty: the limits must cover at least 1 joint");
  }
  if (absl::Status s = CheckPositiveVector(limits.max_velocity_rad_s, n,
                                           "max_velocity_rad_s");
      !s.ok()) {
    return s;
  }
  if (absl::Status s = CheckPositiveVector(limits.max_acceleration_rad_s2, n,
                                           "max_acceleration_rad_s2");
      !s.ok()) {
    return s;
  }
  const bool has_lower = limits.lower_rad.size() > 0;
  const bool has_upper = limits.upper_rad.size() > 0;
  if (!has_lower && !has_upper) return absl::OkStatus();
  if (limits.lower_rad.size() != n || limits.upper_rad.size() != n) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "lower_rad / upper_rad have %d / %d values for %d joints (give both "
        "or neither)",
        limits.lower_rad.size(), limits.upper_rad.size(), n));
  }
  for (int i = 0; i < n; ++i) {
    const double lo = limits.lower_rad(i), hi = limits.upper_rad(i);
    if (!std::isfinite(lo) || !std::isfinite(hi) || !(lo <= hi)) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "position limits of joint %d: [%g, %g] rad is not a finite, "
          "non-empty interval",
          i, lo, hi));
    }
  }
  return absl::OkStatus();
}

absl::Status CheckWaypoints(const std::vector<Eigen::VectorXd>& waypoints,
                            const JointLimits& limits) {
  const int n = static_cast<int>(limits.max_velocity_rad_s.size());
  if (waypoints.size() < 2) {
    return absl::InvalidArgumentError(absl::StrCat(
        "waypoints: ", waypoints.size(), " given, need at least 2"));
  }
  const bool boxed = limits.lower_rad.size() == n;
  for (size_t k = 0; k < waypoints.size(); ++k) {
    const Eigen::VectorXd& q = waypoints[k];
    if (q.size() != n) {
      return absl::InvalidArgumentError(
          absl::StrFormat("waypoints[%d]: %d values, the limits have %d joints",
                          k, q.size(), n));
    }
    for (int i = 0; i < n; ++i) {
      if (!std::isfinite(q(i))) {
        return absl::InvalidArgumentError(
            absl::StrFormat("waypoints[%d][joint %d]: NaN or infinite", k, i));
      }
      if (!boxed) continue;
      const double lo = limits.lower_rad(i), hi = limits.upper_rad(i);
      if (q(i) < lo - kLimitSlackRad) {
        return absl::InvalidArgumentError(absl::StrFormat(
            "waypoints[%d][joint %d]: %.6g rad is %.3g rad below its lower "
            "limit %.6g rad",
            k, i, q(i), lo - q(i), lo));
      }
      if (q(i) > hi + kLimitSlackRad) {
        return absl::InvalidArgumentError(absl::StrFormat(
            "waypoints[%d][joint %d]: %.6g rad is %.3g rad above its upper "
            "limit %.6g rad",
            k, i, q(i), q(i) - hi, hi));
      }
    }
  }
  return absl::OkStatus();
}

// Time-optimal synchronized profile of one segment (see the header).
Segment TimeSegment(const Eigen::VectorXd& from, const Eigen::VectorXd& to,
                    const JointLimits& limits, double start_time_s) {
  Segment seg;
  seg.start_time_s = start_time_s;
  double V = std::numeric_limits<double>::infinity();
  double A = std::numeric_limits<double>::infinity();
  int v_joint = -1, a_joint = -1;
  for (int i = 0; i < from.size(); ++i) {
    const double d = std::abs(to(i) - from(i));
    if (d <= kStationaryRad) continue;
    const double vi = limits.max_velocity_rad_s(i) / d;
    const double ai = limits.max_acceleration_rad_s2(i) / d;
    if (vi < V) {
      V = vi;
      v_joint = i;
    }
    if (ai < A) {
      A = ai;
      a_joint = i;
    }
  }
  if (v_joint < 0) return seg;  // nothing moves
  seg.rate_acceleration_per_s2 = A;
  seg.acceleration_limiting_joint = a_joint;
  if (V * V >= A) {
    // Triangular: accelerate over half the line, decelerate over the rest.
    seg.ramp_time_s = 1.0 / std::sqrt(A);
    seg.peak_rate_per_s = A * seg.ramp_time_s;
    seg.duration_s = 2 * seg.ramp_time_s;
  } else {
    seg.ramp_time_s = V / A;
    seg.peak_rate_per_s = V;
    seg.duration_s = 1.0 / V + V / A;
    seg.velocity_limiting_joint = v_joint;
  }
  return seg;
}

}  // namespace

absl::StatusOr<JointLimits> Kr210Limits(
    const kinematics::Kr210Parameters& parameters, double speed_fraction,
    double acceleration_per_speed) {
  if (!std::isfinite(speed_fraction) || !(speed_fraction > 0) ||
      speed_fraction > 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("speed_fraction: ", speed_fraction, " is outside (0, 1]"));
  }
  if (!std::isfinite(acceleration_per_speed) || !(acceleration_per_speed > 0)) {
    return absl::InvalidArgumentError(
        absl::StrCat("acceleration_per_speed: ", acceleration_per_speed,
                     " 1/s must be positive and finite"));
  }
  JointLimits out;
  const int n = geometry::kNumJoints;
  out.max_velocity_rad_s.resize(n);
  out.max_acceleration_rad_s2.resize(n);
  out.lower_rad.resize(n);
  out.upper_rad.resize(n);
  for (int i = 0; i < n; ++i) {
    const kinematics::JointLimit& l = parameters.limits[i];
    out.max_velocity_rad_s(i) = speed_fraction * l.max_speed_rad_s;
    out.max_acceleration_rad_s2(i) =
        speed_fraction * acceleration_per_speed * l.max_speed_rad_s;
    out.lower_rad(i) = l.lower_rad;
    out.upper_rad(i) = l.upper_rad;
  }
  if (absl::Status s = CheckLimits(out); !s.ok()) return s;
  return out;
}

absl::StatusOr<JointTrajectory> JointTrajectory::Plan(
    const std::vector<Eigen::VectorXd>& waypoints, const JointLimits& limits) {
  if (absl::Status s = CheckLimits(limits); !s.ok()) return s;
  if (absl::Status s = CheckWaypoints(waypoints, limits); !s.ok()) return s;
  JointTrajectory t;
  t.waypoints_ = waypoints;
  double time = 0;
  for (size_t k = 0; k + 1 < waypoints.size(); ++k) {
    t.segments_.push_back(
        TimeSegment(waypoints[k], waypoints[k + 1], limits, time));
    time += t.segments_.back().duration_s;
  }
  t.duration_s_ = time;
  return t;
}

double JointTrajectory::WaypointTime(int k) const {
  if (k <= 0) return 0;
  if (k >= static_cast<int>(segments_.size())) return duration_s_;
  return segments_[k].start_time_s;
}

JointState JointTrajectory::Evaluate(double time_s) const {
  const int n = num_joints();
  JointState state;
  state.time_s =
      std::clamp(std::isnan(time_s) ? 0.0 : time_s, 0.0, duration_s_);
  state.velocity_rad_s = Eigen::VectorXd::Zero(n);
  state.acceleration_rad_s2 = Eigen::VectorXd::Zero(n);
  // The end first: a trajectory of zero duration is at its last waypoint.
  if (state.time_s >= duration_s_) {
    state.position_rad = waypoints_.back();
    return state;
  }
  if (state.time_s <= 0) {
    state.position_rad = waypoints_.front();
    return state;
  }
  // The last segment starting at or before t (zero-length segments at t are
  // passed over, so positions stay continuous).
  const auto it = std::upper_bound(
      segments_.begin(), segments_.end(), state.time_s,
      [](double t, const Segment& s) { return t < s.start_time_s; });
  const size_t k = static_cast<size_t>(it - segments_.begin()) - 1;
  const Segment& seg = segments_[k];
  const Eigen::VectorXd& q0 = waypoints_[k];
  const Eigen::VectorXd& q1 = waypoints_[k + 1];
  const double tau = state.time_s - seg.start_time_s;
  if (seg.duration_s <= 0 || tau >= seg.duration_s) {
    state.position_rad = q1;
    return state;
  }
  const double A = seg.rate_acceleration_per_s2;
  const double ta = seg.ramp_time_s;
  double s = 0, sd = 0, sdd = 0;
  if (tau < ta) {
    s = 0.5 * A * tau * tau;
    sd = A * tau;
    sdd = A;
  } else if (tau <= seg.duration_s - ta) {
    s = 0.5 * A * ta * ta + seg.peak_rate_per_s * (tau - ta);
    sd = seg.peak_rate_per_s;
  } else {
    const double r = seg.duration_s - tau;
    s = 1 - 0.5 * A * r * r;
    sd = A * r;
    sdd = -A;
  }
  s = std::clamp(s, 0.0, 1.0);
  // Convex combination: exact at s = 0 and s = 1, inside the joint box.
  state.position_rad = (1 - s) * q0 + s * q1;
  state.velocity_rad_s = sd * (q1 - q0);
  state.acceleration_rad_s2 = sdd * (q1 - q0);
  return state;
}

absl::StatusOr<std::vector<JointState>> JointTrajectory::Sample(
    double period_s, std::size_t max_samples) const {
  if (!std::isfinite(period_s) || !(period_s > 0)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "sample period ", period_s, " s: must be positive and finite"));
  }
  // Samples strictly before the end (a last one within 1e-9 period of the
  // end is replaced by the end itself), then the end.
  const double intervals = duration_s_ / period_s;
  const double needed = std::ceil(intervals - 1e-9) + 1;
  if (needed > static_cast<double>(max_samples)) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "sampling %.6g s every %.6g s needs %.0f samples, more than the "
        "maximum %d; use a longer period",
        duration_s_, period_s, needed, max_samples));
  }
  std::vector<JointState> out;
  out.reserve(static_cast<size_t>(needed));
  for (size_t k = 0;; ++k) {
    const double t = static_cast<double>(k) * period_s;
    if (t >= duration_s_ - 1e-9 * period_s) break;
    out.push_back(Evaluate(t));
  }
  out.push_back(Evaluate(duration_s_));
  return out;
}

}  // namespace visforce::trajectory
