#include "libs/trajectory/joint_trajectory.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <random>
#include <vector>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "libs/kinematics/kr210.h"

namespace visforce::trajectory {
namespace {

using Eigen::VectorXd;
using ::testing::HasSubstr;

constexpr double kDeg = kinematics::kDegToRad;

VectorXd Vec(std::initializer_list<double> v) {
  VectorXd out(static_cast<Eigen::Index>(v.size()));
  int i = 0;
  for (double x : v) out(i++) = x;
  return out;
}

JointLimits Limits(std::initializer_list<double> v,
                   std::initializer_list<double> a) {
  JointLimits l;
  l.max_velocity_rad_s = Vec(v);
  l.max_acceleration_rad_s2 = Vec(a);
  return l;
}

TEST(JointTrajectoryTest, HandComputedTrapezoid) {
  // d = (1, 0.5) rad, v = (1, 0.25) rad/s, a = (2, 2) rad/s^2:
  // V = min(1/1, 0.25/0.5) = 0.5 /s (joint 1), A = min(2/1, 2/0.5) = 2 /s^2
  // (joint 0). V^2 < A: ramp V/A = 0.25 s, T = 1/V + V/A = 2.25 s.
  // Joint 0: 0.25 s at 2 rad/s^2 up to 0.5 rad/s (0.0625 rad), 1.75 s at
  // 0.5 rad/s (0.875 rad), 0.25 s down (0.0625 rad): 1 rad.
  auto t = JointTrajectory::Plan({Vec({0, 0}), Vec({1, 0.5})},
                                 Limits({1, 0.25}, {2, 2}));
  ASSERT_TRUE(t.ok()) << t.status();
  EXPECT_NEAR(t->duration_s(), 2.25, 1e-12);
  ASSERT_EQ(t->segments().size(), 1u);
  const Segment& seg = t->segments()[0];
  EXPECT_NEAR(seg.ramp_time_s, 0.25, 1e-12);
  EXPECT_EQ(seg.velocity_limiting_joint, 1);
  EXPECT_EQ(seg.acceleration_limiting_joint, 0);

  // During the ramp: s = 0.5 A t^2 at t = 0.125: 0.015625.
  JointState s = t->Evaluate(0.125);
  EXPECT_NEAR(s.position_rad(0), 0.015625, 1e-12);
  EXPECT_NEAR(s.position_rad(1), 0.0078125, 1e-12);
  EXPECT_NEAR(s.velocity_rad_s(0), 0.25, 1e-12);
  EXPECT_NEAR(s.acceleration_rad_s2(0), 2.0, 1e-12);
  EXPECT_NEAR(s.acceleration_rad_s2(1), 1.0, 1e-12);
  // Cruise, at the middle: half way, both joints at their cruise speed.
  s = t->Evaluate(1.125);
  EXPECT_NEAR(s.position_rad(0), 0.5, 1e-12);
  EXPECT_NEAR(s.position_rad(1), 0.25, 1e-12);
  EXPECT_NEAR(s.velocity_rad_s(0), 0.5, 1e-12);
  EXPECT_NEAR(s.velocity_rad_s(1), 0.25, 1e-12);  // = its limit
  EXPECT_EQ(s.acceleration_rad_s2(0), 0.0);
  // Braking: 0.125 s before the end, mirror of the ramp.
  s = t->Evaluate(2.125);
  EXPECT_NEAR(s.position_rad(0), 1 - 0.015625, 1e-12);
  EXPECT_NEAR(s.velocity_rad_s(0), 0.25, 1e-12);
  EXPECT_NEAR(s.acceleration_rad_s2(0), -2.0, 1e-12);
  // Ends exactly, at rest; clamped outside [0, T].
  s = t->Evaluate(10);
  EXPECT_EQ(s.time_s, t->duration_s());
  EXPECT_EQ(s.position_rad, Vec({1, 0.5}));
  EXPECT_EQ(s.velocity_rad_s, Vec({0, 0}));
  s = t->Evaluate(-1);
  EXPECT_EQ(s.position_rad, Vec({0, 0}));
}

TEST(JointTrajectoryTest, HandComputedTriangle) {
  // d = 0.5 rad, v = 2 rad/s, a = 2 rad/s^2: V = 4, A = 4, V^2 >= A, so no
  // cruise: T = 2 / sqrt(A) = 1 s, peak 0.5 * sqrt(4) = 1 rad/s at 0.5 s.
  auto t = JointTrajectory::Plan({Vec({0.2}), Vec({-0.3})}, Limits({2}, {2}));
  ASSERT_TRUE(t.ok()) << t.status();
  EXPECT_NEAR(t->duration_s(), 1.0, 1e-12);
  EXPECT_EQ(t->segments()[0].velocity_limiting_joint, -1);
  EXPECT_EQ(t->segments()[0].acceleration_limiting_joint, 0);
  const JointState mid = t->Evaluate(0.5);
  EXPECT_NEAR(mid.position_rad(0), -0.05, 1e-12);
  EXPECT_NEAR(mid.velocity_rad_s(0), -1.0, 1e-12);
}

TEST(JointTrajectoryTest, Kr210HandComputedDuration) {
  // A1 by 90 deg at speed fraction 0.2: v = 24.6 deg/s, a = 2.5 * 24.6 =
  // 61.5 deg/s^2, ramp 0.4 s; T = 90 / 24.6 + 0.4 = 4.058537 s. A6 moves
  // 30 deg alongside and is not limiting.
  auto limits = Kr210Limits(kinematics::Kr210Parameters(), 0.2);
  ASSERT_TRUE(limits.ok()) << limits.status();
  EXPECT_NEAR(limits->max_velocity_rad_s(0), 24.6 * kDeg, 1e-12);
  EXPECT_NEAR(limits->max_acceleration_rad_s2(0), 61.5 * kDeg, 1e-12);
  EXPECT_NEAR(limits->max_velocity_rad_s(5), 0.2 * 219 * kDeg, 1e-12);
  EXPECT_NEAR(limits->lower_rad(1), -140 * kDeg, 1e-12);
  EXPECT_NEAR(limits->upper_rad(2), 155 * kDeg, 1e-12);
  const VectorXd home = Vec({0, -90 * kDeg, 90 * kDeg, 0, 0, 0});
  VectorXd to = home;
  to(0) += 90 * kDeg;
  to(5) += 30 * kDeg;
  auto t = JointTrajectory::Plan({home, to}, *limits);
  ASSERT_TRUE(t.ok()) << t.status();
  EXPECT_NEAR(t->duration_s(), 90.0 / 24.6 + 0.4, 1e-9);
  EXPECT_EQ(t->segments()[0].velocity_limiting_joint, 0);
  // Never below the every-joint-at-full-speed bound of the kinematics.
  auto kin = kinematics::Kr210Kinematics::Create();
  ASSERT_TRUE(kin.ok());
  geometry::Joints a{}, b{};
  for (int i = 0; i < 6; ++i) a[i] = home(i), b[i] = to(i);
  auto bound = kin->MinimumMotionTime(a, b);
  ASSERT_TRUE(bound.ok());
  EXPECT_GT(t->duration_s(), *bound / 0.2);
}

// Random KR210 waypoints, sampled at the RSI cycle: nothing exceeds a limit,
// in the returned derivatives or in finite differences of the samples.
TEST(JointTrajectoryTest, Kr210RandomWaypointsStayWithinLimits) {
  const kinematics::Kr210Parameters p;
  std::mt19937 rng(7);
  int checked_samples = 0;
  double worst_v_ratio = 0, worst_a_ratio = 0, worst_fd_v = 0, worst_fd_a = 0;
  for (double fraction : {0.05, 0.2, 1.0}) {
    auto limits = Kr210Limits(p, fraction);
    ASSERT_TRUE(limits.ok());
    std::vector<VectorXd> wps;
    for (int k = 0; k < 5; ++k) {
      VectorXd q(6);
      for (int i = 0; i < 6; ++i) {
        std::uniform_real_distribution<double> u(limits->lower_rad(i),
                                                 limits->upper_rad(i));
        q(i) = u(rng);
      }
      wps.push_back(q);
    }
    // A short move (triangular profile) and a repeated waypoint.
    wps.push_back(wps.back() + VectorXd::Constant(6, 1e-3).cwiseMin(
                                   limits->upper_rad - wps.back()));
    wps.push_back(wps.back());
    auto t = JointTrajectory::Plan(wps, *limits);
    ASSERT_TRUE(t.ok()) << t.status();
    const double dt = 0.004;
    auto samples = t->Sample(dt);
    ASSERT_TRUE(samples.ok()) << samples.status();
    ASSERT_GE(samples->size(), 2u);
    EXPECT_EQ(samples->front().position_rad, wps.front());
    EXPECT_EQ(samples->back().position_rad, wps.back());
    EXPECT_EQ(samples->back().time_s, t->duration_s());
    EXPECT_EQ(samples->back().velocity_rad_s, VectorXd::Zero(6));
    for (size_t k = 0; k < samples->size(); ++k) {
      const JointState& s = (*samples)[k];
      for (int i = 0; i < 6; ++i) {
        const double vmax = limits->max_velocity_rad_s(i);
        const double amax = limits->max_acceleration_rad_s2(i);
        worst_v_ratio =
            std::max(worst_v_ratio, std::abs(s.velocity_rad_s(i)) / vmax);
        worst_a_ratio =
            std::max(worst_a_ratio, std::abs(s.acceleration_rad_s2(i)) / amax);
        EXPECT_GE(s.position_rad(i), limits->lower_rad(i));
        EXPECT_LE(s.position_rad(i), limits->upper_rad(i));
        if (k == 0) continue;
        const JointState& prev = (*samples)[k - 1];
        const double h = s.time_s - prev.time_s;
        ASSERT_GT(h, 0);
        ASSERT_LE(h, dt * (1 + 1e-9));
        // Mean velocity and mean acceleration over the interval.
        const double fd_v =
            std::abs(s.position_rad(i) - prev.position_rad(i)) / h;
        const double fd_a =
            std::abs(s.velocity_rad_s(i) - prev.velocity_rad_s(i)) / h;
        worst_fd_v = std::max(worst_fd_v, fd_v / vmax);
        worst_fd_a = std::max(worst_fd_a, fd_a / amax);
      }
      ++checked_samples;
    }
    // Waypoints are reached exactly, at rest.
    for (int k = 0; k < static_cast<int>(wps.size()); ++k) {
      const JointState w = t->Evaluate(t->WaypointTime(k));
      EXPECT_LT((w.position_rad - wps[k]).cwiseAbs().maxCoeff(), 1e-12) << k;
      EXPECT_LT(w.velocity_rad_s.cwiseAbs().maxCoeff(), 1e-12) << k;
    }
    // Time-optimal: in each moving segment some joint reaches its velocity
    // limit (trapezoid) or its acceleration limit (triangle).
    for (const Segment& seg : t->segments()) {
      if (seg.duration_s == 0) continue;
      const JointState mid = t->Evaluate(seg.start_time_s + seg.duration_s / 2);
      const JointState ramp =
          t->Evaluate(seg.start_time_s + seg.ramp_time_s / 2);
      if (seg.velocity_limiting_joint >= 0) {
        const int j = seg.velocity_limiting_joint;
        EXPECT_NEAR(std::abs(mid.velocity_rad_s(j)),
                    limits->max_velocity_rad_s(j), 1e-9);
      }
      const int j = seg.acceleration_limiting_joint;
      EXPECT_NEAR(std::abs(ramp.acceleration_rad_s2(j)),
                  limits->max_acceleration_rad_s2(j), 1e-9);
    }
  }
  std::printf(
      "%d samples: max |v|/vmax %.12f, max |a|/amax %.12f, finite-difference "
      "|v|/vmax %.12f, |a|/amax %.12f\n",
      checked_samples, worst_v_ratio, worst_a_ratio, worst_fd_v, worst_fd_a);
  EXPECT_LE(worst_v_ratio, 1 + 1e-12);
  EXPECT_LE(worst_a_ratio, 1 + 1e-12);
  EXPECT_LE(worst_fd_v, 1 + 1e-9);
  EXPECT_LE(worst_fd_a, 1 + 1e-9);
  EXPECT_GT(worst_v_ratio, 0.999);  // the limits are actually used
  EXPECT_GT(worst_a_ratio, 0.999);
}

TEST(JointTrajectoryTest, JointsStartAndStopTogether) {
  // Every moving joint is in motion for exactly the same interval: the path
  // is the straight joint-space line, velocities proportional to d_i.
  auto limits = Kr210Limits(kinematics::Kr210Parameters(), 0.5);
  ASSERT_TRUE(limits.ok());
  const VectorXd a = Vec({0.1, -1.2, 1.0, 0.3, 0.5, -0.2});
  const VectorXd b = Vec({-0.4, -1.0, 1.3, 1.5, -0.1, 2.0});
  auto t = JointTrajectory::Plan({a, b}, *limits);
  ASSERT_TRUE(t.ok());
  auto samples = t->Sample(0.01);
  ASSERT_TRUE(samples.ok());
  const VectorXd d = b - a;
  for (size_t k = 1; k + 1 < samples->size(); ++k) {
    const JointState& s = (*samples)[k];
    const double rate = s.velocity_rad_s(0) / d(0);
    EXPECT_GT(rate, 0) << "t = " << s.time_s;
    for (int i = 1; i < 6; ++i) {
      EXPECT_NEAR(s.velocity_rad_s(i), rate * d(i), 1e-12);
      // On the line: q - a parallel to d.
      EXPECT_NEAR(s.position_rad(i) - a(i),
                  (s.position_rad(0) - a(0)) / d(0) * d(i), 1e-12);
    }
  }
}

TEST(JointTrajectoryTest, SampleTimesAndCounts) {
  // T = 1 s exactly (triangle of HandComputedTriangle); every 0.25 s gives
  // 0, 0.25, 0.5, 0.75, 1; every 0.3 s gives 0, 0.3, 0.6, 0.9, 1.
  auto t = JointTrajectory::Plan({Vec({0}), Vec({0.5})}, Limits({2}, {2}));
  ASSERT_TRUE(t.ok());
  auto s = t->Sample(0.25);
  ASSERT_TRUE(s.ok());
  ASSERT_EQ(s->size(), 5u);
  EXPECT_NEAR((*s)[3].time_s, 0.75, 1e-15);
  s = t->Sample(0.3);
  ASSERT_TRUE(s.ok());
  ASSERT_EQ(s->size(), 5u);
  EXPECT_NEAR((*s)[3].time_s, 0.9, 1e-15);
  EXPECT_EQ((*s)[4].time_s, 1.0);
  EXPECT_EQ((*s)[4].position_rad(0), 0.5);
  // Too many samples.
  auto many = t->Sample(1e-7, 1000);
  EXPECT_EQ(many.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(many.status().message()), HasSubstr("samples"));
  for (double bad : {0.0, -0.1, std::nan("")}) {
    EXPECT_EQ(t->Sample(bad).status().code(),
              absl::StatusCode::kInvalidArgument);
  }
}

TEST(JointTrajectoryTest, StationaryWaypoints) {
  // Identical waypoints: zero duration, one sample at the last waypoint.
  auto t = JointTrajectory::Plan({Vec({0.3, 0.1}), Vec({0.3, 0.1})},
                                 Limits({1, 1}, {1, 1}));
  ASSERT_TRUE(t.ok()) << t.status();
  EXPECT_EQ(t->duration_s(), 0);
  auto s = t->Sample(0.01);
  ASSERT_TRUE(s.ok());
  ASSERT_EQ(s->size(), 1u);
  EXPECT_EQ((*s)[0].position_rad, Vec({0.3, 0.1}));
  // A repeated waypoint inside a path adds nothing and keeps positions
  // continuous across it.
  auto u = JointTrajectory::Plan(
      {Vec({0, 0}), Vec({1, 0}), Vec({1, 0}), Vec({1, 1})},
      Limits({1, 1}, {1, 1}));
  ASSERT_TRUE(u.ok());
  // Each moving segment: 1 rad at 1 rad/s, 1 rad/s^2: V^2 = A, triangle,
  // T = 2 s.
  EXPECT_NEAR(u->duration_s(), 4.0, 1e-12);
  EXPECT_EQ(u->segments()[1].duration_s, 0);
  EXPECT_EQ(u->Evaluate(2.0).position_rad, Vec({1, 0}));
  EXPECT_NEAR(u->WaypointTime(3), 4.0, 1e-12);
}

TEST(JointTrajectoryTest, BadInputsNameTheProblem) {
  const JointLimits good = Limits({1, 1}, {1, 1});
  auto expect_error = [](const absl::StatusOr<JointTrajectory>& t,
                         const std::string& text) {
    ASSERT_FALSE(t.ok()) << text;
    EXPECT_EQ(t.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_THAT(std::string(t.status().message()), HasSubstr(text));
  };
  expect_error(JointTrajectory::Plan({Vec({0, 0})}, good), "need at least 2");
  expect_error(
      JointTrajectory::Plan({Vec({0, 0}), Vec({0, std::nan("")})}, good),
      "waypoints[1][joint 1]: NaN or infinite");
  expect_error(
      JointTrajectory::Plan(
          {Vec({0, 0}), Vec({std::numeric_limits<double>::infinity(), 0})},
          good),
      "waypoints[1][joint 0]: NaN or infinite");
  expect_error(JointTrajectory::Plan({Vec({0, 0}), Vec({0, 0, 0})}, good),
               "waypoints[1]: 3 values, the limits have 2 joints");
  expect_error(
      JointTrajectory::Plan({Vec({0, 0}), Vec({1, 1})}, Limits({1, 0}, {1, 1})),
      "max_velocity_rad_s[joint 1] = 0: must be positive");
  expect_error(JointTrajectory::Plan({Vec({0, 0}), Vec({1, 1})},
                                     Limits({1, 1}, {-2, 1})),
               "max_acceleration_rad_s2[joint 0] = -2");
  expect_error(JointTrajectory::Plan({Vec({0, 0}), Vec({1, 1})},
                                     Limits({1, 1}, {std::nan(""), 1})),
               "max_acceleration_rad_s2[joint 0] = nan");
  expect_error(
      JointTrajectory::Plan({Vec({0, 0}), Vec({1, 1})}, Limits({1, 1}, {1})),
      "max_acceleration_rad_s2 has 1 values for 2 joints");
  expect_error(JointTrajectory::Plan({Vec({}), Vec({})}, Limits({}, {})),
               "at least 1 joint");
  JointLimits boxed = good;
  boxed.lower_rad = Vec({-1, -1});
  boxed.upper_rad = Vec({1, 0.5});
  expect_error(JointTrajectory::Plan({Vec({0, 0}), Vec({0.2, 0.7})}, boxed),
               "waypoints[1][joint 1]: 0.7 rad is 0.2 rad above its upper "
               "limit 0.5 rad");
  expect_error(JointTrajectory::Plan({Vec({-1.5, 0}), Vec({0.2, 0.1})}, boxed),
               "waypoints[0][joint 0]: -1.5 rad is 0.5 rad below its lower");
  // On the limit (within rounding) is fine.
  EXPECT_TRUE(
      JointTrajectory::Plan({Vec({-1 - 1e-12, 0}), Vec({1, 0.5})}, boxed).ok());
  JointLimits inverted = boxed;
  inverted.lower_rad = Vec({-1, 1});
  expect_error(JointTrajectory::Plan({Vec({0, 0}), Vec({0, 0})}, inverted),
               "position limits of joint 1");
  JointLimits half = good;
  half.lower_rad = Vec({-1, -1});
  expect_error(JointTrajectory::Plan({Vec({0, 0}), Vec({0, 0})}, half),
               "give both or neither");
}

TEST(JointTrajectoryTest, Kr210LimitsRefusesBadFractions) {
  const kinematics::Kr210Parameters p;
  for (double f : {0.0, -0.1, 1.5, std::nan("")}) {
    auto l = Kr210Limits(p, f);
    ASSERT_FALSE(l.ok()) << f;
    EXPECT_EQ(l.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_THAT(std::string(l.status().message()), HasSubstr("speed_fraction"));
  }
  EXPECT_THAT(std::string(Kr210Limits(p, 1.5).status().message()),
              HasSubstr("speed_fraction: 1.5 is outside (0, 1]"));
  EXPECT_TRUE(Kr210Limits(p, 1.0).ok());
  auto l = Kr210Limits(p, 0.5, 0.0);
  EXPECT_EQ(l.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(l.status().message()),
              HasSubstr("acceleration_per_speed"));
}

}  // namespace
}  // namespace visforce::trajectory
