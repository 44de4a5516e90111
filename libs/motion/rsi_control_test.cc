// RsiControl with its path laws against the twin's KR C4 model (sim/devices
// RobotController: absolute AXISCORR, servo lag, speed clamp, joint noise),
// cycle by cycle. The controller's true axes are the truth the moves are
// judged by; the control only sees the telegrams.
#include "libs/motion/rsi_control.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <memory>
#include <optional>
#include <vector>

#include "libs/motion/moves.h"
#include "sim/devices/robot_controller.h"
#include "sim/scenario_loader.h"

namespace visforce::motion {
namespace {

using geometry::Joints;
using kinematics::kDegToRad;
using ::testing::HasSubstr;

// The scenario's robot.initial_joints.
constexpr Joints kInitial = {-0.2256025, -1.2373490, 2.0653887,
                             -0.4356625, -0.8766134, 0.2894394};

// The robot of the shipped scenario (the paper's cell): KR210 at the
// initial joints, 1e-5 rad AIPos noise, 8 ms servo lag, 4 ms RSI, RSI stops
// after 10 late replies.
sim::RobotModel Model() {
  auto scenario = sim::LoadScenarioFile(
      VISFORCE_SOURCE_DIR "/sim/scenarios/paper_default.textproto");
  EXPECT_TRUE(scenario.ok()) << scenario.status();
  return scenario.ok() ? scenario->robot() : sim::RobotModel();
}

// MoveJoints as the service does it: prepared against the snapshot, then
// started; the id, or the refusal as a status.
absl::StatusOr<uint64_t> MoveJoints(RsiControl& control, const Joints& target,
                                    double speed_fraction) {
  absl::StatusOr<std::unique_ptr<MotionLaw>> law = PrepareMoveJoints(
      control.cell(), control.snapshot(), target, speed_fraction);
  if (!law.ok()) return law.status();
  std::unique_ptr<MotionLaw> retired;
  const uint64_t id = control.Start(*std::move(law), &retired);
  if (id == 0) {
    return absl::FailedPreconditionError(
        StartRefusalName(control.snapshot().last_command.refusal));
  }
  return id;
}

std::string LastFault(const RsiControl& control) {
  return FormatStop(control.snapshot().last_fault);
}

RsiControlOptions Options() {
  RsiControlOptions o;
  o.collision_force_n = 250;
  return o;
}

class Cell {
 public:
  Cell()
      : robot_(*sim::devices::RobotController::Create(Model(), 7)),
        owner_(*RsiControl::Create(Options())),
        control_(*owner_) {}

  // One RSI cycle; `answer` false = the telegram is lost on the wire.
  absl::Status Cycle(bool answer = true) {
    drivers::rsi::RobotState t = robot_.Telegram();
    if (!answer || !robot_.running()) {
      robot_.EndCycle(nullptr);
      return absl::OkStatus();
    }
    if (wrench_) wrench_(t, inputs_);
    absl::StatusOr<drivers::rsi::SensorReply> reply =
        control_.OnTelegram(t, inputs_);
    if (!reply.ok()) {
      drivers::rsi::SensorReply stop;
      stop.stop = true;
      stop.ipoc = t.ipoc;
      robot_.EndCycle(&stop);
      return reply.status();
    }
    reply->ipoc = t.ipoc;
    robot_.EndCycle(&*reply);
    return absl::OkStatus();
  }
  // Cycles until the move ends (or `max` cycles); returns the cycles run.
  int RunMove(int max = 5000) {
    int n = 0;
    while (n < max && (control_.snapshot().mode == ControlMode::kMoving ||
                       control_.snapshot().mode == ControlMode::kStopping)) {
      EXPECT_TRUE(Cycle().ok());
      ++n;
    }
    return n;
  }

  sim::devices::RobotController robot_;
  std::unique_ptr<RsiControl> owner_;
  RsiControl& control_;
  // Fills the F/T input of each cycle from the telegram (none if unset).
  std::function<void(const drivers::rsi::RobotState&, CycleInputs&)> wrench_;
  CycleInputs inputs_;
};

double MaxAbsDiff(const Joints& a, const Joints& b) {
  double m = 0;
  for (int i = 0; i < 6; ++i) m = std::max(m, std::abs(a[i] - b[i]));
  return m;
}

Joints Offset(Joints q, int axis, double rad) {
  q[axis] += rad;
  return q;
}

TEST(RsiControl, HoldsStillWithoutACommand) {
  Cell cell;
  for (int i = 0; i < 250; ++i) ASSERT_TRUE(cell.Cycle().ok());
  EXPECT_EQ(cell.control_.snapshot().mode, ControlMode::kIdle);
  EXPECT_EQ(cell.control_.snapshot().sessions, 1u);
  EXPECT_EQ(cell.control_.snapshot().telegrams, 250u);
  // ASPos is the exact start: nothing moves, not even by the AIPos noise.
  EXPECT_LT(MaxAbsDiff(cell.robot_.actual(), kInitial), 1e-12);
  EXPECT_EQ(cell.robot_.status().late_replies, 0u);
  EXPECT_TRUE(cell.robot_.running());
}

TEST(RsiControl, MoveJointsArrivesWithinTheSpeedLimitAndHolds) {
  Cell cell;
  ASSERT_TRUE(cell.Cycle().ok());
  Joints target =
      Offset(Offset(kInitial, 0, 15 * kDegToRad), 2, -3 * kDegToRad);
  const double fraction = 0.2;
  absl::StatusOr<uint64_t> id = MoveJoints(cell.control_, target, fraction);
  ASSERT_TRUE(id.ok()) << id.status();
  const double planned = cell.control_.snapshot().move.planned_duration_s;
  // A1 limits the move: 15 deg at 24.6 deg/s (20% of 123) with 0.4 s ramps,
  // T = 15 / 24.6 + 0.4 = 1.01 s.
  EXPECT_NEAR(planned, 15.0 / (0.2 * 123) + 0.4, 1e-6);
  double max_speed_a1 = 0;
  Joints last = cell.robot_.actual();
  int cycles = 0;
  while (cell.control_.snapshot().mode == ControlMode::kMoving &&
         cycles < 2000) {
    ASSERT_TRUE(cell.Cycle().ok());
    ++cycles;
    max_speed_a1 = std::max(
        max_speed_a1, std::abs(cell.robot_.actual()[0] - last[0]) / 0.004);
    last = cell.robot_.actual();
  }
  const auto& move = cell.control_.snapshot().move;
  ASSERT_EQ(move.result, MoveResult::kDone) << FormatStop(move.stop);
  EXPECT_EQ(move.id, *id);
  // Ends within 0.1 s of the planned time (servo lag settles in ~5 tau).
  EXPECT_GE(cycles * 0.004, planned);
  EXPECT_LT(cycles * 0.004, planned + 0.1);
  // The true axes are at the target within the arrival tolerance.
  EXPECT_LT(MaxAbsDiff(cell.robot_.actual(), target), 2e-4 + 5e-5);
  // Never faster than the fraction of A1's 123 deg/s (5% for servo ripple).
  EXPECT_LT(max_speed_a1, 1.05 * fraction * 123 * kDegToRad);
  EXPECT_GT(max_speed_a1, 0.8 * fraction * 123 * kDegToRad);
  // And it holds there.
  for (int i = 0; i < 100; ++i) ASSERT_TRUE(cell.Cycle().ok());
  EXPECT_LT(MaxAbsDiff(cell.robot_.actual(), target), 1e-6);
  EXPECT_EQ(cell.control_.snapshot().mode, ControlMode::kIdle);
  EXPECT_EQ(cell.robot_.status().late_replies, 0u);
  // A later move does not hide how this one ended.
  absl::StatusOr<uint64_t> back = MoveJoints(cell.control_, kInitial, fraction);
  ASSERT_TRUE(back.ok());
  EXPECT_EQ(cell.control_.FindMove(*back)->result, MoveResult::kRunning);
  EXPECT_EQ(cell.control_.FindMove(*id)->result, MoveResult::kDone);
  EXPECT_FALSE(cell.control_.FindMove(*back + 1).has_value());
}

TEST(RsiControl, StopBrakesOnTheLineWithinTheAccelerationLimit) {
  Cell cell;
  ASSERT_TRUE(cell.Cycle().ok());
  const Joints target = Offset(kInitial, 0, 20 * kDegToRad);
  ASSERT_TRUE(MoveJoints(cell.control_, target, 0.5).ok());
  for (int i = 0; i < 100; ++i) ASSERT_TRUE(cell.Cycle().ok());  // 0.4 s
  const Joints at_stop = cell.robot_.actual();
  cell.control_.Stop(StopReason::kRequested);
  EXPECT_EQ(cell.control_.snapshot().mode, ControlMode::kStopping);
  // Full A1 acceleration: 2.5 / s x 123 deg/s.
  const double a_max = 2.5 * 123 * kDegToRad;
  Joints last = cell.robot_.actual();
  std::vector<double> speeds;
  int cycles = 0;
  while (cell.control_.snapshot().mode == ControlMode::kStopping &&
         cycles < 1000) {
    ASSERT_TRUE(cell.Cycle().ok());
    ++cycles;
    speeds.push_back((cell.robot_.actual()[0] - last[0]) / 0.004);
    last = cell.robot_.actual();
  }
  const auto& move = cell.control_.snapshot().move;
  EXPECT_EQ(move.result, MoveResult::kFailed);
  EXPECT_EQ(move.stop.reason, StopReason::kRequested);
  EXPECT_EQ(move.phase, MotionPhase::kBraking);
  EXPECT_EQ(cell.control_.snapshot().mode, ControlMode::kIdle);
  // It stopped short of the target, past where Stop was called, and only A1
  // moved (the line is A1 only).
  for (int i = 0; i < 50; ++i) ASSERT_TRUE(cell.Cycle().ok());
  const Joints rest = cell.robot_.actual();
  EXPECT_GT(rest[0], at_stop[0]);
  EXPECT_LT(rest[0], target[0] - 1 * kDegToRad);
  for (int i = 1; i < 6; ++i) EXPECT_NEAR(rest[i], kInitial[i], 1e-9);
  // Braking: the setpoint's speed falls linearly; the true speed's change
  // per cycle stays within the limit (10% for the servo lag).
  ASSERT_GT(speeds.size(), 10u);
  for (size_t i = 1; i < speeds.size(); ++i) {
    EXPECT_LT(std::abs(speeds[i] - speeds[i - 1]) / 0.004, 1.1 * a_max) << i;
  }
  // Holds at rest afterwards.
  for (int i = 0; i < 50; ++i) ASSERT_TRUE(cell.Cycle().ok());
  EXPECT_LT(MaxAbsDiff(cell.robot_.actual(), rest), 1e-9);
}

TEST(RsiControl, MissedCyclesDuringAMoveFaultAndFreezeTheSetpoint) {
  Cell cell;
  ASSERT_TRUE(cell.Cycle().ok());
  ASSERT_TRUE(
      MoveJoints(cell.control_, Offset(kInitial, 1, 10 * kDegToRad), 0.3).ok());
  for (int i = 0; i < 50; ++i) ASSERT_TRUE(cell.Cycle().ok());
  const Joints frozen = cell.control_.snapshot().commanded;
  for (int i = 0; i < 4; ++i) ASSERT_TRUE(cell.Cycle(/*answer=*/false).ok());
  ASSERT_TRUE(cell.Cycle().ok());
  EXPECT_EQ(cell.control_.snapshot().mode, ControlMode::kFault);
  EXPECT_THAT(LastFault(cell.control_), HasSubstr("missed 4 cycles"));
  EXPECT_EQ(cell.control_.snapshot().move.result, MoveResult::kFailed);
  EXPECT_EQ(cell.control_.snapshot().commanded, frozen);
  for (int i = 0; i < 100; ++i) ASSERT_TRUE(cell.Cycle().ok());
  EXPECT_LT(MaxAbsDiff(cell.robot_.actual(), frozen), 1e-9);
  EXPECT_TRUE(cell.robot_.running());
  // The fault needs an explicit new command, which clears it.
  ASSERT_TRUE(MoveJoints(cell.control_, kInitial, 0.3).ok());
  cell.RunMove();
  EXPECT_EQ(cell.control_.snapshot().move.result, MoveResult::kDone);
  EXPECT_LT(MaxAbsDiff(cell.robot_.actual(), kInitial), 2.5e-4);
}

// A law that holds the setpoint and records every cycle, as the guided
// laws (Approach, Insert) do.
class RecordingHold : public MotionLaw {
 public:
  explicit RecordingHold(const Joints& start) : start_(start) {}
  MotionKind kind() const override { return MotionKind::kApproach; }
  const Joints& start_joints() const override { return start_; }
  bool cartesian() const override { return false; }
  MotionPhase phase() const override { return MotionPhase::kGuided; }
  LawStep Step(const CycleState& state) override {
    LawStep out;
    out.setpoint = state.commanded;
    out.has_record = true;
    return out;
  }

 private:
  Joints start_;
};

// Each record carries its telegram's IPOC and the controller's late-packet
// count (<Delay D>): a reply the controller missed shows in the next
// cycle's record, where the robot stood for it and then caught up.
TEST(RsiControl, EachRecordCarriesTheControllersLatePacketCount) {
  Cell cell;
  ASSERT_TRUE(cell.Cycle().ok());
  std::unique_ptr<MotionLaw> retired;
  ASSERT_NE(cell.control_.Start(std::make_unique<RecordingHold>(
                                    cell.control_.snapshot().commanded),
                                &retired),
            0u);
  for (int i = 0; i < 3; ++i) ASSERT_TRUE(cell.Cycle().ok());
  ASSERT_TRUE(cell.Cycle(/*answer=*/false).ok());  // the controller's 1st
  for (int i = 0; i < 2; ++i) ASSERT_TRUE(cell.Cycle().ok());
  ASSERT_TRUE(cell.Cycle(/*answer=*/false).ok());  // ... and its 2nd
  ASSERT_TRUE(cell.Cycle().ok());
  std::vector<MotionRecord> records;
  while (std::optional<MotionRecord> r = cell.control_.records().Pop()) {
    records.push_back(*r);
  }
  ASSERT_EQ(records.size(), 6u);
  const std::vector<int64_t> expected = {0, 0, 0, 1, 1, 2};
  for (size_t i = 0; i < records.size(); ++i) {
    EXPECT_EQ(records[i].controller_late_telegrams, expected[i]) << i;
  }
  // The cycle after a missed reply comes 8 ms on.
  EXPECT_EQ(records[3].ipoc - records[2].ipoc, 8u);
  EXPECT_EQ(records[4].ipoc - records[3].ipoc, 4u);
}

TEST(RsiControl, ARestartedRsiSessionReBasesTheCorrection) {
  Cell cell;
  ASSERT_TRUE(cell.Cycle().ok());
  const Joints target = Offset(kInitial, 4, 4 * kDegToRad);
  ASSERT_TRUE(MoveJoints(cell.control_, target, 0.3).ok());
  cell.RunMove();
  ASSERT_EQ(cell.control_.snapshot().move.result, MoveResult::kDone);
  EXPECT_NEAR(cell.control_.snapshot().correction[4], 4 * kDegToRad, 1e-12);
  // The link drops, the controller stops RSI after 10 late replies, and the
  // operator restarts it 0.2 s later.
  for (int i = 0; i < 20; ++i) ASSERT_TRUE(cell.Cycle(false).ok());
  ASSERT_FALSE(cell.robot_.running());
  for (int i = 0; i < 50; ++i) ASSERT_TRUE(cell.Cycle().ok());
  cell.robot_.Restart();
  const Joints rest = cell.robot_.actual();
  for (int i = 0; i < 100; ++i) ASSERT_TRUE(cell.Cycle().ok());
  EXPECT_EQ(cell.control_.snapshot().sessions, 2u);
  EXPECT_NEAR(cell.control_.snapshot().correction[4], 0, 1e-12);
  // No jump: the robot stays where it was.
  EXPECT_LT(MaxAbsDiff(cell.robot_.actual(), rest), 1e-9);
  // A stop on the controller (no late replies at all) and a restart 44 ms
  // later is a new session too, and fails a move commanded meanwhile.
  cell.robot_.RequestStop("pause");
  for (int i = 0; i < 11; ++i) ASSERT_TRUE(cell.Cycle().ok());
  cell.robot_.Restart();
  ASSERT_TRUE(MoveJoints(cell.control_, kInitial, 0.3).ok());  // before resume
  for (int i = 0; i < 5; ++i) ASSERT_TRUE(cell.Cycle().ok());
  EXPECT_EQ(cell.control_.snapshot().sessions, 3u);
  EXPECT_EQ(cell.control_.snapshot().mode, ControlMode::kFault);
  EXPECT_THAT(LastFault(cell.control_), HasSubstr("rsi_restart"));
  EXPECT_LT(MaxAbsDiff(cell.robot_.actual(), rest), 1e-9);
}

TEST(RsiControl, FollowingErrorFaults) {
  Cell cell;
  ASSERT_TRUE(cell.Cycle().ok());
  ASSERT_TRUE(
      MoveJoints(cell.control_, Offset(kInitial, 0, 30 * kDegToRad), 1.0).ok());
  for (int i = 0; i < 60; ++i) ASSERT_TRUE(cell.Cycle().ok());
  // The robot stops following (brakes engaged, an E-stop the PC cannot see):
  // the controller holds while the setpoint runs on.
  cell.robot_.RequestStop("brakes");
  int n = 0;
  while (cell.control_.snapshot().mode == ControlMode::kMoving && n < 200) {
    // A stopped KR C4 sends nothing; feed telegrams of the held robot.
    drivers::rsi::RobotState t;
    t.actual_axes = cell.robot_.actual();
    t.ipoc = cell.control_.snapshot().ipoc + 4;
    ASSERT_TRUE(cell.control_.OnTelegram(t, {}).ok());
    ++n;
  }
  EXPECT_EQ(cell.control_.snapshot().mode, ControlMode::kFault);
  EXPECT_THAT(LastFault(cell.control_), HasSubstr("following error: A1"));
  EXPECT_LT(n, 200);
  // The setpoint froze ahead of the held robot: a new move is refused
  // until they agree again.
  const absl::StatusOr<uint64_t> again =
      MoveJoints(cell.control_, kInitial, 0.1);
  EXPECT_EQ(again.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(again.status().message(),
              HasSubstr("the robot is not where motion holds it: A1"));
}

TEST(RsiControl, RefusesCommandsAndTelegramsItCannotTrust) {
  absl::StatusOr<std::unique_ptr<RsiControl>> created = RsiControl::Create({});
  ASSERT_TRUE(created.ok());
  RsiControl* control = created->get();
  absl::StatusOr<uint64_t> early = MoveJoints(*control, kInitial, 0.1);
  EXPECT_EQ(early.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(early.status().message(), HasSubstr("no RSI session"));

  drivers::rsi::RobotState t;
  t.ipoc = 1000;
  absl::StatusOr<drivers::rsi::SensorReply> r = control->OnTelegram(t, {});
  EXPECT_THAT(r.status().message(), HasSubstr("carries no AIPos"));
  t.actual_axes = kInitial;
  (*t.actual_axes)[1] = 10 * kDegToRad;  // A2 range is [-140, -5] deg
  r = control->OnTelegram(t, {});
  EXPECT_THAT(r.status().message(), HasSubstr("AIPos A2: 10.000 deg"));
  t.actual_axes = kInitial;
  (*t.actual_axes)[3] = std::nan("");
  EXPECT_FALSE(control->OnTelegram(t, {}).ok());
  t.actual_axes = kInitial;
  r = control->OnTelegram(t, {});
  ASSERT_TRUE(r.ok()) << r.status();
  ASSERT_TRUE(r->axis_correction.has_value());
  EXPECT_EQ(*r->axis_correction, (drivers::rsi::AxisVector{}));

  EXPECT_THAT(
      MoveJoints(*control, Offset(kInitial, 2, 3.0), 0.1).status().message(),
      HasSubstr("target A3"));
  EXPECT_THAT(MoveJoints(*control, kInitial, 0).status().message(),
              HasSubstr("speed_fraction: 0 is outside (0, 1]"));
  EXPECT_THAT(MoveJoints(*control, kInitial, 1.5).status().message(),
              HasSubstr("speed_fraction"));
  ASSERT_TRUE(MoveJoints(*control, Offset(kInitial, 0, 0.1), 0.1).ok());
  EXPECT_THAT(MoveJoints(*control, kInitial, 0.1).status().message(),
              HasSubstr("still moving"));
  // A bad telegram during a move fails it.
  drivers::rsi::RobotState bad;
  bad.ipoc = 1004;
  EXPECT_FALSE(control->OnTelegram(bad, {}).ok());
  EXPECT_EQ(control->snapshot().mode, ControlMode::kFault);
  EXPECT_EQ(control->snapshot().move.result, MoveResult::kFailed);

  RsiControlOptions options;
  options.cycle_s = 0;
  EXPECT_THAT(RsiControl::Create(options).status().message(),
              HasSubstr("cycle_s"));
}

}  // namespace
}  // namespace visforce::motion

namespace visforce::motion {
namespace {

// The collision guard against a sensor that reads a 30 kg load turning with
// the flange (the sensor at the flange here: the control's default mount),
// plus what the test adds: a turn alone never trips it, a 300 N knock
// on two cycles in a row does (on one it does not), and so does a
// saturated sensor (the guard at 250 N here; 1500 N
// by default).
class CollisionGuard : public ::testing::Test {
 protected:
  CollisionGuard()
      : kin_(*kinematics::Kr210Kinematics::Create(
            cell_.control_.cell().kinematics)) {
    cell_.wrench_ = [this](const drivers::rsi::RobotState& t, CycleInputs& in) {
      const Eigen::Matrix3d R_base_sensor =
          kin_.Forward(*t.actual_axes)->linear();
      WrenchInput w;
      w.F_sensor.force = R_base_sensor.transpose() *
                             Eigen::Vector3d(0, 0, -30 * 9.80665) +
                         Eigen::Vector3d(3.2, -1.7, 5.4) + knock_;
      w.status_word = status_;
      w.age_s = 0.0002;
      in.wrench = w;
    };
    EXPECT_TRUE(cell_.Cycle().ok());
  }
  MoveSnapshot Move(const Joints& target) {
    EXPECT_TRUE(MoveJoints(cell_.control_, target, 0.5).ok());
    cell_.RunMove();
    return cell_.control_.snapshot().move;
  }

  Cell cell_;
  kinematics::Kr210Kinematics kin_;
  Eigen::Vector3d knock_ = Eigen::Vector3d::Zero();
  uint32_t status_ = 0;
};

TEST_F(CollisionGuard, TurningTheLoadAloneDoesNotTripIt) {
  // A5 by 40° and A4 by 30°: the load's 294 N turns by ~50° in the sensor.
  const MoveSnapshot move =
      Move(Offset(Offset(kInitial, 4, 40 * kDegToRad), 3, 30 * kDegToRad));
  EXPECT_EQ(move.result, MoveResult::kDone) << FormatStop(move.stop);
}

TEST_F(CollisionGuard, AKnockOf300NStopsTheMoveAndSaysSo) {
  EXPECT_TRUE(
      MoveJoints(cell_.control_, Offset(kInitial, 0, 10 * kDegToRad), 0.5)
          .ok());
  for (int i = 0; i < 50; ++i) ASSERT_TRUE(cell_.Cycle().ok());
  // One cycle's odd reading does not stop it; two in a row do.
  knock_ = Eigen::Vector3d(0, 300, 0);
  ASSERT_TRUE(cell_.Cycle().ok());
  EXPECT_EQ(cell_.control_.snapshot().mode, ControlMode::kMoving);
  knock_ = Eigen::Vector3d::Zero();
  ASSERT_TRUE(cell_.Cycle().ok());
  knock_ = Eigen::Vector3d(0, 300, 0);
  ASSERT_TRUE(cell_.Cycle().ok());
  EXPECT_EQ(cell_.control_.snapshot().mode, ControlMode::kMoving);
  ASSERT_TRUE(cell_.Cycle().ok());
  const MoveSnapshot& move = cell_.control_.snapshot().move;
  EXPECT_EQ(move.result, MoveResult::kFailed);
  EXPECT_EQ(move.stop.reason, StopReason::kCollision);
  // The knock (the turn about the vertical A1 axis changes no gravity in
  // the sensor) against 250 N plus the bound's share of the turn so far.
  EXPECT_NEAR(move.stop.value, 300, 0.1);
  EXPECT_GT(move.stop.limit, 250);
  EXPECT_LT(move.stop.limit, 280);
  EXPECT_THAT(LastFault(cell_.control_),
              HasSubstr("collision: the F/T reading changed by 300 N"));
  // It holds: the setpoint does not move on.
  const Joints held = cell_.control_.snapshot().commanded;
  for (int i = 0; i < 20; ++i) ASSERT_TRUE(cell_.Cycle().ok());
  EXPECT_LT(MaxAbsDiff(cell_.control_.snapshot().commanded, held), 1e-12);
}

TEST_F(CollisionGuard, ASaturatedSensorStopsTheMove) {
  EXPECT_TRUE(
      MoveJoints(cell_.control_, Offset(kInitial, 0, 10 * kDegToRad), 0.5)
          .ok());
  for (int i = 0; i < 10; ++i) ASSERT_TRUE(cell_.Cycle().ok());
  status_ = 0x10000;
  ASSERT_TRUE(cell_.Cycle().ok());
  EXPECT_EQ(cell_.control_.snapshot().mode, ControlMode::kMoving);
  ASSERT_TRUE(cell_.Cycle().ok());
  const MoveSnapshot& move = cell_.control_.snapshot().move;
  EXPECT_EQ(move.stop.reason, StopReason::kSensorFault);
  EXPECT_THAT(LastFault(cell_.control_),
              HasSubstr("sensor_fault: the F/T sensor reports status "
                        "0x00010000"));
}

}  // namespace
}  // namespace visforce::motion
