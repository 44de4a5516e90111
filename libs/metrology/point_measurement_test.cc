#include "libs/metrology/point_measurement.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <random>
#include <vector>

#include "libs/calibration/pivot.h"

namespace visforce::metrology {
namespace {

using ::testing::AllOf;
using ::testing::HasSubstr;

constexpr double kMm = 1e-3;
constexpr double kDeg = M_PI / 180;
constexpr double kRate = 240;

const Eigen::Vector3d kTip(0.004, -0.003, -0.152);

Eigen::Matrix3d Rot(const Eigen::Vector3d& v) {
  return v.norm() > 0
             ? Eigen::AngleAxisd(v.norm(), v.normalized()).toRotationMatrix()
             : Eigen::Matrix3d::Identity();
}

// A tracker: pose noise with 0.3 mm along world z (depth), 0.06 mm across,
// and 2 mrad of rotation.
class Tracker {
 public:
  explicit Tracker(uint32_t seed) : rng_(seed) {}
  Eigen::Isometry3d Measure(const Eigen::Isometry3d& X) {
    Eigen::Isometry3d out = X;
    out.linear() = Rot(2e-3 * Eigen::Vector3d(n_(rng_), n_(rng_), n_(rng_))) *
                   X.linear();
    out.translation() += Eigen::Vector3d(0.06 * kMm * n_(rng_),
                                         0.06 * kMm * n_(rng_),
                                         0.3 * kMm * n_(rng_));
    return out;
  }
  double Normal() { return n_(rng_); }

 private:
  std::mt19937 rng_;
  std::normal_distribution<double> n_;
};

TEST(PivotTipCovarianceTest, MatchesTheScatterOfSolvedTips) {
  const Eigen::Vector3d p_pivot(0.8, -0.3, 1.2);
  const int trials = 150;
  std::vector<Eigen::Vector3d> tips;
  Eigen::Matrix3d predicted = Eigen::Matrix3d::Zero();
  Tracker tracker(21);
  for (int trial = 0; trial < trials; ++trial) {
    std::vector<Eigen::Isometry3d> X;
    for (int i = 0; i < 300; ++i) {
      const double phi = 2 * M_PI * i / 300;
      Eigen::Isometry3d truth = Eigen::Isometry3d::Identity();
      truth.linear() =
          Rot(25 * kDeg * Eigen::Vector3d(std::cos(phi), std::sin(phi), 0));
      truth.translation() = p_pivot - truth.linear() * kTip;
      X.push_back(tracker.Measure(truth));
    }
    calibration::PivotOptions options;
    options.trim_outliers = false;
    auto r = calibration::SolvePivot(X, options);
    ASSERT_TRUE(r.ok()) << r.status();
    tips.push_back(r->p_probebody_tip);
    predicted += PivotTipCovariance(X, r->p_probebody_tip, r->p_world_pivot) /
                 trials;
  }
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const auto& t : tips) mean += t / trials;
  Eigen::Matrix3d scatter = Eigen::Matrix3d::Zero();
  for (const auto& t : tips) scatter += (t - mean) * (t - mean).transpose();
  scatter /= trials - 1;
  EXPECT_LT((mean - kTip).norm(), 0.02 * kMm);
  EXPECT_NEAR(std::sqrt(predicted.trace()), std::sqrt(scatter.trace()),
              0.15 * std::sqrt(scatter.trace()));
  for (int axis = 0; axis < 3; ++axis) {
    EXPECT_NEAR(std::sqrt(predicted(axis, axis)), std::sqrt(scatter(axis, axis)),
                0.25 * std::sqrt(scatter(axis, axis)))
        << axis;
  }
  EXPECT_EQ(PivotTipCovariance({}, kTip, p_pivot), Eigen::Matrix3d::Zero());
}

BodyPose Sample(const std::string& body, int64_t frame,
                const Eigen::Isometry3d& X, bool valid = true) {
  BodyPose p;
  p.body = body;
  p.frame = frame;
  p.time_s = 7 + frame / kRate;
  p.valid = valid;
  p.X_world_body = X;
  return p;
}

// The robot carries ee_body (and the workpiece) slowly while the probe
// rests in a hole of the workpiece: the probe's orientation is the hand's,
// its tip in the hole.
struct Scene {
  Eigen::Vector3d p_body_hole = Eigen::Vector3d(0.12, -0.21, 0.3);
  Eigen::Isometry3d X_world_body(double t) const {
    Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
    X.linear() = Rot(Eigen::Vector3d(0.3, -0.2, 0.05 * t));
    X.translation() = Eigen::Vector3d(1.5 + 0.01 * t, -0.4, 0.9);
    return X;
  }
  Eigen::Isometry3d X_world_probebody(double t) const {
    Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
    X.linear() = Rot(Eigen::Vector3d(2.0, 0.4, -0.3));
    X.translation() = X_world_body(t) * p_body_hole - X.linear() * kTip;
    return X;
  }
};

TEST(PointMeasurementTest, AHoleOnAMovingBodyIsMeasuredInTheBody) {
  const Scene scene;
  ProbeTipModel tip{"probe_tip-000001", "probe_body", kTip,
                    Eigen::Matrix3d::Zero()};
  int covered = 0;
  const int seeds = 40;
  for (uint32_t seed = 1; seed <= seeds; ++seed) {
    Tracker tracker(seed);
    PointMeasurement m(tip, "ee_body", {});
    absl::StatusOr<bool> done = false;
    int64_t frame = 0;
    for (; frame < 5 * kRate; ++frame) {
      const double t = frame / kRate;
      done = m.Add(Sample("ee_body", frame, tracker.Measure(scene.X_world_body(t))));
      ASSERT_TRUE(done.ok()) << done.status();
      if (*done) break;
      done = m.Add(
          Sample("probe_body", frame, tracker.Measure(scene.X_world_probebody(t))));
      ASSERT_TRUE(done.ok()) << done.status();
      if (*done) break;
    }
    ASSERT_TRUE(*done) << seed;
    const MeasuredTip r = m.Result();
    ASSERT_TRUE(r.body.has_value());
    EXPECT_NEAR(r.elapsed_s, 1.0, 0.1);
    EXPECT_NEAR(r.body->noise.samples, kRate + 1, 1);
    bool inside = true;
    const Eigen::Vector3d e = r.body->position - scene.p_body_hole;
    for (int axis = 0; axis < 3; ++axis) {
      inside &= std::abs(e[axis]) <= 3 * std::sqrt(r.body->covariance(axis, axis));
    }
    covered += inside;
    // In world the point is where the hole was over the window (it moved
    // 10 mm/s): its centre, half a second before the last frame.
    const Eigen::Vector3d p_world_mid =
        scene.X_world_body(r.last_time_s - 7 - 0.5) * scene.p_body_hole;
    EXPECT_LT((r.world.position - p_world_mid).norm(), 0.5 * kMm);
  }
  EXPECT_GE(covered, seeds - 1);
}

TEST(PointMeasurementTest, TheTipCalibrationsUncertaintyIsIncluded) {
  const Scene scene;
  const Eigen::Matrix3d tip_cov =
      Eigen::Vector3d(0.1 * kMm, 0.2 * kMm, 0.5 * kMm).cwiseAbs2().asDiagonal();
  PointMeasurement with({"t", "probe_body", kTip, tip_cov}, "", {});
  Tracker tracker(5);
  int64_t frame = 0;
  absl::StatusOr<bool> done = false;
  while (!*done && frame < 5 * kRate) {
    done = with.Add(Sample("probe_body", frame,
                           tracker.Measure(scene.X_world_probebody(0))));
    ASSERT_TRUE(done.ok());
    ++frame;
  }
  ASSERT_TRUE(*done);
  const MeasuredTip r = with.Result();
  EXPECT_FALSE(r.body.has_value());
  const Eigen::Matrix3d R = scene.X_world_probebody(0).linear();
  const Eigen::Matrix3d expected = R * tip_cov * R.transpose();
  EXPECT_LT((r.world.covariance - r.world.noise.covariance - expected).norm(),
            0.02 * expected.norm());
}

// Feeds frames of the probe at pose(frame), tracked while tracked(frame),
// until the measurement refuses; it must not take the point.
absl::Status FeedUntilRefused(
    PointMeasurement& m, uint32_t seed,
    const std::function<Eigen::Isometry3d(int64_t)>& pose,
    const std::function<bool(int64_t)>& tracked = [](int64_t) { return true; }) {
  Tracker tracker(seed);
  for (int64_t frame = 0; frame < 10 * kRate; ++frame) {
    absl::StatusOr<bool> done = m.Add(
        Sample("probe_body", frame, tracker.Measure(pose(frame)), tracked(frame)));
    if (!done.ok()) return done.status();
    EXPECT_FALSE(*done) << "took the point at frame " << frame;
  }
  return absl::OkStatus();
}

Eigen::Isometry3d At(const Eigen::Vector3d& t) {
  Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
  X.translation() = t;
  return X;
}

TEST(PointMeasurementTest, ADriftingHandTimesOutSayingHowStillItGot) {
  PointMeasurementOptions o;
  o.timeout_s = 3;
  PointMeasurement m({"t", "probe_body", kTip, {}}, "", o);
  const absl::Status status = FeedUntilRefused(m, 8, [](int64_t frame) {
    return At(Eigen::Vector3d(3 * kMm * frame / kRate, 0, 1));
  });
  EXPECT_EQ(status.code(), absl::StatusCode::kDeadlineExceeded);
  EXPECT_THAT(std::string(status.message()),
              AllOf(HasSubstr("not still for 1.0 s within 0.20 mm in 3.0"),
                    HasSubstr("the stillest window drifted 1.")));
}

TEST(PointMeasurementTest, ALostProbeIsAnErrorNotAnAverage) {
  PointMeasurementOptions o;
  o.lost_timeout_s = 0.5;
  PointMeasurement m({"t", "probe_body", kTip, {}}, "", o);
  // Visible for 0.8 s, then occluded.
  const absl::Status status = FeedUntilRefused(
      m, 9, [](int64_t) { return At({0, 0, 0}); },
      [](int64_t frame) { return frame < 0.8 * kRate; });
  EXPECT_EQ(status.code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(std::string(status.message()),
              HasSubstr("probe_body \"probe_body\" lost"));
  EXPECT_GT(m.invalid_frames(), 0.5 * kRate - 2);
}

TEST(PointMeasurementTest, ThePreviousPointIsNotTakenAgain) {
  PointMeasurementOptions o;
  o.timeout_s = 2;
  o.min_travel_m = 10 * kMm;
  const Eigen::Vector3d previous = Eigen::Vector3d(0, 0, 1) + kTip;
  PointMeasurement m({"t", "probe_body", kTip, {}}, "", o, previous);
  const absl::Status status =
      FeedUntilRefused(m, 10, [](int64_t) { return At({0, 0, 1}); });
  EXPECT_EQ(status.code(), absl::StatusCode::kDeadlineExceeded);
  EXPECT_THAT(std::string(status.message()),
              HasSubstr("it never left the previous point (by more than 10 mm)"));
}

}  // namespace
}  // namespace visforce::metrology
