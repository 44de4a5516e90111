#include "libs/geometry/proto_conversions.h"

#include <cmath>
#include <limits>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

namespace visforce::geometry {
namespace {

using ::testing::HasSubstr;

TEST(ProtoConversions, PoseRoundTripKeepsFramesAndValues) {
  Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
  X.linear() =
      Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, 3).normalized()).matrix();
  X.translation() = Eigen::Vector3d(1.5, -0.25, 0.75);
  const v1::Pose p = ToProto(X, "world", "base");
  EXPECT_EQ(p.parent_frame(), "world");
  EXPECT_EQ(p.child_frame(), "base");
  EXPECT_DOUBLE_EQ(p.position().x(), 1.5);
  auto back = FromProto(p, "X_world_base", "world", "base");
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_TRUE(back->isApprox(X, 1e-15));
}

TEST(ProtoConversions, QuaternionFieldOrderIsWxyz) {
  // 90 deg about z: w = cos 45, z = sin 45.
  const Eigen::Quaterniond q(Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitZ()));
  const v1::Quaternion p = ToProto(q);
  EXPECT_NEAR(p.w(), std::sqrt(0.5), 1e-15);
  EXPECT_NEAR(p.z(), std::sqrt(0.5), 1e-15);
  EXPECT_EQ(p.x(), 0);
  v1::Pose pose;
  *pose.mutable_orientation() = p;
  auto X = FromProto(pose, "X");
  ASSERT_TRUE(X.ok());
  EXPECT_TRUE((X->linear() * Eigen::Vector3d::UnitX())
                  .isApprox(Eigen::Vector3d::UnitY(), 1e-15));
}

TEST(ProtoConversions, RefusesWrongFramesUnsetAndNonUnitRotations) {
  v1::Pose p = ToProto(Eigen::Isometry3d::Identity(), "base", "world");
  auto wrong = FromProto(p, "X_world_base", "world", "base");
  ASSERT_FALSE(wrong.ok());
  EXPECT_THAT(std::string(wrong.status().message()),
              HasSubstr("X_world_base.parent_frame is \"base\", expected \"world\""));
  v1::Pose unset;
  auto u = FromProto(unset, "X_base_tool");
  ASSERT_FALSE(u.ok());
  EXPECT_THAT(std::string(u.status().message()),
              HasSubstr("X_base_tool.orientation: not set"));
  v1::Pose scaled = ToProto(Eigen::Isometry3d::Identity(), "", "");
  scaled.mutable_orientation()->set_w(1.01);
  auto s = FromProto(scaled, "X");
  ASSERT_FALSE(s.ok());
  EXPECT_THAT(std::string(s.status().message()), HasSubstr("|q| = 1.01"));
  v1::Pose nan = ToProto(Eigen::Isometry3d::Identity(), "", "");
  nan.mutable_position()->set_y(std::numeric_limits<double>::quiet_NaN());
  auto n = FromProto(nan, "X");
  ASSERT_FALSE(n.ok());
  EXPECT_THAT(std::string(n.status().message()), HasSubstr("X.position"));
  // Frames left empty by a script are accepted.
  auto empty = FromProto(ToProto(Eigen::Isometry3d::Identity(), "", ""), "X",
                         "world", "base");
  EXPECT_TRUE(empty.ok());
}

TEST(ProtoConversions, MatrixIsRowMajorAndNeedsNineValues) {
  Eigen::Matrix3d m;
  m << 1, 2, 3, 4, 5, 6, 7, 8, 9;
  const v1::Matrix3 p = ToProto(m);
  ASSERT_EQ(p.row_major_size(), 9);
  EXPECT_EQ(p.row_major(1), 2);  // row 0, column 1
  EXPECT_EQ(p.row_major(3), 4);  // row 1, column 0
  auto back = FromProto(p, "R");
  ASSERT_TRUE(back.ok());
  EXPECT_EQ(*back, m);
  v1::Matrix3 short_m;
  short_m.add_row_major(1);
  auto bad = FromProto(short_m, "paper_rotation");
  ASSERT_FALSE(bad.ok());
  EXPECT_THAT(std::string(bad.status().message()),
              HasSubstr("paper_rotation.row_major: 1 values, need 9"));
}

TEST(ProtoConversions, JointsNeedSixFiniteValues) {
  const Joints q = {0.1, -1.5, 1.4, 0, 0.3, -0.2};
  auto back = FromProto(ToProto(q), "target");
  ASSERT_TRUE(back.ok());
  EXPECT_EQ(*back, q);
  v1::JointPositions five;
  for (int i = 0; i < 5; ++i) five.add_positions(0);
  EXPECT_THAT(std::string(FromProto(five, "target").status().message()),
              HasSubstr("5 values, need 6"));
  v1::JointPositions inf = ToProto(q);
  inf.set_positions(3, std::numeric_limits<double>::infinity());
  EXPECT_THAT(std::string(FromProto(inf, "target").status().message()),
              HasSubstr("positions[3] (A4)"));
}

TEST(ProtoConversions, WrenchTwistAndKukaRoundTrip) {
  const Wrench w{Eigen::Vector3d(1, 2, -294.3), Eigen::Vector3d(0.1, -3, 0)};
  auto wb = FromProto(ToProto(w, "sensor"), "F_sensor", "sensor");
  ASSERT_TRUE(wb.ok());
  EXPECT_EQ(wb->force, w.force);
  EXPECT_EQ(wb->torque, w.torque);
  EXPECT_FALSE(FromProto(ToProto(w, "tool"), "F_sensor", "sensor").ok());
  const Twist t{Eigen::Vector3d(0, 0, 0.01), Eigen::Vector3d(0.1, 0, 0)};
  auto tb = FromProto(ToProto(t, "tool"), "V_tool", "tool");
  ASSERT_TRUE(tb.ok());
  EXPECT_EQ(tb->linear, t.linear);
  const KukaFrame k{1.9557, 0.2872, 0.5118, -1.726, 0.0157, -1.567};
  auto kb = FromProto(ToProto(k), "kuka");
  ASSERT_TRUE(kb.ok());
  EXPECT_EQ(kb->a, k.a);
  EXPECT_EQ(kb->z, k.z);
}

}  // namespace
}  // namespace visforce::geometry
