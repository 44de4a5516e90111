#include "libs/metrology/pivot_coverage.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <random>

namespace visforce::metrology {
namespace {

using ::testing::AllOf;
using ::testing::HasSubstr;
using ::testing::Not;

constexpr double kDeg = M_PI / 180;

Eigen::Matrix3d Rot(double angle, const Eigen::Vector3d& axis) {
  return Eigen::AngleAxisd(angle, axis.normalized()).toRotationMatrix();
}

// The probe's shaft tilted by `tilt` towards azimuth phi, about a start
// orientation R0 (shaft = body z).
Eigen::Matrix3d Tilted(const Eigen::Matrix3d& R0, double tilt, double phi) {
  const Eigen::Vector3d axis(std::cos(phi), std::sin(phi), 0);
  return Rot(tilt, axis) * R0;
}

const Eigen::Matrix3d kR0 = Rot(0.7, Eigen::Vector3d(1, 2, 3));

TEST(PivotCoverageTest, AConeSweptAllRoundIsEnough) {
  PivotCoverage c({});
  for (int i = 0; i < 480; ++i) c.Add(Tilted(kR0, 25 * kDeg, 2 * M_PI * i / 480));
  const PivotCoverageReport r = c.Evaluate();
  EXPECT_TRUE(r.enough);
  EXPECT_EQ(r.samples, 480);
  // Opposite sides of the cone: twice the tilt (within a bucket).
  EXPECT_NEAR(r.rotation_range_rad, 50 * kDeg, 5 * kDeg);
  EXPECT_GT(r.axis_spread, 0.85);  // 1 but for the bucket grid
  EXPECT_GE(r.buckets, 20);
  EXPECT_LT(r.largest_bucket_fraction, 0.1);
  EXPECT_TRUE(c.Check().ok());
}

TEST(PivotCoverageTest, RockingInOnePlaneIsOneAxis) {
  PivotCoverage c({});
  for (int i = 0; i < 960; ++i) {
    c.Add(Rot(30 * kDeg * std::sin(2 * M_PI * i / 480), Eigen::Vector3d::UnitX()) *
          kR0);
  }
  const PivotCoverageReport r = c.Evaluate();
  EXPECT_FALSE(r.enough);
  EXPECT_GT(r.rotation_range_rad, 50 * kDeg);  // range alone is not enough
  EXPECT_LT(r.axis_spread, 0.05);
  EXPECT_THAT(std::string(c.Check().message()),
              AllOf(HasSubstr("axis spread 0.0"), HasSubstr("one axis only"),
                    Not(HasSubstr("rotation range"))));
  EXPECT_EQ(c.Check().code(), absl::StatusCode::kFailedPrecondition);
}

TEST(PivotCoverageTest, ASmallConeSaysHowFarShortItIs) {
  PivotCoverage c({});
  for (int i = 0; i < 480; ++i) c.Add(Tilted(kR0, 5 * kDeg, 2 * M_PI * i / 480));
  const PivotCoverageReport r = c.Evaluate();
  EXPECT_FALSE(r.enough);
  EXPECT_NEAR(r.rotation_range_rad, 10 * kDeg, 3 * kDeg);
  EXPECT_THAT(std::string(c.Check().message()),
              AllOf(HasSubstr("rotation range"), HasSubstr("of the 15.0 deg needed"),
                    HasSubstr("buckets of 5 deg of the 20 needed")));
}

TEST(PivotCoverageTest, PosesPiledInOneBucketAreNotASpread) {
  PivotCoverage c({});
  for (int i = 0; i < 2000; ++i) c.Add(kR0);  // resting
  for (int i = 0; i < 480; ++i) c.Add(Tilted(kR0, 25 * kDeg, 2 * M_PI * i / 480));
  const PivotCoverageReport r = c.Evaluate();
  EXPECT_GT(r.largest_bucket_fraction, 0.8);
  EXPECT_FALSE(r.enough);
  EXPECT_THAT(std::string(c.Check().message()),
              HasSubstr("% of the poses in one bucket (at most 50%)"));
  // The same sweep without the rest is enough.
  PivotCoverage sweep({});
  for (int i = 0; i < 480; ++i) sweep.Add(Tilted(kR0, 25 * kDeg, 2 * M_PI * i / 480));
  EXPECT_TRUE(sweep.Evaluate().enough);
}

TEST(PivotCoverageTest, TooFewPosesWhateverTheirSpread) {
  PivotCoverageOptions o;
  o.min_samples = 500;
  PivotCoverage c(o);
  for (int i = 0; i < 480; ++i) c.Add(Tilted(kR0, 25 * kDeg, 2 * M_PI * i / 480));
  EXPECT_FALSE(c.Evaluate().enough);
  EXPECT_THAT(std::string(c.Check().message()),
              HasSubstr("480 valid probe poses of the 500 needed"));
}

TEST(PivotCoverageTest, OptionsAreChecked) {
  EXPECT_TRUE(CheckPivotCoverageOptions({}).ok());
  PivotCoverageOptions o;
  o.bucket_size_rad = 0;
  EXPECT_THAT(std::string(CheckPivotCoverageOptions(o).message()),
              HasSubstr("bucket_size_rad"));
  o = {};
  o.max_bucket_fraction = 1.5;
  EXPECT_EQ(CheckPivotCoverageOptions(o).code(),
            absl::StatusCode::kInvalidArgument);
  o = {};
  o.min_samples = 2;
  EXPECT_THAT(std::string(CheckPivotCoverageOptions(o).message()),
              HasSubstr("min_samples"));
}

BodyPose Pose(const std::string& body, int64_t frame, bool valid,
              const Eigen::Matrix3d& R) {
  BodyPose p;
  p.body = body;
  p.frame = frame;
  p.time_s = frame / 240.0;
  p.valid = valid;
  p.X_world_body.linear() = R;
  return p;
}

TEST(PivotRecorderTest, StopsOnceEnoughAndKeepsOnlyValidPosesOfItsBody) {
  PivotRecorder rec("probe_body", {});
  int frame = 0;
  bool enough = false;
  for (; frame < 2000 && !enough; ++frame) {
    rec.Add(Pose("ee_body", frame, true, Eigen::Matrix3d::Identity()));
    if (frame % 10 == 3) {
      rec.Add(Pose("probe_body", frame, false, Eigen::Matrix3d::Identity()));
      continue;
    }
    enough = rec.Add(
        Pose("probe_body", frame, true, Tilted(kR0, 25 * kDeg, 2 * M_PI * frame / 480)));
  }
  EXPECT_TRUE(enough);
  // Enough after about one sweep (480 frames), judged every 12 poses.
  EXPECT_LT(frame, 600);
  EXPECT_GT(frame, 200);
  EXPECT_EQ(rec.invalid_frames(), (frame + 6) / 10);
  EXPECT_EQ(static_cast<int64_t>(rec.poses().size()), frame - rec.invalid_frames());
  EXPECT_TRUE(rec.Check().ok());
}

TEST(PivotRecorderTest, AProbeNeverSeenIsSaidSo) {
  PivotRecorder rec("probe_body", {});
  for (int frame = 0; frame < 100; ++frame) {
    rec.Add(Pose("probe_body", frame, false, Eigen::Matrix3d::Identity()));
  }
  EXPECT_EQ(rec.Check().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(std::string(rec.Check().message()),
              HasSubstr("probe_body \"probe_body\" was not tracked in any of "
                        "the 100 frames recorded"));
  PivotRecorder still("probe_body", {});
  for (int frame = 0; frame < 300; ++frame) {
    still.Add(Pose("probe_body", frame, true, kR0));
  }
  EXPECT_THAT(std::string(still.Check().message()),
              AllOf(HasSubstr("rotation range 0.0 deg"),
                    HasSubstr("(300 valid and 0 untracked frames recorded)")));
}

}  // namespace
}  // namespace visforce::metrology
