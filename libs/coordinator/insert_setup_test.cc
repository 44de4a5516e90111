#include "libs/coordinator/insert_setup.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

namespace visforce::coordinator {
namespace {

using ::testing::HasSubstr;

Eigen::Isometry3d Pose(const Eigen::Vector3d& p, const Eigen::Matrix3d& R) {
  Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
  X.linear() = R;
  X.translation() = p;
  return X;
}

Eigen::Matrix3d Ry(double a) {
  return Eigen::AngleAxisd(a, Eigen::Vector3d::UnitY()).toRotationMatrix();
}
Eigen::Matrix3d Rz(double a) {
  return Eigen::AngleAxisd(a, Eigen::Vector3d::UnitZ()).toRotationMatrix();
}

// The twin's mounts (sim/scenarios/paper_default.textproto): tool 0.32 m
// along flange x, Ry 90°; sensor 0.06 m along flange x, Ry 90°·Rz 30°.
// With the flange pointing down the sensor sees gravity along its own axes
// as the composed rotation says, whatever the tool pose.
TEST(SensorOrientationInBase, IsTheFlangeMountedSensorsOrientation) {
  const Eigen::Isometry3d X_flange_tool =
      Pose({0.32, 0, 0}, Ry(M_PI / 2));
  const Eigen::Isometry3d X_flange_sensor =
      Pose({0.06, 0, 0}, Ry(M_PI / 2) * Rz(M_PI / 6));
  // Flange x (the tool's approach direction) pointing down, then a turn.
  const Eigen::Isometry3d X_base_flange =
      Pose({1.6, 0.2, 0.9}, Rz(0.4) * Ry(M_PI / 2));
  const Eigen::Quaterniond q = SensorOrientationInBase(
      X_base_flange * X_flange_tool, X_flange_tool, X_flange_sensor);
  const Eigen::Matrix3d R_expected =
      (X_base_flange * X_flange_sensor).linear();
  EXPECT_LT((q.toRotationMatrix() - R_expected).norm(), 1e-12);
  // Gravity in the sensor: the sensor's z is flange x' (Ry 90° about y
  // maps z to x), pointing down, so gravity is +g along the sensor's z.
  const Eigen::Vector3d g_sensor =
      q.toRotationMatrix().transpose() * Eigen::Vector3d(0, 0, -9.81);
  EXPECT_NEAR(g_sensor.z(), 9.81, 1e-9);
}

class InsertSetupTest : public ::testing::Test {
 protected:
  // The tool at the target, z into the mount; contact 12 mm before it, 1 mm
  // to the side (the pins' cones take that).
  Eigen::Isometry3d X_world_base = Pose({-0.5, 2.0, 0.0}, Rz(-M_PI / 2));
  Eigen::Isometry3d X_base_tool_target =
      Pose({1.8, 0.1, 0.85}, Rz(0.3) * Ry(M_PI));
  Eigen::Isometry3d Contact(double back_m, double side_m) const {
    Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
    X.translation() = Eigen::Vector3d(side_m, 0, -back_m);
    return X_base_tool_target * X;
  }
};

TEST_F(InsertSetupTest, SeatDepthAndPinsInToolFromTheMeasuredMount) {
  const std::vector<Eigen::Vector3d> pins_tool = {{0.287, 0.0, 0.0},
                                                  {-0.287, 0.02, 0.0}};
  std::vector<Eigen::Vector3d> pins_world;
  for (const auto& p : pins_tool) {
    pins_world.push_back(X_world_base * X_base_tool_target * p);
  }
  auto setup = ComputeInsertSetup(X_world_base, X_base_tool_target,
                                  Contact(0.012, 0.001),
                                  Eigen::Vector3d::UnitZ(), pins_world);
  ASSERT_TRUE(setup.ok()) << setup.status();
  EXPECT_NEAR(setup->seat_depth_m, 0.012, 1e-12);
  ASSERT_EQ(setup->guide_pins_tool.size(), 2u);
  for (int i = 0; i < 2; ++i) {
    EXPECT_LT((setup->guide_pins_tool[i] - pins_tool[i]).norm(), 1e-12);
  }
}

TEST_F(InsertSetupTest, AContactNotBeforeTheTargetIsRefusedWithTheFigure) {
  auto behind = ComputeInsertSetup(X_world_base, X_base_tool_target,
                                   Contact(-0.003, 0), Eigen::Vector3d::UnitZ(),
                                   {});
  EXPECT_EQ(behind.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(behind.status().message(), HasSubstr("-3.0 mm along"));
  auto aside = ComputeInsertSetup(X_world_base, X_base_tool_target,
                                  Contact(0.01, 0.025), Eigen::Vector3d::UnitZ(),
                                  {});
  EXPECT_EQ(aside.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(aside.status().message(), HasSubstr("25.0 mm off"));
}

}  // namespace
}  // namespace visforce::coordinator
