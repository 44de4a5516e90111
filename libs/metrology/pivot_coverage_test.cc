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
const Eigen::Vector3d kTip(0.004, -0.003, -0.152);
const Eigen::Vector3d kPivot(1.2, -0.4, 0.9);

// The probe at orientation R with its tip in the divot, the tracker's
// position error `noise` on the body origin.
Eigen::Isometry3d At(const Eigen::Matrix3d& R,
                     const Eigen::Vector3d& noise = Eigen::Vector3d::Zero()) {
  Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
  X.linear() = R;
  X.translation() = kPivot - R * kTip + noise;
  return X;
}

TEST(PivotCoverageTest, AConeSweptAllRoundIsEnough) {
  PivotCoverage c({});
  for (int i = 0; i < 480; ++i) c.Add(At(Tilted(kR0, 25 * kDeg, 2 * M_PI * i / 480)));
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
    c.Add(At(Rot(30 * kDeg * std::sin(2 * M_PI * i / 480),
                 Eigen::Vector3d::UnitX()) *
             kR0));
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
  for (int i = 0; i < 480; ++i) c.Add(At(Tilted(kR0, 5 * kDeg, 2 * M_PI * i / 480)));
  const PivotCoverageReport r = c.Evaluate();
  EXPECT_FALSE(r.enough);
  EXPECT_NEAR(r.rotation_range_rad, 10 * kDeg, 3 * kDeg);
  EXPECT_THAT(std::string(c.Check().message()),
              AllOf(HasSubstr("rotation range"), HasSubstr("of the 15.0 deg needed"),
                    HasSubstr("buckets of 5 deg of the 20 needed")));
}

TEST(PivotCoverageTest, PosesPiledInOneBucketAreNotASpread) {
  PivotCoverage c({});
  for (int i = 0; i < 2000; ++i) c.Add(At(kR0));  // resting
  for (int i = 0; i < 480; ++i) c.Add(At(Tilted(kR0, 25 * kDeg, 2 * M_PI * i / 480)));
  const PivotCoverageReport r = c.Evaluate();
  EXPECT_GT(r.largest_bucket_fraction, 0.8);
  EXPECT_FALSE(r.enough);
  EXPECT_THAT(std::string(c.Check().message()),
              HasSubstr("% of the poses in one bucket (at most 50%)"));
  // The same sweep without the rest is enough.
  PivotCoverage sweep({});
  for (int i = 0; i < 480; ++i) sweep.Add(At(Tilted(kR0, 25 * kDeg, 2 * M_PI * i / 480)));
  EXPECT_TRUE(sweep.Evaluate().enough);
}

TEST(PivotCoverageTest, ThePredictedTipPrecisionNeedsThousandsOfFrames) {
  // 0.6 mm per axis on the body origin, as the twin's tip scatters.
  std::mt19937 rng(3);
  std::normal_distribution<double> n(0, 0.6e-3);
  PivotCoverage c({});
  int i = 0;
  for (; i < 480; ++i) {
    c.Add(At(Tilted(kR0, 25 * kDeg, 2 * M_PI * i / 480),
             Eigen::Vector3d(n(rng), n(rng), n(rng))));
  }
  PivotCoverageReport r = c.Evaluate();
  EXPECT_TRUE(r.usable);
  EXPECT_FALSE(r.enough);
  EXPECT_TRUE(c.Check().ok());  // the solver would not refuse it
  // One sweep of 480 frames: ~0.09 mm.
  EXPECT_GT(r.tip_stddev_m, 0.06e-3);
  EXPECT_LT(r.tip_stddev_m, 0.15e-3);
  for (; i < 480 * 200 && !r.enough; ++i) {
    c.Add(At(Tilted(kR0, 25 * kDeg, 2 * M_PI * i / 480),
             Eigen::Vector3d(n(rng), n(rng), n(rng))));
    if (i % 480 == 0) r = c.Evaluate();
  }
  EXPECT_TRUE(r.enough);
  EXPECT_LE(r.tip_stddev_m, 0.03e-3);
  // As 1 / sqrt(n): (0.09 / 0.03)^2 = 9 sweeps.
  EXPECT_GE(i, 480 * 7);
  EXPECT_LE(i, 480 * 12 + 1);
  // No precision asked: enough as soon as usable.
  PivotCoverageOptions any;
  any.max_tip_stddev_m = 0;
  PivotCoverage d(any);
  for (int k = 0; k < 480; ++k) {
    d.Add(At(Tilted(kR0, 25 * kDeg, 2 * M_PI * k / 480),
             Eigen::Vector3d(n(rng), n(rng), n(rng))));
  }
  EXPECT_TRUE(d.Evaluate().enough);
}

TEST(PivotCoverageTest, TooFewPosesWhateverTheirSpread) {
  PivotCoverageOptions o;
  o.min_samples = 500;
  PivotCoverage c(o);
  for (int i = 0; i < 480; ++i) c.Add(At(Tilted(kR0, 25 * kDeg, 2 * M_PI * i / 480)));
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

TEST(ThinForDifferencesTest, KeepsPosesAtLeastTheAngleApart) {
  std::vector<Eigen::Isometry3d> X;
  for (int i = 0; i < 480; ++i) X.push_back(At(Tilted(kR0, 25 * kDeg, 2 * M_PI * i / 480)));
  const std::vector<Eigen::Isometry3d> kept = ThinForDifferences(X, 10 * kDeg);
  ASSERT_GT(kept.size(), 5u);
  EXPECT_LT(kept.size(), 40u);
  EXPECT_TRUE(kept.front().isApprox(X.front()));
  for (size_t i = 1; i < kept.size(); ++i) {
    EXPECT_GE(Eigen::AngleAxisd(kept[i - 1].linear().transpose() * kept[i].linear())
                  .angle(),
              10 * kDeg - 1e-9);
  }
  EXPECT_TRUE(ThinForDifferences({}, 0.1).empty());
}

BodyPose Pose(const std::string& body, int64_t frame, bool valid,
              const Eigen::Matrix3d& R) {
  BodyPose p;
  p.body = body;
  p.frame = frame;
  p.time_s = frame / 240.0;
  p.valid = valid;
  p.X_world_body = At(R);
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

// A session longer than the solver takes keeps its whole span at a lower
// rate: every other pose dropped each time the limit is reached.
TEST(PivotRecorderTest, ALongSessionIsThinnedNotCut) {
  PivotCoverageOptions never;
  never.max_tip_stddev_m = 1e-12;  // never enough: record all 1000
  PivotRecorder all("probe_body", never, 100);
  for (int frame = 0; frame < 1000; ++frame) {
    all.Add(Pose("probe_body", frame, true,
                 Tilted(kR0, 25 * kDeg, 2 * M_PI * frame / 480)));
  }
  EXPECT_EQ(all.valid_frames(), 1000);
  EXPECT_EQ(all.stride(), 16);  // thinned 4 times: 50 + 13 kept
  ASSERT_EQ(all.poses().size(), 63u);
  for (int i = 0; i < 63; ++i) {
    EXPECT_TRUE(all.poses()[i].isApprox(
        At(Tilted(kR0, 25 * kDeg, 2 * M_PI * (16 * i) / 480)), 1e-12))
        << i;
  }
}

// Frame-to-frame correlated noise: the predicted tip deviation grows with
// the square root of the variance factor, so the session runs longer.
TEST(PivotCoverageTest, CorrelatedNoiseWidensThePredictedTip) {
  PivotCoverageOptions white, correlated;
  correlated.variance_factor = 25;
  PivotCoverage a(white), b(correlated);
  std::mt19937 rng(3);
  std::normal_distribution<double> g(0, 0.3e-3);
  for (int i = 0; i < 2000; ++i) {
    const Eigen::Isometry3d X =
        At(Tilted(kR0, 25 * kDeg, 2 * M_PI * i / 480),
           Eigen::Vector3d(g(rng), g(rng), g(rng)));
    a.Add(X);
    b.Add(X);
  }
  EXPECT_NEAR(b.Evaluate().tip_stddev_m, 5 * a.Evaluate().tip_stddev_m,
              1e-9 * a.Evaluate().tip_stddev_m + 1e-15);
}

}  // namespace
}  // namespace visforce::metrology
