// PrepareApproach's refusals (pure: libs/motion against the KR210 model):
// each names what is wrong before anything moves.
#include "libs/motion/approach.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>

namespace visforce::motion {
namespace {

using kinematics::kDegToRad;
using ::testing::HasSubstr;

constexpr Joints kInitial = {-0.2256025, -1.2373490, 2.0653887,
                             -0.4356625, -0.8766134, 0.2894394};

class PrepareApproachTest : public ::testing::Test {
 protected:
  PrepareApproachTest() {
    cell_.X_flange_tool.translation() = Eigen::Vector3d(0.32, 0, 0);
    cell_.X_flange_tool.linear() =
        Eigen::AngleAxisd(90 * kDegToRad, Eigen::Vector3d::UnitY())
            .toRotationMatrix();
    snapshot_.mode = ControlMode::kIdle;
    snapshot_.has_telegram = true;
    snapshot_.measured = snapshot_.commanded = kInitial;
    snapshot_.max_following_error_rad = 2 * kDegToRad;
    snapshot_.tool.checked = snapshot_.tool.ok = true;
    const Eigen::Isometry3d X = *kin_.Forward(kInitial, cell_.X_flange_tool);
    params_.X_base_tool_target = X;
    // 50 mm ahead along the tool z.
    params_.X_base_tool_target.translation() += 0.05 * X.linear().col(2);
    params_.payload.mass_kg = 30;
  }
  absl::Status Prepare() {
    return PrepareApproach(cell_, snapshot_, params_).status();
  }

  CellModel cell_;
  kinematics::Kr210Kinematics kin_ = *kinematics::Kr210Kinematics::Create();
  ControlSnapshot snapshot_;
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

}  // namespace
}  // namespace visforce::motion
