#include "libs/calibration/pivot.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <random>
#include <vector>

#include "absl/strings/str_format.h"
#include "libs/geometry/statistics.h"

namespace visforce::calibration {
namespace {

using geometry::Median;
using ::testing::ElementsAre;
using ::testing::HasSubstr;

constexpr double kDeg = M_PI / 180.0;
constexpr double kMm = 1e-3;

Eigen::Matrix3d Rot(double angle, const Eigen::Vector3d& axis) {
  return Eigen::AngleAxisd(angle, axis.normalized()).toRotationMatrix();
}
Eigen::Matrix3d Rot(const Eigen::Vector3d& v) {
  return v.norm() > 0 ? Rot(v.norm(), v) : Eigen::Matrix3d::Identity();
}

Eigen::Isometry3d Pose(const Eigen::Matrix3d& R, const Eigen::Vector3d& t) {
  Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
  X.linear() = R;
  X.translation() = t;
  return X;
}

struct PivotNoise {
  double lateral_m = 0;     // tracker position sigma across the camera axis
  double depth_factor = 1;  // along the camera axis (world z here) / lateral
  double rotation_rad = 0;  // tracker orientation sigma
};

struct PivotScenario {
  Eigen::Vector3d p_tip;    // truth, probe_body
  Eigen::Vector3d p_pivot;  // truth, world
  std::vector<Eigen::Isometry3d> X;
};

// The probe tilted about its tip by up to max_tilt in random directions and
// spun about its own axis by up to max_spin; cameras look along world z.
PivotScenario MakePivot(uint32_t seed, int n, double max_tilt, double max_spin,
                        const PivotNoise& noise) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-1, 1);
  std::normal_distribution<double> g(0, 1);
  auto gauss3 = [&] { return Eigen::Vector3d(g(rng), g(rng), g(rng)); };
  PivotScenario s;
  s.p_tip =
      Eigen::Vector3d(0.01 * u(rng), 0.01 * u(rng), -0.18 + 0.02 * u(rng));
  s.p_pivot =
      Eigen::Vector3d(1.0 + 0.2 * u(rng), 0.2 * u(rng), 0.5 + 0.1 * u(rng));
  // Probe upright: its tip axis (p_tip direction) points down the world z.
  const Eigen::Matrix3d R0 =
      Eigen::Quaterniond::FromTwoVectors(s.p_tip, -Eigen::Vector3d::UnitZ())
          .toRotationMatrix();
  const Eigen::Vector3d sigma(noise.lateral_m, noise.lateral_m,
                              noise.lateral_m * noise.depth_factor);
  for (int i = 0; i < n; ++i) {
    const double azimuth = M_PI * u(rng);
    const double tilt = max_tilt * 0.5 * (1 + u(rng));
    const Eigen::Matrix3d R =
        Rot(tilt, Eigen::Vector3d(std::cos(azimuth), std::sin(azimuth), 0)) *
        R0 * Rot(max_spin * u(rng), s.p_tip);
    const Eigen::Vector3d t = s.p_pivot - R * s.p_tip;  // eq. 15
    s.X.push_back(Pose(R * Rot(noise.rotation_rad * gauss3()),
                       t + sigma.cwiseProduct(gauss3())));
  }
  return s;
}

PivotNoise RandomNoise(uint32_t seed) {
  std::mt19937 rng(seed * 31u + 5);
  std::uniform_real_distribution<double> u(0, 1);
  PivotNoise n;
  n.lateral_m = (0.1 + 0.4 * u(rng)) * kMm;
  n.depth_factor = 1 + 5 * u(rng);
  n.rotation_rad = n.lateral_m / 0.1;
  return n;
}

TEST(PivotTest, HandBuiltThreePoses) {
  // Tip 0.1 m along probe z, pivot at the world origin; orientations I,
  // Rx(90), Ry(90): t_i = -R_i p_tip.
  const Eigen::Vector3d tip(0, 0, 0.1);
  std::vector<Eigen::Isometry3d> X;
  for (const Eigen::Matrix3d& R : {Eigen::Matrix3d(Eigen::Matrix3d::Identity()),
                                   Rot(90 * kDeg, Eigen::Vector3d::UnitX()),
                                   Rot(90 * kDeg, Eigen::Vector3d::UnitY())}) {
    X.push_back(Pose(R, -R * tip));
  }
  for (PivotMethod m : {PivotMethod::kDifference, PivotMethod::kLeastSquares}) {
    PivotOptions o;
    o.method = m;
    absl::StatusOr<PivotResult> r = SolvePivot(X, o);
    ASSERT_TRUE(r.ok()) << r.status();
    EXPECT_EQ(r->method, m);
    EXPECT_LT((r->p_probebody_tip - tip).norm(), 1e-12);
    EXPECT_LT(r->p_world_pivot.norm(), 1e-12);
    EXPECT_NEAR(r->rotation_range_rad, 120 * kDeg, 1e-9);  // Rx(90)^T Ry(90)
    EXPECT_LT(r->rms_3d_m, 1e-12);
  }
}

TEST(PivotTest, BothFormulationsExactWithoutNoise) {
  const PivotScenario s = MakePivot(1, 30, 30 * kDeg, 45 * kDeg, {});
  for (PivotMethod m : {PivotMethod::kDifference, PivotMethod::kLeastSquares}) {
    for (PivotPairing p :
         {PivotPairing::kConsecutive, PivotPairing::kAllPairs}) {
      PivotOptions o;
      o.method = m;
      o.pairing = p;
      absl::StatusOr<PivotResult> r = SolvePivot(s.X, o);
      ASSERT_TRUE(r.ok()) << r.status();
      EXPECT_LT((r->p_probebody_tip - s.p_tip).norm(), 1e-10);
      EXPECT_LT((r->p_world_pivot - s.p_pivot).norm(), 1e-10);
      EXPECT_LT(r->rms_3d_m, 1e-10);
      EXPECT_TRUE(r->dropped_indices.empty());
      EXPECT_EQ(r->num_samples_used, 30);
      EXPECT_LT(r->condition_number, 3.0);
      EXPECT_GT(r->rotation_range_rad, 30 * kDeg);
    }
  }
}

TEST(PivotTest, AllPairsDifferenceEqualsLeastSquares) {
  // sum_{i<j} |x_i - x_j|^2 = n sum_i |x_i - mean|^2: over all pairs the
  // difference form (eq. 21) is the full least squares with the pivot
  // eliminated.
  const PivotScenario s =
      MakePivot(2, 25, 30 * kDeg, 30 * kDeg, RandomNoise(2));
  PivotOptions o;
  o.trim_outliers = false;
  o.pairing = PivotPairing::kAllPairs;
  absl::StatusOr<PivotResult> d = SolvePivotDifference(s.X, o);
  absl::StatusOr<PivotResult> l = SolvePivotLeastSquares(s.X, o);
  ASSERT_TRUE(d.ok() && l.ok());
  EXPECT_LT((d->p_probebody_tip - l->p_probebody_tip).norm(), 1e-10);
  EXPECT_LT((d->p_world_pivot - l->p_world_pivot).norm(), 1e-10);
  EXPECT_GT((l->p_probebody_tip - s.p_tip).norm(), 1e-6);  // noise is there
}

TEST(PivotTest, LeastSquaresBeatsOrEqualsDifferenceOverSeeds) {
  constexpr int kSeeds = 200;
  std::vector<double> tip_diff, tip_ls, pivot_diff, pivot_ls, rms_ls;
  for (int seed = 0; seed < kSeeds; ++seed) {
    const PivotScenario s =
        MakePivot(200 + seed, 40, 30 * kDeg, 60 * kDeg, RandomNoise(seed));
    absl::StatusOr<PivotResult> d = SolvePivotDifference(s.X);
    absl::StatusOr<PivotResult> l = SolvePivotLeastSquares(s.X);
    ASSERT_TRUE(d.ok()) << d.status();
    ASSERT_TRUE(l.ok()) << l.status();
    tip_diff.push_back((d->p_probebody_tip - s.p_tip).norm());
    tip_ls.push_back((l->p_probebody_tip - s.p_tip).norm());
    pivot_diff.push_back((d->p_world_pivot - s.p_pivot).norm());
    pivot_ls.push_back((l->p_world_pivot - s.p_pivot).norm());
    rms_ls.push_back(l->rms_3d_m);
    // Clean data: the trim leaves (nearly) everything.
    EXPECT_LE(l->dropped_indices.size(), 1u) << "seed " << seed;
  }
  std::printf(
      "pivot median error over %d seeds: tip difference %.4f mm, "
      "least squares %.4f mm; pivot difference %.4f mm, least squares "
      "%.4f mm; median rms_3d %.4f mm\n",
      kSeeds, Median(tip_diff) / kMm, Median(tip_ls) / kMm,
      Median(pivot_diff) / kMm, Median(pivot_ls) / kMm, Median(rms_ls) / kMm);
  EXPECT_LE(Median(tip_ls), Median(tip_diff));
  EXPECT_LE(Median(pivot_ls), Median(pivot_diff));
  EXPECT_LT(Median(tip_ls), 0.5 * kMm);
  EXPECT_LT(Median(tip_diff), 1.0 * kMm);
}

TEST(PivotTest, ErrorMetricsAreWhatTheyClaim) {
  PivotNoise noise;
  noise.lateral_m = 0.2 * kMm;
  noise.depth_factor = 6;  // world z is the depth axis
  noise.rotation_rad = 0.5e-3;
  const PivotScenario s = MakePivot(3, 50, 30 * kDeg, 60 * kDeg, noise);
  PivotOptions o;
  o.trim_outliers = false;
  absl::StatusOr<PivotResult> r = SolvePivotLeastSquares(s.X, o);
  ASSERT_TRUE(r.ok()) << r.status();
  ASSERT_EQ(r->sample_error_m.size(), 50u);
  double sum2 = 0, sum = 0, max = 0;
  Eigen::Vector3d axis2 = Eigen::Vector3d::Zero();
  for (int i = 0; i < 50; ++i) {
    const Eigen::Vector3d e = s.X[i].linear() * r->p_probebody_tip +
                              s.X[i].translation() - r->p_world_pivot;
    EXPECT_NEAR(r->sample_error_m[i], e.norm(), 1e-15);
    sum2 += e.squaredNorm();
    sum += e.norm();
    max = std::max(max, e.norm());
    axis2 += e.cwiseAbs2();
  }
  EXPECT_NEAR(r->rms_3d_m, std::sqrt(sum2 / 50), 1e-15);
  EXPECT_NEAR(r->mean_distance_m, sum / 50, 1e-15);
  EXPECT_NEAR(r->max_distance_m, max, 1e-15);
  EXPECT_NEAR(r->rms_x_m, std::sqrt(axis2.x() / 50), 1e-15);
  EXPECT_NEAR(r->rms_y_m, std::sqrt(axis2.y() / 50), 1e-15);
  EXPECT_NEAR(r->rms_z_m, std::sqrt(axis2.z() / 50), 1e-15);
  EXPECT_LE(r->mean_distance_m, r->rms_3d_m);
  // The depth axis dominates: sigma_z = 1.2 mm vs 0.2 mm across.
  EXPECT_GT(r->rms_z_m, 3 * r->rms_x_m);
  EXPECT_GT(r->rms_z_m, 3 * r->rms_y_m);
  EXPECT_NEAR(r->rms_z_m, 1.2 * kMm, 0.4 * kMm);
}

TEST(PivotTest, TrimmingRemovesASlippedSample) {
  constexpr int kSlipped = 17;
  PivotNoise noise;
  noise.lateral_m = 0.2 * kMm;
  noise.depth_factor = 3;
  noise.rotation_rad = 1e-3;
  PivotScenario s = MakePivot(4, 40, 30 * kDeg, 60 * kDeg, noise);
  const std::vector<Eigen::Isometry3d> clean_X = s.X;
  // The tip slid 5 mm out of the divot for one sample.
  s.X[kSlipped].translation() += Eigen::Vector3d(4, 3, 0) * kMm;
  for (PivotMethod m : {PivotMethod::kLeastSquares, PivotMethod::kDifference}) {
    PivotOptions o;
    o.method = m;
    absl::StatusOr<PivotResult> clean = SolvePivot(clean_X, o);
    ASSERT_TRUE(clean.ok());
    EXPECT_TRUE(clean->dropped_indices.empty());
    absl::StatusOr<PivotResult> r = SolvePivot(s.X, o);
    ASSERT_TRUE(r.ok()) << r.status();
    EXPECT_THAT(r->dropped_indices, ElementsAre(kSlipped))
        << PivotMethodName(m);
    EXPECT_EQ(r->num_samples_used, 39);
    EXPECT_GT(r->sample_error_m[kSlipped], 4 * kMm);
    EXPECT_GE(r->trim_iterations, 1);
    EXPECT_LT((r->p_probebody_tip - s.p_tip).norm(), 0.5 * kMm);
    // Trimmed, the answer is the clean data's; untrimmed, the slip pulls it.
    o.trim_outliers = false;
    absl::StatusOr<PivotResult> untrimmed = SolvePivot(s.X, o);
    ASSERT_TRUE(untrimmed.ok());
    const double trimmed_shift =
        (r->p_probebody_tip - clean->p_probebody_tip).norm() +
        (r->p_world_pivot - clean->p_world_pivot).norm();
    const double untrimmed_shift =
        (untrimmed->p_probebody_tip - clean->p_probebody_tip).norm() +
        (untrimmed->p_world_pivot - clean->p_world_pivot).norm();
    EXPECT_LT(trimmed_shift, 0.05 * kMm);
    EXPECT_GT(untrimmed_shift, 2 * trimmed_shift);
    EXPECT_GT(untrimmed->rms_3d_m, 1.3 * r->rms_3d_m);
    EXPECT_TRUE(untrimmed->dropped_indices.empty());
  }
  // An absolute threshold below every error would trim too much.
  PivotOptions o;
  o.trim_threshold_m = 1e-6;
  o.trim_floor_m = 0;
  absl::StatusOr<PivotResult> too_much = SolvePivotLeastSquares(s.X, o);
  ASSERT_FALSE(too_much.ok());
  EXPECT_EQ(too_much.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(too_much.status().message(), HasSubstr("trimming would drop"));
}

TEST(PivotTest, SmallRotationRangeIsAnError) {
  const PivotScenario s = MakePivot(5, 30, 5 * kDeg, 0, RandomNoise(5));
  // The range measured independently: the largest angle between two samples.
  double range = 0;
  for (size_t i = 0; i < s.X.size(); ++i) {
    for (size_t j = i + 1; j < s.X.size(); ++j) {
      range = std::max(range, Eigen::AngleAxisd(s.X[i].linear().transpose() *
                                                s.X[j].linear())
                                  .angle());
    }
  }
  ASSERT_LT(range, 11 * kDeg);
  for (PivotMethod m : {PivotMethod::kLeastSquares, PivotMethod::kDifference}) {
    PivotOptions o;
    o.method = m;
    absl::StatusOr<PivotResult> r = SolvePivot(s.X, o);
    ASSERT_FALSE(r.ok());
    EXPECT_EQ(r.status().code(), absl::StatusCode::kFailedPrecondition);
    EXPECT_THAT(
        r.status().message(),
        HasSubstr(absl::StrFormat("rotation range %.2f deg", range / kDeg)));
    EXPECT_THAT(r.status().message(), HasSubstr("below the 15.00 deg minimum"));
    EXPECT_THAT(r.status().message(), HasSubstr("condition number"));
  }
  // The same data pass once the threshold allows it.
  PivotOptions relaxed;
  relaxed.min_rotation_range_rad = 5 * kDeg;
  EXPECT_TRUE(SolvePivot(s.X, relaxed).ok());
}

TEST(PivotTest, SpinAboutOneAxisIsIllConditioned) {
  // 60 deg of rotation, all about the probe's own axis through the tip: the
  // tip's position along that axis is unobservable.
  PivotScenario s = MakePivot(6, 30, 0, 30 * kDeg, RandomNoise(6));
  absl::StatusOr<PivotResult> r = SolvePivot(s.X);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(r.status().message(), HasSubstr("ill-conditioned"));
  EXPECT_THAT(r.status().message(), HasSubstr("max_condition_number"));
}

TEST(PivotTest, BadInputs) {
  PivotScenario s = MakePivot(7, 10, 30 * kDeg, 30 * kDeg, {});
  std::vector<Eigen::Isometry3d> two(s.X.begin(), s.X.begin() + 2);
  absl::StatusOr<PivotResult> r = SolvePivot(two);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(r.status().message(), HasSubstr("at least 3 probe poses"));
  EXPECT_THAT(r.status().message(), HasSubstr("got 2"));

  std::vector<Eigen::Isometry3d> nan = s.X;
  nan[3].translation().x() = std::numeric_limits<double>::quiet_NaN();
  r = SolvePivot(nan);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(r.status().message(),
              HasSubstr("samples[3] (X_world_probebody)"));
  EXPECT_THAT(r.status().message(), HasSubstr("non-finite"));

  std::vector<Eigen::Isometry3d> skew = s.X;
  skew[1].linear()(0, 1) += 0.02;
  r = SolvePivot(skew);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(r.status().message(),
              HasSubstr("samples[1] (X_world_probebody)"));
  EXPECT_THAT(r.status().message(), HasSubstr("not orthonormal"));
}

// ---- Tip noise estimated from the data (issue 10). ----

TEST(PivotNoiseTest, CleanDataIsKeptAndItsNoiseReported) {
  // Tracker 0.05-0.5 mm lateral, depth 1-6x: nothing refused, (almost)
  // nothing trimmed, the noise and the tip covariance match the truth.
  int refused = 0, dropped = 0, runs = 0;
  std::vector<double> sigma_ratio, m2_tip;
  for (double lateral : {0.05, 0.2, 0.5}) {
    for (double depth : {1.0, 6.0}) {
      for (int seed = 0; seed < 20; ++seed) {
        PivotNoise noise;
        noise.lateral_m = lateral * kMm;
        noise.depth_factor = depth;
        const PivotScenario s =
            MakePivot(300 + seed, 40, 30 * kDeg, 60 * kDeg, noise);
        absl::StatusOr<PivotResult> r = SolvePivot(s.X);
        ++runs;
        if (!r.ok()) {
          ++refused;
          continue;
        }
        dropped += static_cast<int>(r->dropped_indices.size());
        // Per-axis sigma of the truth: sqrt((2 l^2 + (d l)^2) / 3).
        const double truth =
            noise.lateral_m * std::sqrt((2 + depth * depth) / 3);
        sigma_ratio.push_back(r->residual_sigma_m / truth);
        const Eigen::Vector3d err = r->p_probebody_tip - s.p_tip;
        m2_tip.push_back(
            err.dot(r->tip_covariance_probebody.ldlt().solve(err)));
      }
    }
  }
  std::sort(sigma_ratio.begin(), sigma_ratio.end());
  double mean_m2 = 0;
  for (double v : m2_tip) mean_m2 += v / static_cast<double>(m2_tip.size());
  std::printf(
      "pivot, %d clean sets: refused %d, trimmed %d of %d samples; "
      "residual_sigma / truth median %.3f; mean tip Mahalanobis^2 %.2f (3 "
      "expected)\n",
      runs, refused, dropped, 40 * runs, sigma_ratio[sigma_ratio.size() / 2],
      mean_m2);
  EXPECT_EQ(refused, 0);
  EXPECT_LE(dropped, 40 * runs / 200);  // at most 0.5% of clean samples
  EXPECT_NEAR(sigma_ratio[sigma_ratio.size() / 2], 1.0, 0.1);
  EXPECT_GT(mean_m2, 2.2);
  EXPECT_LT(mean_m2, 4.0);
}

TEST(PivotNoiseTest, ASlipAcrossTheDepthAxisIsTrimmed) {
  // Depth noise 1.2 mm, lateral 0.2 mm: a 3 mm sideways slip is 15
  // lateral sigmas, but below 5x the median |e| (~0.9 mm, depth) it hid.
  constexpr int kSlipped = 9;
  PivotNoise noise;
  noise.lateral_m = 0.2 * kMm;
  noise.depth_factor = 6;
  int found = 0;
  for (int seed = 0; seed < 20; ++seed) {
    PivotScenario s = MakePivot(400 + seed, 40, 30 * kDeg, 60 * kDeg, noise);
    s.X[kSlipped].translation() += Eigen::Vector3d(3.0, 0, 0) * kMm;
    absl::StatusOr<PivotResult> r = SolvePivot(s.X);
    ASSERT_TRUE(r.ok()) << r.status();
    if (r->dropped_indices == std::vector<int>{kSlipped}) ++found;
  }
  std::printf("sideways 3 mm slip trimmed (alone) in %d of 20 sets\n", found);
  EXPECT_GE(found, 18);
}

TEST(PivotNoiseTest, FarAndTooManySamplesAreRefusedNamingThem) {
  PivotScenario s = MakePivot(5, 20, 30 * kDeg, 60 * kDeg, PivotNoise{});
  std::vector<Eigen::Isometry3d> far = s.X;
  far[7].translation().z() = 1e308;
  absl::StatusOr<PivotResult> r = SolvePivot(far);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(r.status().message(), HasSubstr("samples[7]"));
  EXPECT_THAT(r.status().message(), HasSubstr("beyond the 100 m"));

  std::vector<Eigen::Isometry3d> many(kMaxPivotSamples + 1, s.X[0]);
  r = SolvePivot(many);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(r.status().message(), HasSubstr("at most 10000"));
}

}  // namespace
}  // namespace visforce::calibration
