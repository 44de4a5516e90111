#include "libs/trajectory/approach.h"

#include <cmath>
#include <cstdio>
#include <string>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "libs/geometry/kuka.h"
#include "libs/geometry/transform.h"

namespace visforce::trajectory {
namespace {

using Eigen::Isometry3d;
using Eigen::Vector3d;
using geometry::Joints;
using ::testing::HasSubstr;

constexpr double kDeg = kinematics::kDegToRad;

// A tool 0.25 m out of the flange with its z along the flange x (KUKA's
// tool direction), as a gripper would be defined.
Isometry3d GripperTool() {
  Isometry3d X = Isometry3d::Identity();
  X.linear() = Eigen::AngleAxisd(kinematics::kPi / 2, Vector3d::UnitY())
                   .toRotationMatrix();
  X.translation() = Vector3d(0.25, 0, 0);
  return X;
}

class ApproachTest : public ::testing::Test {
 protected:
  void SetUp() override {
    auto kin = kinematics::Kr210Kinematics::Create();
    ASSERT_TRUE(kin.ok()) << kin.status();
    kin_.emplace(*kin);
    options_.X_flange_tool = GripperTool();
    auto X = kin_->Forward(q_target_, GripperTool());
    ASSERT_TRUE(X.ok());
    X_target_ = *X;
  }

  std::optional<kinematics::Kr210Kinematics> kin_;
  ApproachOptions options_;
  const Joints q_current_ = {0.1, -1.4, 1.5, 0.0, 0.6, -0.1};
  const Joints q_target_ = {-0.3, -1.2, 1.3, 0.4, 0.9, 0.2};
  Isometry3d X_target_ = Isometry3d::Identity();
};

TEST_F(ApproachTest, WaypointsAndTrajectoryOnASyntheticScene) {
  auto plan =
      PlanApproach(*kin_, q_current_, std::nullopt, X_target_, options_);
  ASSERT_TRUE(plan.ok()) << plan.status();
  ASSERT_EQ(plan->waypoints.size(), 3u);
  EXPECT_EQ(plan->waypoints[0].name, "current");
  EXPECT_EQ(plan->waypoints[1].name, "standoff");
  EXPECT_EQ(plan->waypoints[2].name, "contact");

  // Current: the forward kinematics of the current joints.
  auto X_current = kin_->Forward(q_current_, GripperTool());
  ASSERT_TRUE(X_current.ok());
  EXPECT_TRUE(plan->waypoints[0].X_base_tool.isApprox(*X_current, 1e-12));
  EXPECT_EQ(plan->waypoints[0].joints, q_current_);

  // Stand-off: 50 mm back along the tool z of the target, same orientation.
  const Isometry3d& X_standoff = plan->waypoints[1].X_base_tool;
  const Vector3d expected =
      X_target_.translation() - 0.05 * X_target_.linear().col(2);
  EXPECT_LT((X_standoff.translation() - expected).norm(), 1e-12);
  EXPECT_LT((X_standoff.linear() - X_target_.linear()).norm(), 1e-12);
  auto X_fk_standoff = kin_->Forward(plan->waypoints[1].joints, GripperTool());
  ASSERT_TRUE(X_fk_standoff.ok());
  const geometry::PoseError e_standoff =
      geometry::PoseDifference(*X_fk_standoff, X_standoff);
  EXPECT_LT(e_standoff.translation_m, 1e-9);
  EXPECT_LT(e_standoff.rotation_rad, 1e-9);

  // Contact: the target, and the joints it was built from (same branch).
  EXPECT_TRUE(plan->waypoints[2].X_base_tool.isApprox(X_target_, 1e-15));
  for (int i = 0; i < 6; ++i) {
    EXPECT_NEAR(plan->waypoints[2].joints[i], q_target_[i], 1e-8) << i;
  }
  // KUKA frames are eq. 43 of the poses.
  const geometry::KukaFrame k = geometry::KukaFromTransform(X_target_);
  EXPECT_EQ(plan->waypoints[2].kuka.x, k.x);
  EXPECT_EQ(plan->waypoints[2].kuka.a, k.a);
  EXPECT_EQ(plan->waypoints[2].kuka.c, k.c);

  // Trajectory: current -> stand-off joints, exactly, within 0.2 x limits.
  ASSERT_GE(plan->samples.size(), 2u);
  for (int i = 0; i < 6; ++i) {
    EXPECT_EQ(plan->samples.front().position_rad(i), q_current_[i]);
    EXPECT_EQ(plan->samples.back().position_rad(i),
              plan->waypoints[1].joints[i]);
  }
  EXPECT_EQ(plan->samples.back().time_s, plan->duration_s);
  EXPECT_EQ(plan->duration_s, plan->trajectory.duration_s());
  const kinematics::Kr210Parameters& p = kin_->parameters();
  double worst = 0;
  for (const JointState& s : plan->samples) {
    for (int i = 0; i < 6; ++i) {
      const double vmax = 0.2 * p.limits[i].max_speed_rad_s;
      worst = std::max(worst, std::abs(s.velocity_rad_s(i)) / vmax);
      EXPECT_LE(std::abs(s.acceleration_rad_s2(i)),
                0.2 * kDefaultAccelerationPerSpeed *
                    p.limits[i].max_speed_rad_s * (1 + 1e-12));
    }
  }
  EXPECT_LE(worst, 1 + 1e-12);
  EXPECT_GT(worst, 0.999);  // time-optimal: some joint at its limit
  auto bound = kin_->MinimumMotionTime(q_current_, plan->waypoints[1].joints);
  ASSERT_TRUE(bound.ok());
  EXPECT_GT(plan->duration_s, *bound / 0.2);
  std::printf("approach: %zu samples, %.3f s (bound at 0.2 speed %.3f s)\n",
              plan->samples.size(), plan->duration_s, *bound / 0.2);
}

TEST_F(ApproachTest, InsertionAxisAndStandoffDistance) {
  options_.insertion_axis_tool = Vector3d(1, 0, 0);
  options_.standoff_m = 0.02;
  auto plan =
      PlanApproach(*kin_, q_current_, std::nullopt, X_target_, options_);
  ASSERT_TRUE(plan.ok()) << plan.status();
  const Vector3d expected =
      X_target_.translation() - 0.02 * X_target_.linear().col(0);
  EXPECT_LT((plan->waypoints[1].X_base_tool.translation() - expected).norm(),
            1e-12);
}

TEST_F(ApproachTest, GivenCurrentPoseMustMatchTheJoints) {
  auto X_current = kin_->Forward(q_current_, GripperTool());
  ASSERT_TRUE(X_current.ok());
  // Consistent: used as given.
  auto plan = PlanApproach(*kin_, q_current_, *X_current, X_target_, options_);
  ASSERT_TRUE(plan.ok()) << plan.status();
  // 5 mm off: the tool definition or the joints are wrong.
  Isometry3d off = *X_current;
  off.translation().x() += 0.005;
  plan = PlanApproach(*kin_, q_current_, off, X_target_, options_);
  ASSERT_FALSE(plan.ok());
  EXPECT_EQ(plan.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(plan.status().message()),
              HasSubstr("X_base_tool_current: differs from the forward "
                        "kinematics of current_joints by 5.000 mm"));
}

TEST_F(ApproachTest, UnreachableTargetIsAFailedPrecondition) {
  Isometry3d far = X_target_;
  far.translation() += Vector3d(3.0, 0, 0);
  auto plan = PlanApproach(*kin_, q_current_, std::nullopt, far, options_);
  ASSERT_FALSE(plan.ok());
  EXPECT_EQ(plan.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(
      std::string(plan.status().message()),
      HasSubstr("stand-off (50.0 mm before the target along the "
                "insertion axis) is out of reach: target out of reach"));
}

TEST_F(ApproachTest, LineNearTheWristSingularityIsRefused) {
  // Flange tool; the target 25 mm above HOME (wrist singular, A5 = 0) and
  // 1 mm to the side, insertion straight up: the stand-off -> contact line
  // passes 1 mm from the singularity and A4/A6 swing through ~180 deg.
  ApproachOptions o;
  auto home = kin_->Forward(kinematics::HomeJoints());
  ASSERT_TRUE(home.ok());
  Isometry3d target = *home;
  target.translation() += Vector3d(0, 0.001, 0.025);
  auto plan =
      PlanApproach(*kin_, kinematics::HomeJoints(), std::nullopt, target, o);
  ASSERT_FALSE(plan.ok());
  EXPECT_EQ(plan.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(std::string(plan.status().message()),
              HasSubstr("cannot be followed smoothly"));
  std::printf("%s\n", std::string(plan.status().message()).c_str());
  // 100 mm to the side the same line is fine.
  target.translation().y() += 0.1;
  plan = PlanApproach(*kin_, kinematics::HomeJoints(), std::nullopt, target, o);
  EXPECT_TRUE(plan.ok()) << plan.status();
}

TEST_F(ApproachTest, BadOptionsNameTheField) {
  auto expect = [&](const ApproachOptions& o, const std::string& text) {
    auto plan = PlanApproach(*kin_, q_current_, std::nullopt, X_target_, o);
    ASSERT_FALSE(plan.ok()) << text;
    EXPECT_EQ(plan.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_THAT(std::string(plan.status().message()), HasSubstr(text));
  };
  ApproachOptions o = options_;
  o.speed_fraction = 1.5;
  expect(o, "speed_fraction: 1.5 is outside (0, 1]");
  o.speed_fraction = std::nan("");
  expect(o, "speed_fraction: nan is outside (0, 1]");
  o = options_;
  o.standoff_m = -0.01;
  expect(o, "standoff_m: -0.01 m must be positive");
  o = options_;
  o.insertion_axis_tool = Vector3d(0, 0, 2);
  expect(o, "insertion_axis_tool: (0, 0, 2) has length 2");
  o = options_;
  o.sample_period_s = 0;
  expect(o, "sample_period_s");
  // Current joints outside the limits (A2 upper limit -5 deg).
  Joints bad = q_current_;
  bad[1] = 10 * kDeg;
  auto plan = PlanApproach(*kin_, bad, std::nullopt, X_target_, options_);
  ASSERT_FALSE(plan.ok());
  EXPECT_EQ(plan.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(plan.status().message()),
              HasSubstr("current_joints: joint limits: A2 = 10.000 deg"));
}

}  // namespace
}  // namespace visforce::trajectory
