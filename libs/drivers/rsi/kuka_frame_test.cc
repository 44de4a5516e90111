#include "libs/drivers/rsi/kuka_frame.h"

#include <Eigen/Geometry>
#include <cmath>

#include "gtest/gtest.h"

namespace visforce::drivers::rsi {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kDeg = kPi / 180.0;

// A RIst the controller sends (mm, deg) is the transform the pendant shows:
// translation in m, R = Rz(A) Ry(B) Rx(C).
TEST(KukaFrameTest, TelegramPoseIsThePendantTransform) {
  absl::StatusOr<RobotState> s = DecodeRobotState(
      "<Rob><RIst X=\"1500\" Y=\"-200\" Z=\"1750\" A=\"90\" B=\"0\" C=\"0\"/>"
      "<IPOC>1</IPOC></Rob>");
  ASSERT_TRUE(s.ok()) << s.status();
  const geometry::KukaFrame k = ToKukaFrame(*s->actual_pose);
  EXPECT_NEAR(k.x, 1.5, 1e-12);
  EXPECT_NEAR(k.y, -0.2, 1e-12);
  EXPECT_NEAR(k.z, 1.75, 1e-12);
  const Eigen::Isometry3d X = geometry::TransformFromKuka(k);
  EXPECT_TRUE(X.translation().isApprox(Eigen::Vector3d(1.5, -0.2, 1.75)));
  // A = 90 deg: the tool's X axis is the base's Y axis.
  EXPECT_TRUE((X.linear() * Eigen::Vector3d::UnitX())
                  .isApprox(Eigen::Vector3d::UnitY(), 1e-12));
}

TEST(KukaFrameTest, EachFieldKeepsItsPlace) {
  const geometry::KukaFrame k{0.1, 0.2, 0.3, 10 * kDeg, 20 * kDeg, 30 * kDeg};
  const CartesianPose p = ToCartesianPose(k);
  EXPECT_EQ(p.x, 0.1);
  EXPECT_EQ(p.y, 0.2);
  EXPECT_EQ(p.z, 0.3);
  EXPECT_EQ(p.a, 10 * kDeg);
  EXPECT_EQ(p.b, 20 * kDeg);
  EXPECT_EQ(p.c, 30 * kDeg);
  const geometry::KukaFrame back = ToKukaFrame(p);
  EXPECT_EQ(back.x, k.x);
  EXPECT_EQ(back.y, k.y);
  EXPECT_EQ(back.z, k.z);
  EXPECT_EQ(back.a, k.a);
  EXPECT_EQ(back.b, k.b);
  EXPECT_EQ(back.c, k.c);
}

// The twin writes a pose into RIst and motion reads it back: the same
// transform, to the wire's 6 decimals (1 nm, 1 µdeg).
TEST(KukaFrameTest, ThroughTheWireAndBack) {
  Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
  X.linear() = (Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitZ()) *
                Eigen::AngleAxisd(-0.2, Eigen::Vector3d::UnitY()) *
                Eigen::AngleAxisd(0.1, Eigen::Vector3d::UnitX()))
                   .toRotationMatrix();
  X.translation() = Eigen::Vector3d(1.2, 0.4, 1.1);
  RobotState state;
  state.actual_pose = ToCartesianPose(geometry::KukaFromTransform(X));
  state.ipoc = 7;
  absl::StatusOr<std::string> xml = EncodeRobotState(state);
  ASSERT_TRUE(xml.ok()) << xml.status();
  absl::StatusOr<RobotState> parsed = DecodeRobotState(*xml);
  ASSERT_TRUE(parsed.ok()) << parsed.status();
  const Eigen::Isometry3d Y =
      geometry::TransformFromKuka(ToKukaFrame(*parsed->actual_pose));
  EXPECT_LT((Y.translation() - X.translation()).norm(), 1e-8);
  EXPECT_LT((Y.linear() - X.linear()).cwiseAbs().maxCoeff(), 1e-7);
}

}  // namespace
}  // namespace visforce::drivers::rsi
