#include "sim/lockstep.h"

#include <gtest/gtest.h>

#include <cmath>

#include "libs/geometry/proto_conversions.h"
#include "sim/scenario_loader.h"

namespace visforce::sim {
namespace {

Scenario Default() {
  auto s = LoadScenarioFile(VISFORCE_SOURCE_DIR
                            "/sim/scenarios/paper_default.textproto");
  EXPECT_TRUE(s.ok()) << s.status();
  return *s;
}

// Answers every telegram in time with a fixed AK.
LockstepCell::RsiController Hold(const drivers::rsi::AxisVector& ak) {
  return [ak](const drivers::rsi::RobotState& t) {
    drivers::rsi::SensorReply r;
    r.ipoc = t.ipoc;
    r.axis_correction = ak;
    return std::optional<drivers::rsi::SensorReply>(r);
  };
}

TEST(LockstepCellTest, ProducesDeviceOutputsAtTheirRates) {
  auto cell = LockstepCell::Create(Default());
  ASSERT_TRUE(cell.ok()) << cell.status();
  (*cell)->SetRsiController(Hold({0, 0, 0, 0, 0, 0}));
  (*cell)->StepFor(0.1);
  EXPECT_NEAR((*cell)->time_s(), 0.1, 1e-9);
  // 4 ms cycles from t = 0: 25; 1 kHz F/T: 100; 240 Hz tracker: 24.
  EXPECT_EQ((*cell)->TakeTelegrams().size(), 25u);
  EXPECT_EQ((*cell)->TakeFtRecords().size(), 100u);
  const auto frames = (*cell)->TakeTrackerFrames();
  EXPECT_EQ(frames.size(), 24u);
  ASSERT_FALSE(frames.empty());
  EXPECT_TRUE(frames.back().bodies[0].tracking_valid);
  EXPECT_TRUE((*cell)->robot().running());
  EXPECT_TRUE((*cell)->TakeTelegrams().empty());  // taken
}

TEST(LockstepCellTest, SameSeedSameOutputs) {
  std::vector<drivers::rsi::RobotState> telegrams[2];
  std::vector<drivers::netft::RdtRecord> records[2];
  std::vector<devices::TrackerFrame> frames[2];
  for (int run = 0; run < 2; ++run) {
    auto cell = LockstepCell::Create(Default());
    ASSERT_TRUE(cell.ok()) << cell.status();
    (*cell)->SetRsiController(Hold({0.01, 0, 0, 0, 0, 0}));
    (*cell)->StepFor(0.2);
    telegrams[run] = (*cell)->TakeTelegrams();
    records[run] = (*cell)->TakeFtRecords();
    frames[run] = (*cell)->TakeTrackerFrames();
  }
  ASSERT_EQ(telegrams[0].size(), telegrams[1].size());
  for (size_t i = 0; i < telegrams[0].size(); ++i) {
    EXPECT_EQ(telegrams[0][i].ipoc, telegrams[1][i].ipoc);
    EXPECT_EQ(*telegrams[0][i].actual_axes, *telegrams[1][i].actual_axes) << i;
  }
  ASSERT_EQ(records[0].size(), records[1].size());
  for (size_t i = 0; i < records[0].size(); ++i) {
    EXPECT_EQ(records[0][i].counts, records[1][i].counts) << i;
  }
  ASSERT_EQ(frames[0].size(), frames[1].size());
  for (size_t i = 0; i < frames[0].size(); ++i) {
    EXPECT_TRUE(frames[0][i].bodies[0].X_world_body.isApprox(
        frames[1][i].bodies[0].X_world_body, 0))
        << i;
  }
  // And the noise is really there (a different seed differs).
  Scenario other = Default();
  other.set_seed(other.seed() + 1);
  auto cell = LockstepCell::Create(other);
  ASSERT_TRUE(cell.ok());
  (*cell)->SetRsiController(Hold({0.01, 0, 0, 0, 0, 0}));
  (*cell)->StepFor(0.2);
  EXPECT_NE((*cell)->TakeFtRecords()[10].counts, records[0][10].counts);
}

TEST(LockstepCellTest, ClosedLoopAxisStepIsFollowed) {
  const Scenario s = Default();
  auto cell = LockstepCell::Create(s);
  ASSERT_TRUE(cell.ok()) << cell.status();
  const double step = 0.002;  // rad on A1
  (*cell)->SetRsiController(Hold({step, 0, 0, 0, 0, 0}));
  auto q0 = geometry::FromProto(s.robot().initial_joints(), "q0");
  ASSERT_TRUE(q0.ok());
  (*cell)->StepFor(0.5);
  const geometry::Joints& actual = (*cell)->robot().actual();
  EXPECT_NEAR(actual[0], (*q0)[0] + step, 1e-5);
  for (int j = 1; j < 6; ++j) EXPECT_NEAR(actual[j], (*q0)[j], 1e-12) << j;
  // The physics servo follows the robot within one cycle's ramp.
  EXPECT_NEAR((*cell)->physics().joints()[0], actual[0], 1e-5);
  EXPECT_TRUE((*cell)->robot().running());
  // Without replies RSI stops after max_late_replies cycles.
  (*cell)->SetRsiController(nullptr);
  (*cell)->StepFor(0.1);
  EXPECT_FALSE((*cell)->robot().running());
  // and then sends nothing more, as a KR C4 does.
  (*cell)->TakeTelegrams();
  (*cell)->StepFor(0.1);
  EXPECT_TRUE((*cell)->TakeTelegrams().empty());
}

}  // namespace
}  // namespace visforce::sim
