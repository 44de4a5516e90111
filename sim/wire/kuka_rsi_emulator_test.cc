#include "sim/wire/kuka_rsi_emulator.h"

#include <atomic>
#include <chrono>
#include <cmath>
#include <optional>
#include <thread>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "libs/drivers/rsi/rsi_server.h"
#include "libs/geometry/kuka.h"
#include "libs/kinematics/kr210.h"
#include "sim/wire/wire_test_util.h"

namespace visforce::sim::wire {
namespace {

namespace rsi = drivers::rsi;
using ::testing::HasSubstr;

constexpr double kDeg = kinematics::kPi / 180.0;
constexpr double kJointSigma = 2e-5;  // rad

// Tests not about stopping allow many late replies: a loaded machine can
// stall the PC thread for a few cycles.
RobotModel HomeModel(uint32_t max_late_replies = 1000) {
  RobotModel m;
  for (double d : {10.0, -90.0, 90.0, 0.0, 30.0, 0.0}) {
    m.mutable_initial_joints()->add_positions(d * kDeg);
  }
  m.set_joint_stddev_rad(kJointSigma);
  m.set_servo_time_constant_s(0.02);
  m.set_rsi_cycle_s(0.004);
  m.set_max_late_replies(max_late_replies);
  return m;
}

// What visforce-motion runs: an RsiServer on port 0 whose handler we set.
struct Pc {
  absl::Mutex mu;
  std::optional<rsi::RobotState> last ABSL_GUARDED_BY(mu);
  std::function<absl::StatusOr<rsi::SensorReply>(const rsi::RobotState&)>
      answer;
  std::unique_ptr<rsi::RsiServer> server;

  explicit Pc(
      std::function<absl::StatusOr<rsi::SensorReply>(const rsi::RobotState&)> a)
      : answer(std::move(a)) {
    rsi::RsiServerOptions o;
    o.bind_host = "127.0.0.1";
    o.port = 0;
    absl::StatusOr<std::unique_ptr<rsi::RsiServer>> s =
        rsi::RsiServer::Start(o, [this](const rsi::RobotState& st) {
          {
            absl::MutexLock lock(&mu);
            last = st;
          }
          return answer(st);
        });
    EXPECT_TRUE(s.ok()) << s.status();
    if (s.ok()) server = *std::move(s);
  }
  std::optional<rsi::RobotState> Last() {
    absl::MutexLock lock(&mu);
    return last;
  }
};

std::unique_ptr<KukaRsiEmulator> StartEmulator(const Pc& pc,
                                               const RobotModel& model) {
  absl::StatusOr<devices::RobotController> c =
      devices::RobotController::Create(model, 1234);
  EXPECT_TRUE(c.ok()) << c.status();
  KukaRsiEmulatorOptions o;
  o.bind_host = "127.0.0.1";
  o.target = *drivers::udp::Endpoint::Parse("127.0.0.1", pc.server->port());
  absl::StatusOr<std::unique_ptr<KukaRsiEmulator>> e =
      KukaRsiEmulator::Start(o, *std::move(c));
  EXPECT_TRUE(e.ok()) << e.status();
  return e.ok() ? *std::move(e) : nullptr;
}

TEST(KukaRsiEmulatorTest, RsiServerReceivesTheRobotState) {
  Pc pc([](const rsi::RobotState&) { return rsi::SensorReply{}; });
  ASSERT_NE(pc.server, nullptr);
  const RobotModel model = HomeModel();
  std::unique_ptr<KukaRsiEmulator> emu = StartEmulator(pc, model);
  ASSERT_NE(emu, nullptr);
  ASSERT_TRUE(WaitFor([&] { return pc.server->counters().telegrams >= 50; }));
  std::optional<rsi::RobotState> s = pc.Last();
  ASSERT_TRUE(s.has_value());
  ASSERT_TRUE(s->actual_axes.has_value() && s->actual_pose.has_value());
  // Robot at rest at its initial joints: AIPos = joints + noise.
  for (int i = 0; i < 6; ++i) {
    EXPECT_NEAR((*s->actual_axes)[i], model.initial_joints().positions(i),
                5 * kJointSigma)
        << "A" << i + 1;
  }
  // RIst = FK(joints), computed independently here.
  absl::StatusOr<kinematics::Kr210Kinematics> kin =
      kinematics::Kr210Kinematics::Create();
  ASSERT_TRUE(kin.ok());
  geometry::Joints q;
  for (int i = 0; i < 6; ++i) q[i] = model.initial_joints().positions(i);
  const geometry::KukaFrame k = geometry::KukaFromTransform(*kin->Forward(q));
  EXPECT_NEAR(s->actual_pose->x, k.x, 1e-8);
  EXPECT_NEAR(s->actual_pose->y, k.y, 1e-8);
  EXPECT_NEAR(s->actual_pose->z, k.z, 1e-8);
  EXPECT_NEAR(s->actual_pose->a, k.a, 1e-7);
  EXPECT_NEAR(s->actual_pose->b, k.b, 1e-7);
  EXPECT_NEAR(s->actual_pose->c, k.c, 1e-7);
  // Every telegram answered on time over loopback (a loaded machine may
  // miss a few; a broken link misses them all).
  const KukaRsiCounters c = emu->counters();
  EXPECT_FALSE(c.stopped) << c.stop_message;
  EXPECT_GT(c.replies_on_time, c.packets_sent / 2);
  EXPECT_EQ(pc.server->counters().parse_errors, 0u);
  EXPECT_GT(c.interval_p50_s, 0.001);  // paced, not flooding
}

TEST(KukaRsiEmulatorTest, RepliesMoveTheRobot) {
  // AK is absolute relative to RSI start: ask for A1 + 2 deg, A5 - 1 deg.
  const rsi::AxisVector ak = {2 * kDeg, 0, 0, 0, -1 * kDeg, 0};
  Pc pc([&](const rsi::RobotState&) {
    rsi::SensorReply r;
    r.axis_correction = ak;
    return r;
  });
  ASSERT_NE(pc.server, nullptr);
  const RobotModel model = HomeModel();
  std::unique_ptr<KukaRsiEmulator> emu = StartEmulator(pc, model);
  ASSERT_NE(emu, nullptr);
  const double a1 = model.initial_joints().positions(0) + 2 * kDeg;
  const double a5 = model.initial_joints().positions(4) - 1 * kDeg;
  ASSERT_TRUE(WaitFor([&] {
    const devices::RobotControllerStatus r = emu->robot();
    return std::abs(r.actual[0] - a1) < 1e-6 &&
           std::abs(r.actual[4] - a5) < 1e-6;
  })) << emu->robot().actual[0] / kDeg;
  // The PC sees the move in AIPos and the setpoint in ASPos.
  const uint64_t seen = pc.server->counters().telegrams;
  ASSERT_TRUE(WaitFor([&] { return pc.server->counters().telegrams > seen; }));
  std::optional<rsi::RobotState> s = pc.Last();
  ASSERT_TRUE(s.has_value());
  EXPECT_NEAR((*s->actual_axes)[0], a1, 5 * kJointSigma);
  EXPECT_NEAR((*s->setpoint_axes)[0], a1, 1e-8);
  EXPECT_NEAR((*s->setpoint_axes)[4], a5, 1e-8);
}

TEST(KukaRsiEmulatorTest, LateRepliesStopRsi) {
  std::atomic<bool> slow{false};
  Pc pc([&](const rsi::RobotState&) {
    // Answer after the cycle is over: every reply then carries the IPOC of
    // a cycle that has ended.
    if (slow.load()) std::this_thread::sleep_for(std::chrono::milliseconds(6));
    return rsi::SensorReply{};
  });
  ASSERT_NE(pc.server, nullptr);
  // 25 late in a row = 100 ms without an answer: not a scheduling hiccup.
  std::unique_ptr<KukaRsiEmulator> emu = StartEmulator(pc, HomeModel(25));
  ASSERT_NE(emu, nullptr);
  ASSERT_TRUE(WaitFor([&] { return emu->counters().replies_on_time >= 20; }));
  EXPECT_FALSE(emu->counters().stopped);
  slow.store(true);
  ASSERT_TRUE(WaitFor([&] { return emu->counters().stopped; }));
  KukaRsiCounters c = emu->counters();
  EXPECT_EQ(c.stop_reason, devices::StopReason::kTooManyLateReplies);
  EXPECT_THAT(c.stop_message, HasSubstr("25 consecutive"));
  EXPECT_GE(c.late_replies, 25u);
  EXPECT_GT(c.stale_replies, 0u);  // the slow answers did arrive, too late
  EXPECT_EQ(emu->robot().consecutive_late_replies, 25u);
  // A stopped controller sends nothing more while its cycles go on.
  const uint64_t sent = c.packets_sent, cycles = c.cycles;
  ASSERT_TRUE(WaitFor([&] { return emu->counters().cycles >= cycles + 50; }));
  EXPECT_EQ(emu->counters().packets_sent, sent);
  // RSI on again: telegrams flow and, answered in time, it keeps running.
  slow.store(false);
  emu->RestartRsi();
  ASSERT_TRUE(
      WaitFor([&] { return emu->counters().packets_sent >= sent + 50; }));
  EXPECT_FALSE(emu->counters().stopped) << emu->counters().stop_message;
}

TEST(KukaRsiEmulatorTest, DroppedRepliesAreCountedLate) {
  Pc pc([](const rsi::RobotState&) { return rsi::SensorReply{}; });
  ASSERT_NE(pc.server, nullptr);
  std::unique_ptr<KukaRsiEmulator> emu = StartEmulator(pc, HomeModel(25));
  ASSERT_NE(emu, nullptr);
  ASSERT_TRUE(WaitFor([&] { return emu->counters().replies_on_time >= 10; }));
  const uint64_t late = emu->counters().late_replies;
  emu->DropReplies(3);  // below the limit of 25: counted, RSI keeps running
  ASSERT_TRUE(
      WaitFor([&] { return emu->counters().late_replies >= late + 3; }));
  const uint64_t on_time = emu->counters().replies_on_time;
  ASSERT_TRUE(
      WaitFor([&] { return emu->counters().replies_on_time >= on_time + 20; }));
  EXPECT_FALSE(emu->counters().stopped) << emu->counters().stop_message;
  emu->DropReplies(25);  // at the limit: stops
  ASSERT_TRUE(WaitFor([&] { return emu->counters().stopped; }));
  EXPECT_EQ(emu->counters().stop_reason,
            devices::StopReason::kTooManyLateReplies);
}

TEST(KukaRsiEmulatorTest, PacketLossLosesTelegramsAndRepliesOnTheWire) {
  Pc pc([](const rsi::RobotState&) { return rsi::SensorReply{}; });
  ASSERT_NE(pc.server, nullptr);
  std::unique_ptr<KukaRsiEmulator> emu = StartEmulator(pc, HomeModel(1000));
  ASSERT_NE(emu, nullptr);
  EXPECT_FALSE(emu->SetPacketLoss(1.5).ok());
  ASSERT_TRUE(WaitFor([&] { return emu->counters().replies_on_time >= 10; }));
  ASSERT_TRUE(emu->SetPacketLoss(0.3).ok());
  const KukaRsiCounters a = emu->counters();
  const uint64_t pc_a = pc.server->counters().telegrams;
  ASSERT_TRUE(
      WaitFor([&] { return emu->counters().packets_sent >= a.packets_sent + 500; }));
  ASSERT_TRUE(emu->SetPacketLoss(0).ok());
  const KukaRsiCounters b = emu->counters();
  const uint64_t pc_b = pc.server->counters().telegrams;
  const double sent = static_cast<double>(b.packets_sent - a.packets_sent);
  const double lost = static_cast<double>(b.telegrams_lost - a.telegrams_lost);
  // 30% of the telegrams (binomial, 500+ draws: sd ~ 2%; 6 sd bounds).
  EXPECT_NEAR(lost / sent, 0.3, 0.12);
  // The PC got the others, and no more (a few in flight at the edges).
  EXPECT_NEAR(static_cast<double>(pc_b - pc_a), sent - lost, 3);
  // And 30% of its replies were lost on the way back.
  const double replied = sent - lost;
  EXPECT_NEAR((b.replies_lost - a.replies_lost) / replied, 0.3, 0.15);
  // Every loss is a late reply for the controller.
  EXPECT_GE(b.late_replies - a.late_replies,
            (b.telegrams_lost - a.telegrams_lost) +
                (b.replies_lost - a.replies_lost) - 2);
  EXPECT_FALSE(b.stopped) << b.stop_message;
}

TEST(KukaRsiEmulatorTest, StopFlagStopsRsi) {
  std::atomic<int> answered{0};
  Pc pc([&](const rsi::RobotState&) {
    rsi::SensorReply r;
    r.stop = ++answered > 10;
    return r;
  });
  ASSERT_NE(pc.server, nullptr);
  std::unique_ptr<KukaRsiEmulator> emu = StartEmulator(pc, HomeModel());
  ASSERT_NE(emu, nullptr);
  ASSERT_TRUE(WaitFor([&] { return emu->counters().stopped; }));
  EXPECT_EQ(emu->counters().stop_reason, devices::StopReason::kStopFlag);
}

TEST(KukaRsiEmulatorTest, OnCycleSeesEveryCycle) {
  Pc pc([](const rsi::RobotState&) { return rsi::SensorReply{}; });
  ASSERT_NE(pc.server, nullptr);
  absl::StatusOr<devices::RobotController> c =
      devices::RobotController::Create(HomeModel(), 1);
  ASSERT_TRUE(c.ok());
  std::atomic<uint64_t> calls{0}, last_cycle{0};
  KukaRsiEmulatorOptions o;
  o.bind_host = "127.0.0.1";
  o.target = *drivers::udp::Endpoint::Parse("127.0.0.1", pc.server->port());
  o.on_cycle = [&](const devices::RobotControllerStatus& s) {
    ++calls;
    last_cycle = s.cycles;
  };
  absl::StatusOr<std::unique_ptr<KukaRsiEmulator>> emu =
      KukaRsiEmulator::Start(o, *std::move(c));
  ASSERT_TRUE(emu.ok());
  ASSERT_TRUE(WaitFor([&] { return calls.load() >= 20; }));
  (*emu)->Stop();
  EXPECT_EQ(calls.load(), last_cycle.load());
  EXPECT_EQ(calls.load(), (*emu)->counters().cycles);
}

TEST(KukaRsiEmulatorTest, RejectsMissingTarget) {
  absl::StatusOr<devices::RobotController> c =
      devices::RobotController::Create(HomeModel(), 1);
  ASSERT_TRUE(c.ok());
  EXPECT_THAT(KukaRsiEmulator::Start({}, *std::move(c)).status().message(),
              HasSubstr("target port"));
}

}  // namespace
}  // namespace visforce::sim::wire
