#include "libs/metrology/probe_samples.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>

namespace visforce::metrology {
namespace {

using ::testing::AllOf;
using ::testing::HasSubstr;

const Eigen::Vector3d kTip(0.004, -0.003, -0.152);

Eigen::Isometry3d Pose(double angle, const Eigen::Vector3d& axis,
                       const Eigen::Vector3d& t) {
  Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
  X.linear() = Eigen::AngleAxisd(angle, axis.normalized()).toRotationMatrix();
  X.translation() = t;
  return X;
}

BodyPose Sample(const std::string& body, int64_t frame, bool valid,
                const Eigen::Isometry3d& X = Eigen::Isometry3d::Identity()) {
  BodyPose p;
  p.body = body;
  p.frame = frame;
  p.time_s = 100 + frame / 240.0;
  p.valid = valid;
  p.X_world_body = X;
  return p;
}

TEST(ProbeTipFramesTest, TheTipOfEachValidFrameInWorld) {
  ProbeTipFrames frames("probe_body", kTip, "", 1.0);
  const Eigen::Isometry3d X = Pose(0.4, {1, 0, 1}, {1, 2, 0.5});
  auto e = frames.Add(Sample("probe_body", 7, true, X));
  ASSERT_TRUE(e.ok()) << e.status();
  ASSERT_EQ(e->kind, FrameEvent::kTip);
  EXPECT_EQ(e->tip.frame, 7);
  EXPECT_TRUE(e->tip.p_world_tip.isApprox(X.linear() * kTip + X.translation()));
  // Another body's samples are not ours.
  e = frames.Add(Sample("ee_body", 8, true));
  ASSERT_TRUE(e.ok());
  EXPECT_EQ(e->kind, FrameEvent::kNone);
  e = frames.Add(Sample("probe_body", 8, false));
  ASSERT_TRUE(e.ok());
  EXPECT_EQ(e->kind, FrameEvent::kInvalid);
  EXPECT_EQ(frames.tips(), 1);
  EXPECT_EQ(frames.invalid_frames(), 1);
}

TEST(ProbeTipFramesTest, PairsWithTheReferenceBodyByFrameNumber) {
  ProbeTipFrames frames("probe_body", kTip, "ee_body", 1.0);
  const Eigen::Isometry3d X_probe = Pose(0.4, {1, 0, 1}, {1, 2, 0.5});
  const Eigen::Isometry3d X_body = Pose(-1.1, {0, 1, 1}, {0.7, -1, 0.9});
  // ee_body first (tracking streams bodies in name order), then the probe.
  auto e = frames.Add(Sample("ee_body", 10, true, X_body));
  ASSERT_TRUE(e.ok());
  EXPECT_EQ(e->kind, FrameEvent::kNone);
  e = frames.Add(Sample("probe_body", 10, true, X_probe));
  ASSERT_TRUE(e.ok());
  ASSERT_EQ(e->kind, FrameEvent::kTip);
  const Eigen::Vector3d p_world = X_probe * kTip;
  EXPECT_TRUE(e->tip.p_world_tip.isApprox(p_world));
  EXPECT_TRUE(e->tip.p_body_tip.isApprox(X_body.inverse() * p_world));
  EXPECT_TRUE(e->tip.X_world_body.isApprox(X_body));

  // A body pose is never paired with another frame's probe pose: frame 11
  // lacks its probe sample, so frame 12's first sample ends it, invalid.
  e = frames.Add(Sample("ee_body", 11, true, X_body));
  ASSERT_TRUE(e.ok());
  EXPECT_EQ(e->kind, FrameEvent::kNone);
  e = frames.Add(Sample("probe_body", 12, true, X_probe));
  ASSERT_TRUE(e.ok());
  EXPECT_EQ(e->kind, FrameEvent::kInvalid);
  e = frames.Add(Sample("ee_body", 12, true, X_body));
  ASSERT_TRUE(e.ok());
  EXPECT_EQ(e->kind, FrameEvent::kTip);
  EXPECT_EQ(e->tip.frame, 12);
  // The reference body not tracked: no tip.
  ASSERT_TRUE(frames.Add(Sample("ee_body", 13, false)).ok());
  e = frames.Add(Sample("probe_body", 13, true, X_probe));
  ASSERT_TRUE(e.ok());
  EXPECT_EQ(e->kind, FrameEvent::kInvalid);
  EXPECT_EQ(frames.tips(), 2);
  EXPECT_EQ(frames.invalid_frames(), 2);
}

TEST(ProbeTipFramesTest, ALostBodyIsAnErrorNamingItAndSinceWhen) {
  ProbeTipFrames frames("probe_body", kTip, "ee_body", 0.5);
  frames.Arm();
  int64_t frame = 1;
  for (; frame <= 24; ++frame) {
    ASSERT_TRUE(frames.Add(Sample("ee_body", frame, true)).ok());
    ASSERT_TRUE(frames.Add(Sample("probe_body", frame, true)).ok());
  }
  // ee_body occluded: errors once 0.5 s have passed without a tip.
  absl::Status lost;
  for (; frame <= 24 + 240 && lost.ok(); ++frame) {
    lost = frames.Add(Sample("ee_body", frame, false)).status();
    if (lost.ok()) lost = frames.Add(Sample("probe_body", frame, true)).status();
  }
  EXPECT_EQ(lost.code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_NEAR(frame, 24 + 0.5 * 240 + 2, 2);
  EXPECT_THAT(std::string(lost.message()),
              AllOf(HasSubstr("relative_to_body \"ee_body\" lost: not tracked "
                              "for 0.5"),
                    HasSubstr("since frame 24"), HasSubstr("cameras' view")));
}

TEST(ProbeTipFramesTest, UntrackedBeforeArmingIsOnlyCounted) {
  ProbeTipFrames frames("probe_body", kTip, "", 0.25);
  // On the way to the point, out of view for 2 s: no error.
  for (int64_t frame = 0; frame < 480; ++frame) {
    auto e = frames.Add(Sample("probe_body", frame, false));
    ASSERT_TRUE(e.ok()) << e.status();
    EXPECT_EQ(e->kind, FrameEvent::kInvalid);
  }
  EXPECT_EQ(frames.invalid_frames(), 480);
  ASSERT_TRUE(frames.Add(Sample("probe_body", 480, true)).ok());
  frames.Arm();
  absl::Status lost;
  int64_t frame = 481;
  for (; frame < 960 && lost.ok(); ++frame) {
    lost = frames.Add(Sample("probe_body", frame, false)).status();
  }
  EXPECT_EQ(lost.code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(std::string(lost.message()),
              AllOf(HasSubstr("probe_body \"probe_body\" lost"),
                    HasSubstr("since frame 480")));
  EXPECT_NEAR(frame, 480 + 0.25 * 240 + 1, 2);
}

}  // namespace
}  // namespace visforce::metrology
