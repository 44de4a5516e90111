// PrepareApproach's refusals (pure: libs/motion against the KR210 model):
// each names what is wrong before anything moves.
#include "libs/motion/approach.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>

#include "libs/motion/law_test_cell.h"

namespace visforce::motion {
namespace {

using ::testing::HasSubstr;

constexpr Joints kInitial = testing::kInitialJoints;

class PrepareApproachTest : public ::testing::Test {
 protected:
  PrepareApproachTest() {
    const Eigen::Isometry3d X = *kin_.Forward(kInitial, cell_.X_flange_tool);
    params_.X_base_tool_target = X;
    // 50 mm ahead along the tool z.
    params_.X_base_tool_target.translation() += 0.05 * X.linear().col(2);
    params_.payload.mass_kg = 30;
  }
  absl::Status Prepare() {
    return PrepareApproach(cell_, snapshot_, params_).status();
  }

  CellModel cell_ = testing::ScenarioToolCell();
  kinematics::Kr210Kinematics kin_ = *kinematics::Kr210Kinematics::Create();
  ControlSnapshot snapshot_ = testing::IdleSnapshot();
  ApproachParams params_;
};

TEST_F(PrepareApproachTest, AValidRequestGivesAGuidedCartesianLaw) {
  auto law = PrepareApproach(cell_, snapshot_, params_);
  ASSERT_TRUE(law.ok()) << law.status();
  EXPECT_EQ((*law)->kind(), MotionKind::kApproach);
  EXPECT_TRUE((*law)->cartesian());
  EXPECT_EQ((*law)->phase(), MotionPhase::kGuided);
}

TEST_F(PrepareApproachTest, ATargetBehindTheToolIsRefused) {
  params_.X_base_tool_target.translation() -=
      0.1 * params_.X_base_tool_target.linear().col(2);
  const absl::Status s = Prepare();
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(s.message(), HasSubstr("50.0 mm behind the tool"));
}

TEST_F(PrepareApproachTest, AnUnreachableTargetIsRefused) {
  params_.X_base_tool_target.translation().x() += 3.0;
  const absl::Status s = Prepare();
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(s.message(), HasSubstr("X_base_tool_target is unreachable"));
}

TEST_F(PrepareApproachTest, BadParametersAreNamed) {
  ApproachParams good = params_;
  params_.slow_speed_mps = 0.05;  // above max_speed_mps
  EXPECT_THAT(Prepare().message(), HasSubstr("slow_speed_mps"));
  params_ = good;
  params_.contact_force_n = 200;
  EXPECT_THAT(Prepare().message(), HasSubstr("contact_force_n: 200"));
  params_ = good;
  params_.contact_step_back_s = -0.01;
  EXPECT_THAT(Prepare().message(), HasSubstr("contact_step_back_s: -0.01"));
  params_ = good;
  params_.max_tracking_gap_s = 0;
  EXPECT_THAT(Prepare().message(), HasSubstr("max_tracking_gap_s: 0"));
  params_ = good;
  params_.X_tool_eebody.linear() *= 2;
  EXPECT_THAT(Prepare().message(), HasSubstr("X_tool_eebody"));
  params_ = good;
  params_.payload.mass_kg = NAN;
  EXPECT_THAT(Prepare().message(), HasSubstr("payload"));
  params_ = good;
  snapshot_.tool.ok = false;
  const absl::Status s = Prepare();
  EXPECT_EQ(s.code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(s.message(), HasSubstr("tool mismatch"));
}

// The law stepped by hand, open loop, no payload (the contact wrench is
// the reading): the stop at the stand-off rings through the payload's
// inertia, and a reading over the switch before the first move is not a
// contact until it has had time to settle.
class ApproachSettleTest : public PrepareApproachTest {
 protected:
  ApproachSettleTest() {
    params_.closed_loop = false;
    params_.payload.mass_kg = 0;
  }
  // Steps the law `cycles` times with |F| = force_n along sensor x.
  LawStep Run(MotionLaw& law, int cycles, double force_n) {
    return testing::StepOpenLoop(
        law, cell_, kin_, cycles, &commanded_, &law_cycles_,
        [&](int, CycleInputs& in) {
          in.wrench->F_sensor.force = Eigen::Vector3d(force_n, 0, 0);
        });
  }
  Joints commanded_ = kInitial;
  uint64_t law_cycles_ = 0;
};

TEST_F(ApproachSettleTest, RingingAtTheStartIsWaitedOutThenItMoves) {
  auto law = PrepareApproach(cell_, snapshot_, params_);
  ASSERT_TRUE(law.ok()) << law.status();
  // 0.1 s at 40 N (over the 30 N switch): held, no contact.
  LawStep out = Run(**law, 25, 40.0);
  EXPECT_EQ(out.result, MoveResult::kRunning);
  EXPECT_EQ(commanded_, kInitial);
  // Quiet, but not yet for settle_s (0.2 s): still held.
  out = Run(**law, 40, 0.0);
  EXPECT_EQ(out.result, MoveResult::kRunning);
  EXPECT_EQ(commanded_, kInitial);
  // Then it moves (what 40 N is from there: the tests below).
  out = Run(**law, 20, 0.0);
  EXPECT_NE(commanded_, kInitial);
  EXPECT_FALSE(out.record.holding_load);
}

TEST_F(ApproachSettleTest, ALoadThatStaysIsAContactAfterMaxSettle) {
  auto law = PrepareApproach(cell_, snapshot_, params_);
  ASSERT_TRUE(law.ok()) << law.status();
  const int max_settle_cycles =
      static_cast<int>(std::lround(params_.max_settle_s / 0.004));
  LawStep out = Run(**law, max_settle_cycles - 2, 40.0);
  EXPECT_EQ(out.result, MoveResult::kRunning);
  out = Run(**law, 4, 40.0);
  EXPECT_EQ(out.result, MoveResult::kDone);
  EXPECT_EQ(commanded_, kInitial);  // never moved
}

// Beyond slow_distance_m (30 mm) the pins are out of reach: on the loaded
// real-time twin a jolt at 20 mm/s read 10-18 N along z, and twice over the
// 30 N switch, 20 mm short of the pins, where the approach ended "in
// contact". Such a load stops the setpoint on its cycle, as a contact
// does; the law holds until the wrench settles, then goes on. In the slow
// zone the same load is the contact.
TEST_F(ApproachSettleTest, AJoltBeyondTheSlowZoneIsWaitedOutThenItGoesOn) {
  auto law = PrepareApproach(cell_, snapshot_, params_);
  ASSERT_TRUE(law.ok()) << law.status();
  LawStep out = Run(**law, 150, 0.0);  // settled (0.2 s), then 0.4 s moving
  ASSERT_EQ(out.result, MoveResult::kRunning);
  EXPECT_FALSE(out.record.holding_load);
  ASSERT_EQ((*law)->phase(), MotionPhase::kGuided);
  const double remaining_mm = 1e3 * out.record.remaining_m;
  EXPECT_GT(remaining_mm, 40);
  EXPECT_LT(remaining_mm, 49);
  const Joints moving = commanded_;
  // One cycle at 40 N: the setpoint stops there, the law goes on holding.
  out = Run(**law, 1, 40.0);
  EXPECT_EQ(out.result, MoveResult::kRunning);
  EXPECT_TRUE(out.record.holding_load);
  EXPECT_EQ(commanded_, moving);
  EXPECT_NEAR(1e3 * out.record.remaining_m, remaining_mm, 0.2);
  // Quiet for less than settle_s: still held.
  out = Run(**law, 45, 0.0);
  EXPECT_TRUE(out.record.holding_load);
  EXPECT_EQ(commanded_, moving);
  // Then it moves on, from rest.
  out = Run(**law, 10, 0.0);
  EXPECT_FALSE(out.record.holding_load);
  EXPECT_NE(commanded_, moving);
  EXPECT_EQ(out.result, MoveResult::kRunning);
  // Into the slow zone: there 40 N is the contact, on its cycle.
  for (int i = 0; i < 2000 && (*law)->phase() == MotionPhase::kGuided; ++i) {
    out = Run(**law, 1, 0.0);
  }
  ASSERT_EQ((*law)->phase(), MotionPhase::kSlow);
  out = Run(**law, 50, 0.0);  // braked to the slow speed
  const Joints slow = commanded_;
  ASSERT_NEAR(out.record.V_tool[2], params_.slow_speed_mps, 1e-9);
  out = Run(**law, 1, 40.0);
  EXPECT_EQ(out.result, MoveResult::kDone);
  EXPECT_EQ((*law)->phase(), MotionPhase::kContact);
  // The setpoint stops there, stepped back along the axis by the 1 mm/s
  // for contact_step_back_s (12 ms: 12 um), and not across it.
  const Eigen::Isometry3d X_slow = *kin_.Forward(slow, cell_.X_flange_tool);
  const Eigen::Isometry3d X_end =
      *kin_.Forward(commanded_, cell_.X_flange_tool);
  const Eigen::Vector3d z = params_.X_base_tool_target.linear().col(2);
  const Eigen::Vector3d d = X_end.translation() - X_slow.translation();
  EXPECT_NEAR(d.dot(z), -params_.slow_speed_mps * params_.contact_step_back_s,
              0.5e-6);
  EXPECT_LT((d - d.dot(z) * z).norm(), 0.5e-6);
  EXPECT_LT(Eigen::AngleAxisd(X_end.linear() * X_slow.linear().transpose())
                .angle(),
            1e-6);
}

// contact_step_back_s 0: the setpoint freezes on the contact's cycle.
TEST_F(ApproachSettleTest, WithoutAStepBackTheContactFreezesTheSetpoint) {
  params_.contact_step_back_s = 0;
  auto law = PrepareApproach(cell_, snapshot_, params_);
  ASSERT_TRUE(law.ok()) << law.status();
  LawStep out = Run(**law, 1, 0.0);
  for (int i = 0; i < 20000 && (*law)->phase() != MotionPhase::kSlow; ++i) {
    out = Run(**law, 1, 0.0);
  }
  ASSERT_EQ((*law)->phase(), MotionPhase::kSlow);
  const Joints slow = commanded_;
  out = Run(**law, 1, 40.0);
  EXPECT_EQ(out.result, MoveResult::kDone);
  EXPECT_EQ(commanded_, slow);
}

TEST_F(ApproachSettleTest, ALoadThatStaysBeyondTheSlowZoneIsAContact) {
  auto law = PrepareApproach(cell_, snapshot_, params_);
  ASSERT_TRUE(law.ok()) << law.status();
  ASSERT_EQ(Run(**law, 150, 0.0).result, MoveResult::kRunning);
  const Joints moving = commanded_;
  const int max_settle_cycles =
      static_cast<int>(std::lround(params_.max_settle_s / 0.004));
  LawStep out = Run(**law, max_settle_cycles - 2, 40.0);
  EXPECT_EQ(out.result, MoveResult::kRunning);
  EXPECT_TRUE(out.record.holding_load);
  out = Run(**law, 4, 40.0);
  EXPECT_EQ(out.result, MoveResult::kDone);
  EXPECT_EQ((*law)->phase(), MotionPhase::kContact);
  EXPECT_EQ(commanded_, moving);  // held where the load came
}

}  // namespace
}  // namespace visforce::motion
