#include "sim/devices/robot_controller.h"

#include <cmath>
#include <vector>

#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace visforce::sim::devices {
namespace {

using ::testing::HasSubstr;

constexpr double kDeg = kinematics::kPi / 180.0;

// KUKA HOME (0, -90, 90, 0, 0, 0) deg: flange at (1.765, 0, 1.784) m with
// the base orientation (libs/kinematics/kr210.h).
RobotModel HomeModel() {
  RobotModel m;
  for (double d : {0.0, -90.0, 90.0, 0.0, 0.0, 0.0}) {
    m.mutable_initial_joints()->add_positions(d * kDeg);
  }
  m.set_joint_stddev_rad(0);
  m.set_servo_time_constant_s(0.05);
  m.set_rsi_cycle_s(0.004);
  m.set_max_late_replies(5);
  return m;
}

drivers::rsi::SensorReply Reply(const RobotController& c,
                                const drivers::rsi::AxisVector& ak) {
  drivers::rsi::SensorReply r;
  r.ipoc = c.status().ipoc;
  r.axis_correction = ak;
  return r;
}

TEST(RobotControllerTest, TelegramReportsHomePoseWithTool) {
  RobotModel m = HomeModel();
  // Tool 0.1 m along the flange's +X (KUKA's tool direction), turned 90 deg
  // about flange Z.
  auto* tool = m.mutable_x_flange_tool();
  tool->mutable_position()->set_x(0.1);
  tool->mutable_orientation()->set_w(std::sqrt(0.5));
  tool->mutable_orientation()->set_z(std::sqrt(0.5));
  absl::StatusOr<RobotController> c = RobotController::Create(m, 7);
  ASSERT_TRUE(c.ok()) << c.status();
  drivers::rsi::RobotState t = c->Telegram();
  ASSERT_TRUE(t.actual_pose.has_value());
  EXPECT_NEAR(t.actual_pose->x, 1.765 + 0.1, 1e-9);
  EXPECT_NEAR(t.actual_pose->y, 0.0, 1e-9);
  EXPECT_NEAR(t.actual_pose->z, 1.784, 1e-9);
  EXPECT_NEAR(t.actual_pose->a, 90 * kDeg, 1e-9);
  EXPECT_NEAR(t.actual_pose->b, 0, 1e-9);
  EXPECT_NEAR(t.actual_pose->c, 0, 1e-9);
  ASSERT_TRUE(t.setpoint_pose.has_value());
  EXPECT_NEAR(t.setpoint_pose->x, 1.865, 1e-9);
  ASSERT_TRUE(t.actual_axes.has_value() && t.setpoint_axes.has_value());
  EXPECT_NEAR((*t.actual_axes)[1], -90 * kDeg, 1e-12);
  EXPECT_NEAR((*t.setpoint_axes)[2], 90 * kDeg, 1e-12);
  EXPECT_EQ(t.ipoc, RobotControllerOptions().initial_ipoc);
  EXPECT_EQ(t.type, "KUKA");
}

TEST(RobotControllerTest, IpocAdvancesByTheCycleInMilliseconds) {
  RobotModel m = HomeModel();
  m.set_rsi_cycle_s(0.012);
  RobotControllerOptions o;
  o.initial_ipoc = 500;
  absl::StatusOr<RobotController> c = RobotController::Create(m, 1, o);
  ASSERT_TRUE(c.ok());
  std::vector<uint64_t> ipocs;
  for (int i = 0; i < 3; ++i) {
    drivers::rsi::RobotState t = c->Telegram();
    ipocs.push_back(t.ipoc);
    drivers::rsi::SensorReply r;
    r.ipoc = t.ipoc;
    c->EndCycle(&r);
  }
  EXPECT_THAT(ipocs, ::testing::ElementsAre(500, 512, 524));
  EXPECT_NEAR(c->status().time_s, 0.036, 1e-12);
}

TEST(RobotControllerTest, ReportedAxesCarryTheScenarioNoise) {
  RobotModel m = HomeModel();
  m.set_joint_stddev_rad(1e-4);
  absl::StatusOr<RobotController> c = RobotController::Create(m, 42);
  ASSERT_TRUE(c.ok());
  const int n = 6000;
  double sum = 0, sum2 = 0;
  for (int i = 0; i < n; ++i) {
    drivers::rsi::RobotState t = c->Telegram();
    const double e = (*t.actual_axes)[3] - c->actual()[3];
    sum += e;
    sum2 += e * e;
  }
  const double mean = sum / n;
  const double sd = std::sqrt(sum2 / n - mean * mean);
  EXPECT_NEAR(sd, 1e-4, 0.04e-4);
  EXPECT_NEAR(mean, 0, 4 * 1e-4 / std::sqrt(n));
  // ASPos and RIst stay noise-free.
  drivers::rsi::RobotState t = c->Telegram();
  EXPECT_DOUBLE_EQ((*t.setpoint_axes)[3], 0.0);
  EXPECT_NEAR(t.actual_pose->x, 1.765, 1e-12);
}

TEST(RobotControllerTest, ServoFollowsAStepWithTheTimeConstant) {
  RobotModel m = HomeModel();
  const double tau = 0.05, dt = 0.004, step = 0.01;  // small: no speed limit
  absl::StatusOr<RobotController> c = RobotController::Create(m, 1);
  ASSERT_TRUE(c.ok());
  const double a1_0 = c->actual()[0];
  int crossed_at = -1;
  for (int k = 1; k <= 100; ++k) {
    c->Telegram();
    drivers::rsi::SensorReply r = Reply(*c, {step, 0, 0, 0, 0, 0});
    c->EndCycle(&r);
    const double moved = c->actual()[0] - a1_0;
    // The discrete first-order lag is exact at the cycle instants.
    EXPECT_NEAR(moved, step * (1 - std::exp(-k * dt / tau)), 1e-12)
        << "cycle " << k;
    if (crossed_at < 0 && moved >= step * (1 - std::exp(-1.0))) crossed_at = k;
  }
  // 63.2 % reached at t = tau = 12.5 cycles.
  EXPECT_EQ(crossed_at, 13);
  EXPECT_NEAR(c->commanded()[0], a1_0 + step, 1e-15);
}

TEST(RobotControllerTest, ServoRespectsTheJointSpeedLimit) {
  RobotModel m = HomeModel();
  m.set_servo_time_constant_s(0);  // ideal servo: only the speed limit
  absl::StatusOr<RobotController> c = RobotController::Create(m, 1);
  ASSERT_TRUE(c.ok());
  const double v_max = c->kinematics().parameters().limits[0].max_speed_rad_s;
  const double a1_0 = c->actual()[0];
  for (int k = 1; k <= 10; ++k) {
    c->Telegram();
    drivers::rsi::SensorReply r = Reply(*c, {1.0, 0, 0, 0, 0, 0});
    c->EndCycle(&r);
    EXPECT_NEAR(c->actual()[0] - a1_0, k * v_max * 0.004, 1e-12);
  }
  EXPECT_NEAR(v_max, 123 * kDeg, 1e-12);
}

TEST(RobotControllerTest, AxisCorrectionIsAbsoluteRelativeToRsiStart) {
  RobotModel m = HomeModel();
  m.set_servo_time_constant_s(0);
  absl::StatusOr<RobotController> c = RobotController::Create(m, 1);
  ASSERT_TRUE(c.ok());
  const geometry::Joints start = c->actual();
  auto cycle = [&](const drivers::rsi::SensorReply* r) {
    c->Telegram();
    c->EndCycle(r);
  };
  drivers::rsi::SensorReply r = Reply(*c, {0, 0.2 * kDeg, 0, 0, 0, 0});
  cycle(&r);
  EXPECT_NEAR(c->commanded()[1], start[1] + 0.2 * kDeg, 1e-15);
  // A second AK replaces the first: it is not added to it.
  r = Reply(*c, {0, 0.3 * kDeg, 0, 0, 0, 0});
  cycle(&r);
  EXPECT_NEAR(c->commanded()[1], start[1] + 0.3 * kDeg, 1e-15);
  // No AK in the reply, and a missing reply, both keep the last correction.
  drivers::rsi::SensorReply bare;
  bare.ipoc = c->status().ipoc;
  cycle(&bare);
  cycle(nullptr);
  EXPECT_NEAR(c->commanded()[1], start[1] + 0.3 * kDeg, 1e-15);
  for (int i = 0; i < 20; ++i) {
    r = Reply(*c, {0, 0.3 * kDeg, 0, 0, 0, 0});
    cycle(&r);
  }
  EXPECT_NEAR(c->actual()[1], start[1] + 0.3 * kDeg, 1e-12);
  // Restart while running changes nothing (a running RSI program cannot
  // be started again).
  c->Restart();
  EXPECT_NEAR(c->commanded()[1], start[1] + 0.3 * kDeg, 1e-12);
  // After a stop, a new session starts from where the robot is now.
  c->RequestStop("operator");
  c->Restart();
  r = Reply(*c, {0, 0.1 * kDeg, 0, 0, 0, 0});
  cycle(&r);
  EXPECT_NEAR(c->commanded()[1], start[1] + 0.4 * kDeg, 1e-12);
}

TEST(RobotControllerTest, StopsAfterMaxConsecutiveLateReplies) {
  absl::StatusOr<RobotController> c = RobotController::Create(HomeModel(), 1);
  ASSERT_TRUE(c.ok());
  for (int i = 0; i < 4; ++i) {
    c->Telegram();
    EXPECT_EQ(c->EndCycle(nullptr), RsiState::kRunning);
  }
  EXPECT_EQ(c->status().consecutive_late_replies, 4u);
  // An on-time reply resets the run.
  drivers::rsi::SensorReply ok = Reply(*c, {0, 0, 0, 0, 0, 0});
  c->EndCycle(&ok);
  EXPECT_EQ(c->status().consecutive_late_replies, 0u);
  // A reply echoing a stale IPOC is no answer for this cycle.
  drivers::rsi::SensorReply stale = ok;
  for (int i = 0; i < 4; ++i) {
    c->Telegram();
    EXPECT_EQ(c->EndCycle(&stale), RsiState::kRunning) << i;
  }
  c->Telegram();
  EXPECT_EQ(c->EndCycle(nullptr), RsiState::kStopped);
  const RobotControllerStatus& s = c->status();
  EXPECT_EQ(s.stop_reason, StopReason::kTooManyLateReplies);
  EXPECT_THAT(s.stop_message, HasSubstr("5 consecutive"));
  EXPECT_EQ(s.late_replies, 9u);
  EXPECT_EQ(s.wrong_ipoc_replies, 4u);
  EXPECT_EQ(s.replies, 1u);
  // Stopped: corrections are no longer applied; late replies not counted.
  const geometry::Joints held = c->actual();
  drivers::rsi::SensorReply move = Reply(*c, {0.1, 0, 0, 0, 0, 0});
  c->EndCycle(&move);
  c->EndCycle(nullptr);
  EXPECT_EQ(c->actual(), held);
  EXPECT_EQ(c->status().late_replies, 9u);
  // The Delay element of the telegram reports the late count.
  EXPECT_EQ(c->Telegram().late_telegrams, 9);
}

TEST(RobotControllerTest, StopFlagStopsAndHolds) {
  absl::StatusOr<RobotController> c = RobotController::Create(HomeModel(), 1);
  ASSERT_TRUE(c.ok());
  drivers::rsi::SensorReply r = Reply(*c, {0.05, 0, 0, 0, 0, 0});
  c->EndCycle(&r);
  const double moving = c->actual()[0];
  EXPECT_GT(moving, 0);
  r = Reply(*c, {0.05, 0, 0, 0, 0, 0});
  r.stop = true;
  r.message = "operator";
  EXPECT_EQ(c->EndCycle(&r), RsiState::kStopped);
  EXPECT_EQ(c->status().stop_reason, StopReason::kStopFlag);
  EXPECT_THAT(c->status().stop_message, HasSubstr("operator"));
  // Held at the position where the stop came in.
  EXPECT_DOUBLE_EQ(c->actual()[0], moving);
  EXPECT_DOUBLE_EQ(c->commanded()[0], moving);
}

TEST(RobotControllerTest, JointLimitClampsAndFaults) {
  RobotModel m = HomeModel();
  m.set_servo_time_constant_s(0);
  {
    absl::StatusOr<RobotController> c = RobotController::Create(m, 1);
    ASSERT_TRUE(c.ok());
    // A2 upper limit -5 deg; start -90: AK +100 deg would be +10.
    drivers::rsi::SensorReply r = Reply(*c, {0, 100 * kDeg, 0, 0, 0, 0});
    EXPECT_EQ(c->EndCycle(&r), RsiState::kStopped);
    EXPECT_EQ(c->status().stop_reason, StopReason::kJointLimit);
    EXPECT_EQ(c->status().joint_limit_faults, 1u);
    EXPECT_THAT(c->status().last_fault, HasSubstr("A2 commanded 10.000 deg"));
  }
  RobotControllerOptions o;
  o.stop_on_joint_limit = false;
  absl::StatusOr<RobotController> c = RobotController::Create(m, 1, o);
  ASSERT_TRUE(c.ok());
  // 85 deg at 115 deg/s takes 185 cycles.
  for (int i = 0; i < 300; ++i) {
    drivers::rsi::SensorReply r = Reply(*c, {0, 100 * kDeg, 0, 0, 0, 0});
    EXPECT_EQ(c->EndCycle(&r), RsiState::kRunning);
  }
  EXPECT_NEAR(c->commanded()[1], -5 * kDeg, 1e-12);
  EXPECT_NEAR(c->actual()[1], -5 * kDeg, 1e-12);
  EXPECT_EQ(c->status().joint_limit_faults, 300u);
}

TEST(RobotControllerTest, RequestStopAndRestart) {
  absl::StatusOr<RobotController> c = RobotController::Create(HomeModel(), 1);
  ASSERT_TRUE(c.ok());
  c->RequestStop("E-stop pressed");
  EXPECT_FALSE(c->running());
  EXPECT_EQ(c->status().stop_reason, StopReason::kRequested);
  EXPECT_THAT(c->status().stop_message, HasSubstr("E-stop pressed"));
  c->Restart();
  EXPECT_TRUE(c->running());
  EXPECT_EQ(c->status().stop_reason, StopReason::kNone);
}

TEST(RobotControllerTest, RejectsBadModels) {
  RobotModel m = HomeModel();
  m.set_rsi_cycle_s(0);
  EXPECT_THAT(RobotController::Create(m, 1).status().message(),
              HasSubstr("rsi_cycle_s"));
  m = HomeModel();
  m.set_max_late_replies(0);
  EXPECT_THAT(RobotController::Create(m, 1).status().message(),
              HasSubstr("max_late_replies"));
  m = HomeModel();
  m.set_servo_time_constant_s(-1);
  EXPECT_FALSE(RobotController::Create(m, 1).ok());
  m = HomeModel();
  m.mutable_initial_joints()->set_positions(1, 0.0);  // A2 above -5 deg
  EXPECT_THAT(RobotController::Create(m, 1).status().message(),
              HasSubstr("initial_joints"));
  m = HomeModel();
  m.mutable_initial_joints()->mutable_positions()->RemoveLast();
  EXPECT_FALSE(RobotController::Create(m, 1).ok());
}

}  // namespace
}  // namespace visforce::sim::devices
