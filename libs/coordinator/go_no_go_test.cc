#include "libs/coordinator/go_no_go.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

namespace visforce::coordinator {
namespace {

using ::testing::HasSubstr;

// Identity frames: the pin 2 m from the base origin along world x, the
// insertion along world z, so "lateral" is world x/y.
GoNoGoInput OnePin(const Eigen::Vector3d& e_world) {
  GoNoGoInput in;
  in.pins.push_back({"hole_01", Eigen::Vector3d(2, 0, 0), e_world});
  in.registration_rms_m = 0.0005;
  return in;
}

TEST(GoNoGo, OnlyTheErrorAcrossTheInsertionAxisCounts) {
  // Paper §5: 2.9 mm along the mounting-face normal still inserts.
  auto r = EvaluateGoNoGo(OnePin({0.0003, 0.0004, 0.0029}), GoNoGoLimits{});
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_TRUE(r->go) << r->reason;
  EXPECT_NEAR(r->pins[0].registration_lateral_m, 0.0005, 1e-12);
  EXPECT_NEAR(r->max_predicted_m, 0.0005, 1e-12);
  EXPECT_THAT(r->reason, HasSubstr("go: predicted pin-tip error 0.50 mm"));
}

TEST(GoNoGo, LateralErrorBeyondRadiusLessMarginIsNoGoWithTheNumbers) {
  auto r = EvaluateGoNoGo(OnePin({0.0026, 0, 0}), GoNoGoLimits{});
  ASSERT_TRUE(r.ok());
  EXPECT_FALSE(r->go);
  EXPECT_THAT(r->reason, HasSubstr("no-go: the pins would not be caught"));
  EXPECT_THAT(r->reason, HasSubstr("2.60 mm at hole_01"));
  EXPECT_THAT(r->reason, HasSubstr("allowed 2.50 mm"));
}

TEST(GoNoGo, RegistrationRmsAboveTheLimitIsNoGo) {
  GoNoGoInput in = OnePin({0, 0, 0});
  in.registration_rms_m = 0.0016;
  auto r = EvaluateGoNoGo(in, GoNoGoLimits{});
  ASSERT_TRUE(r.ok());
  EXPECT_FALSE(r->go);
  EXPECT_THAT(r->reason, HasSubstr("max_registration_rms_m"));
  EXPECT_THAT(r->reason, HasSubstr("rms 1.60 mm vs max 1.50 mm"));
}

TEST(GoNoGo, BaseTranslationSigmaAddsKSigmaAcrossTheAxisOnly) {
  GoNoGoInput in = OnePin({0, 0, 0});
  // 1 mm in x, 5 mm in z (along the insertion axis: ignored).
  in.covariance_world_base.diagonal() << 1e-6, 0, 25e-6, 0, 0, 0;
  auto r = EvaluateGoNoGo(in, GoNoGoLimits{});
  ASSERT_TRUE(r.ok());
  EXPECT_NEAR(r->pins[0].hand_eye_sigma_m, 0.001, 1e-9);
  EXPECT_NEAR(r->max_predicted_m, 0.003, 1e-9);
  EXPECT_FALSE(r->go);  // 3 mm > 2.5 mm
}

TEST(GoNoGo, BaseRotationSigmaActsThroughTheLeverArm) {
  GoNoGoInput in = OnePin({0, 0, 0});
  // 0.25 mrad about world z at 2 m from the base origin: 0.5 mm along y.
  in.covariance_world_base(5, 5) = 0.25e-3 * 0.25e-3;
  auto r = EvaluateGoNoGo(in, GoNoGoLimits{});
  ASSERT_TRUE(r.ok());
  EXPECT_NEAR(r->pins[0].hand_eye_sigma_m, 0.0005, 1e-9);
  EXPECT_TRUE(r->go);
  // With a lateral registration error: root-sum-square, 2 (+) 3 x 0.5 mm.
  in.pins[0].e_world = Eigen::Vector3d(0.002, 0, 0);
  r = EvaluateGoNoGo(in, GoNoGoLimits{});
  ASSERT_TRUE(r.ok());
  EXPECT_NEAR(r->max_predicted_m, 0.0025, 1e-9);
  EXPECT_TRUE(r->go);  // exactly the allowed 2.5 mm
  // Rotation about world x (the lever's own axis) moves the pin nowhere.
  in.covariance_world_base.setZero();
  in.covariance_world_base(3, 3) = 1e-4;
  r = EvaluateGoNoGo(in, GoNoGoLimits{});
  ASSERT_TRUE(r.ok());
  EXPECT_NEAR(r->pins[0].hand_eye_sigma_m, 0, 1e-9);
}

TEST(GoNoGo, ToolEebodyCovarianceIsRotatedIntoWorld) {
  GoNoGoInput in = OnePin({0, 0, 0});
  // Tool rotated 90 deg about world y: tool z = world -x. Insertion along
  // tool z = world x, so tool x (world z) is lateral.
  in.X_base_tool_target.linear() =
      Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitY()).toRotationMatrix();
  in.X_base_tool_target.translation() = Eigen::Vector3d(2, 0, 0);
  in.pins[0].e_world = Eigen::Vector3d(0.002, 0, 0);  // along the axis now
  in.covariance_tool_eebody(0, 0) = 0.0004 * 0.0004;  // tool x
  auto r = EvaluateGoNoGo(in, GoNoGoLimits{});
  ASSERT_TRUE(r.ok());
  EXPECT_NEAR(r->pins[0].registration_lateral_m, 0, 1e-12);
  EXPECT_NEAR(r->pins[0].hand_eye_sigma_m, 0.0004, 1e-9);
  EXPECT_TRUE(r->go);
}

TEST(GoNoGo, TheWorstPinDecides) {
  GoNoGoInput in = OnePin({0.0001, 0, 0});
  in.pins.push_back({"hole_05", Eigen::Vector3d(2, 0.4, 0), {0, 0.0027, 0}});
  auto r = EvaluateGoNoGo(in, GoNoGoLimits{});
  ASSERT_TRUE(r.ok());
  EXPECT_FALSE(r->go);
  EXPECT_THAT(r->reason, HasSubstr("at hole_05"));
}

TEST(GoNoGo, BadInputIsRefused) {
  GoNoGoInput in;
  EXPECT_EQ(EvaluateGoNoGo(in, {}).status().code(),
            absl::StatusCode::kInvalidArgument);
  in = OnePin({0, 0, 0});
  in.covariance_world_base(0, 1) = 1;
  EXPECT_THAT(EvaluateGoNoGo(in, {}).status().message(),
              HasSubstr("X_world_base_covariance: not symmetric"));
  in = OnePin({0, 0, 0});
  in.covariance_tool_eebody(2, 2) = -1;
  EXPECT_THAT(EvaluateGoNoGo(in, {}).status().message(),
              HasSubstr("not positive semi-definite"));
  in = OnePin({0, 0, 0});
  in.insertion_axis_tool.setZero();
  EXPECT_FALSE(EvaluateGoNoGo(in, {}).ok());
  GoNoGoLimits limits;
  limits.margin_m = 0.004;
  EXPECT_FALSE(EvaluateGoNoGo(OnePin({0, 0, 0}), limits).ok());
}

}  // namespace
}  // namespace visforce::coordinator
