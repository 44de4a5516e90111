#include "libs/registration/registration.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>
#include <vector>

#include "absl/strings/str_cat.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "libs/geometry/rotation.h"
#include "libs/geometry/statistics.h"
#include "libs/geometry/transform.h"

namespace visforce::registration {
namespace {

using Eigen::Isometry3d;
using Eigen::Matrix3d;
using Eigen::Vector3d;
using geometry::Median;
using ::testing::HasSubstr;

constexpr double kPi = 3.14159265358979323846;
constexpr double kMm = 1e-3;
constexpr double kDeg = kPi / 180.0;

// ---------------------------------------------------------------------------
// The paper's data (§5), mm in the paper, metres here.

// Table 1: workpiece holes P_s1 and mounting-surface holes P_s2, world.
PointList Table1Ps1() {
  const double mm[8][3] = {{-525.3, 86.9, 271.8},   {-395.9, 85.9, 285.7},
                           {-266.6, 84.8, 300.0},   {-137.1, 83.6, 314.4},
                           {-530.6, -332.8, 288.2}, {-400.6, -333.5, 302.2},
                           {-271.9, -335.2, 317.0}, {-142.7, -336.5, 331.4}};
  PointList p;
  for (const auto& r : mm) p.emplace_back(r[0] * kMm, r[1] * kMm, r[2] * kMm);
  return p;
}
PointList Table1Ps2() {
  const double mm[8][3] = {{-987.7, 96.4, 460.0},   {-951.1, 101.0, 584.9},
                           {-913.8, 105.6, 709.2},  {-875.8, 109.6, 833.9},
                           {-996.4, -323.3, 477.6}, {-959.0, -318.9, 602.2},
                           {-921.5, -314.2, 726.5}, {-884.0, -310.1, 851.0}};
  PointList p;
  for (const auto& r : mm) p.emplace_back(r[0] * kMm, r[1] * kMm, r[2] * kMm);
  return p;
}
// Table 2: R (4 digits), mount-centred -> workpiece-centred.
Matrix3d Table2R() {
  Matrix3d R;
  R << 0.3918, 0.0450, 0.9190,   //
      -0.0314, 0.9989, -0.0355,  //
      -0.9195, -0.0149, 0.3927;
  return R;
}
// Table 3: matching errors ΔP (eq. 45), mm.
const double kTable3Mm[8][3] = {
    {0.7, -0.1, -2.9}, {0.5, 0.0, -1.5},  {0.2, 0.1, -1.4}, {0.4, -0.4, -1.8},
    {-0.2, 0.1, 1.8},  {-0.8, -0.4, 2.3}, {-0.4, 0.4, 1.8}, {-0.4, 0.2, 1.7}};

RegistrationOptions WithMethod(RegistrationMethod m) {
  RegistrationOptions o;
  o.method = m;
  return o;
}

TEST(PaperDataTest, Table2RotationReproducesTable3) {
  // Eq. 45 with both sets centred (T cancels) and the paper's own R.
  absl::StatusOr<std::vector<Vector3d>> dp =
      PaperMatchingErrors(Table2R(), Table1Ps1(), Table1Ps2());
  ASSERT_TRUE(dp.ok()) << dp.status();
  double worst = 0;
  for (int i = 0; i < 8; ++i) {
    for (int k = 0; k < 3; ++k) {
      EXPECT_NEAR((*dp)[i](k) / kMm, kTable3Mm[i][k], 0.15)
          << "hole " << i + 1 << " axis " << k;
      worst = std::max(worst, std::abs((*dp)[i](k) / kMm - kTable3Mm[i][k]));
    }
  }
  std::printf("Table 2 R vs Table 3: worst deviation %.3f mm\n", worst);
  // The other direction (R maps workpiece -> mount) does not: this pins the
  // paper's orientation.
  absl::StatusOr<std::vector<Vector3d>> wrong =
      PaperMatchingErrors(Table2R().transpose(), Table1Ps1(), Table1Ps2());
  ASSERT_TRUE(wrong.ok());
  double wrong_worst = 0;
  for (int i = 0; i < 8; ++i) {
    for (int k = 0; k < 3; ++k) {
      wrong_worst = std::max(wrong_worst,
                             std::abs((*wrong)[i](k) / kMm - kTable3Mm[i][k]));
    }
  }
  EXPECT_GT(wrong_worst, 1.0);
}

TEST(PaperDataTest, SvdBeatsThePaperOnTable1) {
  absl::StatusOr<RegistrationResult> svd = RegisterPointSets(
      Table1Ps1(), Table1Ps2(), WithMethod(RegistrationMethod::kSvd));
  ASSERT_TRUE(svd.ok()) << svd.status();
  absl::StatusOr<RegistrationResult> paper =
      RegisterPointSets(Table1Ps1(), Table1Ps2(),
                        WithMethod(RegistrationMethod::kPaperAxisAngle));
  ASSERT_TRUE(paper.ok()) << paper.status();
  for (const RegistrationResult* r : {&*svd, &*paper}) {
    const Vector3d a = r->max_abs_axis_paper_error_m / kMm;
    const Vector3d b = r->max_abs_axis_error_m / kMm;
    std::printf(
        "Table 1, %-16s: per-axis max |dP| (paper orientation) %.3f %.3f "
        "%.3f mm, per-axis max |e| (world at target) %.3f %.3f %.3f mm, "
        "rms_3d %.3f mm, max |e| %.3f mm\n",
        std::string(RegistrationMethodName(r->method)).c_str(), a.x(), a.y(),
        a.z(), b.x(), b.y(), b.z(), r->rms_3d_m / kMm, r->max_error_m / kMm);
  }
  // SVD: ≤ 0.85 mm per axis in both orientations, RMS ≤ 0.6 mm.
  EXPECT_LE(svd->max_abs_axis_paper_error_m.maxCoeff(), 0.85 * kMm);
  EXPECT_LE(svd->max_abs_axis_error_m.maxCoeff(), 0.85 * kMm);
  EXPECT_LE(svd->rms_3d_m, 0.6 * kMm);
  // The paper's method on the same (rounded) data: the depth error of the
  // paper is there and more (Table 3: 2.9 mm; here 7.4 mm, see
  // PaperMethodIsAsIllConditionedAsThePaperSuggests for why they differ).
  EXPECT_GT(paper->max_abs_axis_paper_error_m.z(), 2.0 * kMm);
  EXPECT_NEAR(paper->max_abs_axis_paper_error_m.z(), 7.39 * kMm, 0.05 * kMm);
  EXPECT_GT(paper->max_abs_axis_paper_error_m.z(),
            3 * svd->max_abs_axis_paper_error_m.maxCoeff());
  // The paper flags nothing; we warn that its axis is poorly determined.
  EXPECT_THAT(paper->warnings,
              ::testing::Contains(HasSubstr("poorly determined")));
  EXPECT_TRUE(svd->warnings.empty());

  // Frames: R_paper is close to Table 2's R, and both errors agree with eq. 45
  // evaluated by PaperMatchingErrors (T cancels for centroid-based fits).
  const double svd_vs_table =
      geometry::AngleBetween(svd->R_paper, geometry::ProjectToSO3(Table2R()));
  std::printf("SVD R_paper vs Table 2 R: %.3f deg\n", svd_vs_table / kDeg);
  EXPECT_LT(svd_vs_table, 1.0 * kDeg);
  EXPECT_TRUE(svd->R_paper.isApprox(svd->R_wp_to_mount.transpose(), 1e-12));
  absl::StatusOr<std::vector<Vector3d>> dp =
      PaperMatchingErrors(svd->R_paper, Table1Ps1(), Table1Ps2());
  ASSERT_TRUE(dp.ok());
  for (int i = 0; i < 8; ++i) {
    EXPECT_LT(((*dp)[i] - svd->paper_error_m[i]).norm(), 1e-12);
    EXPECT_NEAR(svd->paper_error_m[i].norm(), svd->error_m[i].norm(), 1e-12);
  }
  // Eq. 26: T = O_s2 - O_s1, hand-computed from Table 1.
  EXPECT_LT(
      (svd->T_paper_m - Vector3d(-602.325, 17.8625, 354.325) * kMm).norm(),
      1e-9);
  // Our direction: the motion takes the workpiece holes onto the mount holes.
  for (int i = 0; i < 8; ++i) {
    EXPECT_LT((svd->motion_world * Table1Ps1()[i] - Table1Ps2()[i]).norm(),
              0.9 * kMm);
  }
}

TEST(PaperDataTest, PaperAngleStepReproducesTable2GivenTable2Axis) {
  // Eq. 31-32 with the axis of Table 2's own R: the plain mean of the
  // per-pair angles gives Table 2's angle, which pins the pair orientation
  // (p = mount, q = workpiece), the sign of eq. 31 and the combination rule.
  const Matrix3d R = geometry::ProjectToSO3(Table2R());
  const Eigen::AngleAxisd aa(R);
  const PointList s1 = Table1Ps1(), s2 = Table1Ps2();
  Vector3d o1 = Vector3d::Zero(), o2 = Vector3d::Zero();
  for (int i = 0; i < 8; ++i) {
    o1 += s1[i] / 8;
    o2 += s2[i] / 8;
  }
  double mean = 0, lever_weighted = 0, lever_sum = 0;
  for (int i = 0; i < 8; ++i) {
    const PairAngle pa = PaperPairAngle(s2[i] - o2, s1[i] - o1, aa.axis());
    mean += pa.angle_rad / 8;
    lever_weighted += pa.lever_m * pa.angle_rad;
    lever_sum += pa.lever_m;
  }
  lever_weighted /= lever_sum;
  std::printf(
      "Table 2 angle %.4f deg; mean of eq. 32 angles %.4f deg, "
      "lever-weighted %.4f deg\n",
      aa.angle() / kDeg, mean / kDeg, lever_weighted / kDeg);
  EXPECT_NEAR(aa.angle() / kDeg, 66.94, 0.01);
  EXPECT_NEAR(mean, aa.angle(), 0.02 * kDeg);
  EXPECT_GT(std::abs(lever_weighted - aa.angle()), 0.02 * kDeg);
}

TEST(PaperDataTest, PaperMethodIsAsIllConditionedAsThePaperSuggests) {
  // Table 1 is rounded to 0.1 mm. The holes are nearly coplanar and the
  // rotation (67° about ~y) is about an in-plane axis, so all displacement
  // vectors q_i - p_i are nearly parallel and eq. 30's axis is set by the
  // last digits. Re-rounding noise (uniform ±0.05 mm) moves the paper
  // method's max |ΔZ| over a wide range that contains the paper's 2.9 mm,
  // while SVD hardly moves.
  std::mt19937 rng(20180110);
  std::uniform_real_distribution<double> u(-0.05 * kMm, 0.05 * kMm);
  std::vector<double> paper_z, svd_max;
  for (int trial = 0; trial < 400; ++trial) {
    PointList s1 = Table1Ps1(), s2 = Table1Ps2();
    for (int i = 0; i < 8; ++i) {
      for (int k = 0; k < 3; ++k) {
        s1[i](k) += u(rng);
        s2[i](k) += u(rng);
      }
    }
    absl::StatusOr<RegistrationResult> p = RegisterPointSets(
        s1, s2, WithMethod(RegistrationMethod::kPaperAxisAngle));
    absl::StatusOr<RegistrationResult> s =
        RegisterPointSets(s1, s2, WithMethod(RegistrationMethod::kSvd));
    ASSERT_TRUE(p.ok() && s.ok());
    paper_z.push_back(p->max_abs_axis_paper_error_m.z());
    svd_max.push_back(s->max_abs_axis_paper_error_m.maxCoeff());
  }
  std::sort(paper_z.begin(), paper_z.end());
  std::sort(svd_max.begin(), svd_max.end());
  const double q05 = paper_z[20], q50 = paper_z[200], q95 = paper_z[380];
  std::printf(
      "Table 1 ± 0.05 mm: paper method max |dZ| 5/50/95%% = %.2f / "
      "%.2f / %.2f mm; SVD per-axis max %.3f..%.3f mm\n",
      q05 / kMm, q50 / kMm, q95 / kMm, svd_max.front() / kMm,
      svd_max.back() / kMm);
  EXPECT_LT(q05, 2.9 * kMm);
  EXPECT_GT(q95, 2.9 * kMm);
  EXPECT_GT(q95 - q05, 5 * kMm);
  EXPECT_LT(svd_max.back() - svd_max.front(), 0.25 * kMm);
  EXPECT_LT(svd_max.back(), 1.0 * kMm);
}

TEST(PaperDataTest, RobustFlagsNothingOnTable1) {
  absl::StatusOr<RegistrationResult> r = RegisterPointSets(
      Table1Ps1(), Table1Ps2(), WithMethod(RegistrationMethod::kRobust));
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_TRUE(r->outlier_indices.empty());
  absl::StatusOr<RegistrationResult> svd = RegisterPointSets(
      Table1Ps1(), Table1Ps2(), WithMethod(RegistrationMethod::kSvd));
  ASSERT_TRUE(svd.ok());
  EXPECT_TRUE(r->motion_world.isApprox(svd->motion_world, 1e-12));
}

// ---------------------------------------------------------------------------
// Eq. 31-32 by hand.

TEST(PaperPairAngleTest, HandComputedAngles) {
  const Vector3d p(1, 0, 0), q(0, 1, 0);
  EXPECT_NEAR(PaperPairAngle(p, q, Vector3d::UnitZ()).angle_rad, kPi / 2,
              1e-12);
  EXPECT_NEAR(PaperPairAngle(p, q, -Vector3d::UnitZ()).angle_rad, -kPi / 2,
              1e-12);
  EXPECT_NEAR(PaperPairAngle(p, q, Vector3d::UnitZ()).lever_m, std::sqrt(2.0),
              1e-12);
  // 150° about z, off-axis height 0.3: the height does not matter.
  const Vector3d p2(2, 0, 0.3);
  const Vector3d q2 = Eigen::AngleAxisd(150 * kDeg, Vector3d::UnitZ()) * p2;
  EXPECT_NEAR(PaperPairAngle(p2, q2, Vector3d::UnitZ()).angle_rad, 150 * kDeg,
              1e-12);
  // 180°: d = 0, atan(inf).
  EXPECT_NEAR(std::abs(PaperPairAngle(p, -p, Vector3d::UnitZ()).angle_rad), kPi,
              1e-12);
  // Displacement along the axis: no angle.
  const PairAngle none =
      PaperPairAngle(p, p + Vector3d::UnitZ(), Vector3d::UnitZ());
  EXPECT_EQ(none.lever_m, 0);
  EXPECT_EQ(none.angle_rad, 0);
}

// ---------------------------------------------------------------------------
// Synthetic scenes like the paper's: 12 holes on a 440 x 460 mm face.

// Face coordinates: two rows of four at 130 mm pitch, 420 mm apart, two holes
// on each of the other edges.
PointList FaceHoles() {
  PointList h;
  for (double y : {-0.210, 0.210}) {
    for (double x : {-0.195, -0.065, 0.065, 0.195}) h.emplace_back(x, y, 0);
  }
  for (double x : {-0.220, 0.220}) {
    for (double y : {-0.065, 0.065}) h.emplace_back(x, y, 0);
  }
  return h;
}

Matrix3d RandomRotation(std::mt19937& rng, double max_angle) {
  std::normal_distribution<double> g(0, 1);
  std::uniform_real_distribution<double> u(0, max_angle);
  const Vector3d axis = Vector3d(g(rng), g(rng), g(rng)).normalized();
  return geometry::ExpSO3(axis * u(rng));
}

struct Scene {
  PointList wp_true, mount_true;  // world
  Isometry3d motion_true;
};

// Workpiece face roughly facing the tracker (normal near world z, the depth
// axis), ~1.5 m away; the true motion rotates by up to max_angle.
Scene MakeScene(std::mt19937& rng, double max_angle) {
  std::uniform_real_distribution<double> u(-0.5, 0.5);
  const Isometry3d X_world_face = geometry::MakeTransform(
      RandomRotation(rng, 25 * kDeg), Vector3d(u(rng), u(rng), 1.5 + u(rng)));
  Scene s;
  s.motion_true = geometry::MakeTransform(RandomRotation(rng, max_angle),
                                          Vector3d(u(rng), u(rng), u(rng)));
  for (const Vector3d& h : FaceHoles()) {
    s.wp_true.push_back(X_world_face * h);
    s.mount_true.push_back(s.motion_true * s.wp_true.back());
  }
  return s;
}

// World-frame covariance: sigma laterally, depth_factor * sigma along z.
Matrix3d TrackerCovariance(double sigma, double depth_factor) {
  return Vector3d(sigma * sigma, sigma * sigma,
                  std::pow(depth_factor * sigma, 2))
      .asDiagonal();
}

PointList AddNoise(const PointList& p, const Matrix3d& cov, std::mt19937& rng) {
  std::normal_distribution<double> g(0, 1);
  const Matrix3d L = cov.llt().matrixL();
  PointList out;
  for (const Vector3d& x : p)
    out.push_back(x + L * Vector3d(g(rng), g(rng), g(rng)));
  return out;
}

// How well an estimated motion places the true workpiece holes: RMS over
// holes of |M_est p - M_true p|.
double PlacementError(const Isometry3d& est, const Scene& s) {
  double sum = 0;
  for (const Vector3d& p : s.wp_true) {
    sum += (est * p - s.motion_true * p).squaredNorm();
  }
  return std::sqrt(sum / s.wp_true.size());
}

TEST(SyntheticTest, NoiseFreeAllMethodsRecoverTheTruth) {
  std::mt19937 rng(7);
  for (int seed = 0; seed < 20; ++seed) {
    const Scene s = MakeScene(rng, 120 * kDeg);
    for (RegistrationMethod m :
         {RegistrationMethod::kPaperAxisAngle, RegistrationMethod::kSvd,
          RegistrationMethod::kWeighted, RegistrationMethod::kRobust}) {
      RegistrationOptions o = WithMethod(m);
      if (m == RegistrationMethod::kWeighted) {
        o.workpiece_covariances.assign(12, TrackerCovariance(2e-4, 3));
        o.mount_covariances.assign(12, TrackerCovariance(2e-4, 3));
      }
      absl::StatusOr<RegistrationResult> r =
          RegisterPointSets(s.wp_true, s.mount_true, o);
      ASSERT_TRUE(r.ok()) << RegistrationMethodName(m) << ": " << r.status();
      const geometry::PoseError err =
          geometry::PoseDifference(r->motion_world, s.motion_true);
      EXPECT_LT(err.rotation_rad, 1e-9) << RegistrationMethodName(m);
      EXPECT_LT(err.translation_m, 1e-9) << RegistrationMethodName(m);
      EXPECT_LT(r->max_error_m, 1e-9) << RegistrationMethodName(m);
      EXPECT_TRUE(r->outlier_indices.empty());
      EXPECT_EQ(r->method, m);
    }
  }
}

TEST(SyntheticTest, PureTranslationGivesIdentityRotation) {
  const PointList wp = FaceHoles();
  PointList mount;
  for (const Vector3d& p : wp) mount.push_back(p + Vector3d(0.1, -0.2, 0.3));
  for (RegistrationMethod m :
       {RegistrationMethod::kPaperAxisAngle, RegistrationMethod::kSvd,
        RegistrationMethod::kRobust}) {
    absl::StatusOr<RegistrationResult> r =
        RegisterPointSets(wp, mount, WithMethod(m));
    ASSERT_TRUE(r.ok()) << r.status();
    EXPECT_TRUE(r->R_wp_to_mount.isApprox(Matrix3d::Identity(), 1e-12));
    EXPECT_LT((r->t_wp_to_mount_m - Vector3d(0.1, -0.2, 0.3)).norm(), 1e-12);
  }
}

// Tracker noise of a hole at p_world: sigma laterally and depth_factor *
// sigma along world z (the depth axis), both growing with the squared
// distance from the cameras (at the world origin) relative to 1.5 m when
// `distance_scaled`.
Matrix3d HoleCovariance(const Vector3d& p_world, double sigma,
                        double depth_factor, bool distance_scaled) {
  const double k = distance_scaled ? p_world.squaredNorm() / (1.5 * 1.5) : 1.0;
  return TrackerCovariance(sigma * k, depth_factor);
}

// Per-hole covariance as if each hole were seen by a different camera subset:
// depth axis within 30° of world z, noise scale 1x-3x.
Matrix3d VaryingCovariance(double sigma, double depth_factor,
                           std::mt19937& rng) {
  std::uniform_real_distribution<double> u(1.0, 3.0);
  const Matrix3d R = RandomRotation(rng, 30 * kDeg);
  return R * TrackerCovariance(sigma * u(rng), depth_factor) * R.transpose();
}

struct MethodErrors {
  std::vector<double> placement, rotation;
};

TEST(SyntheticTest, MethodsAgainstTruthOverSeeds) {
  // Paper-like noise: σ 0.1-0.5 mm laterally, depth 1x-6x worse; constant
  // per-hole covariance, or growing with distance (holes 1-2.3 m away).
  struct Case {
    double sigma, depth;
    bool distance_scaled, varying;
  };
  for (const Case c :
       {Case{0.1e-3, 1, false, false}, Case{0.3e-3, 3, false, false},
        Case{0.5e-3, 6, false, false}, Case{0.5e-3, 6, true, false},
        Case{0.2e-3, 6, false, true}}) {
    std::mt19937 rng(1000 + static_cast<int>(c.depth + 10 * c.distance_scaled));
    MethodErrors paper, svd, weighted, robust;
    for (int seed = 0; seed < 60; ++seed) {
      const Scene s = MakeScene(rng, 90 * kDeg);
      RegistrationOptions o;
      PointList wp, mount;
      for (int i = 0; i < 12; ++i) {
        const Matrix3d cw = c.varying
                                ? VaryingCovariance(c.sigma, c.depth, rng)
                                : HoleCovariance(s.wp_true[i], c.sigma, c.depth,
                                                 c.distance_scaled);
        const Matrix3d cm = c.varying
                                ? VaryingCovariance(c.sigma, c.depth, rng)
                                : HoleCovariance(s.mount_true[i], c.sigma,
                                                 c.depth, c.distance_scaled);
        o.workpiece_covariances.push_back(cw);
        o.mount_covariances.push_back(cm);
        wp.push_back(AddNoise({s.wp_true[i]}, cw, rng)[0]);
        mount.push_back(AddNoise({s.mount_true[i]}, cm, rng)[0]);
      }
      for (auto [m, out] :
           {std::pair{RegistrationMethod::kPaperAxisAngle, &paper},
            std::pair{RegistrationMethod::kSvd, &svd},
            std::pair{RegistrationMethod::kWeighted, &weighted},
            std::pair{RegistrationMethod::kRobust, &robust}}) {
        o.method = m;
        absl::StatusOr<RegistrationResult> r = RegisterPointSets(wp, mount, o);
        ASSERT_TRUE(r.ok()) << r.status();
        out->placement.push_back(PlacementError(r->motion_world, s));
        out->rotation.push_back(
            geometry::AngleBetween(r->R_wp_to_mount, s.motion_true.linear()));
      }
    }
    std::printf(
        "sigma %.1f mm depth x%.0f%s, median placement error vs truth [mm] / "
        "rotation error [mdeg]: paper %.3f / %.1f, svd %.3f / %.1f, weighted "
        "%.3f / %.1f, robust %.3f / %.1f\n",
        c.sigma / kMm, c.depth,
        c.distance_scaled ? " (distance-scaled)"
        : c.varying       ? " (per-hole)"
                          : "",
        Median(paper.placement) / kMm, Median(paper.rotation) / kDeg * 1e3,
        Median(svd.placement) / kMm, Median(svd.rotation) / kDeg * 1e3,
        Median(weighted.placement) / kMm,
        Median(weighted.rotation) / kDeg * 1e3, Median(robust.placement) / kMm,
        Median(robust.rotation) / kDeg * 1e3);
    // SVD errors are of the order of the noise and never worse than the
    // paper's method.
    EXPECT_LT(Median(svd.placement), 1.5 * c.sigma * c.depth);
    EXPECT_LE(Median(svd.placement), Median(paper.placement));
    EXPECT_LE(Median(svd.rotation), Median(paper.rotation));
    if (c.varying) {
      // Per-hole covariances: weighting pays most.
      EXPECT_LT(Median(weighted.placement), 0.8 * Median(svd.placement));
      EXPECT_LT(Median(weighted.rotation), 0.7 * Median(svd.rotation));
    } else if (c.depth >= 6) {
      // Strongly anisotropic: the weighted fit beats SVD.
      EXPECT_LT(Median(weighted.placement), Median(svd.placement));
      EXPECT_LT(Median(weighted.rotation), 0.9 * Median(svd.rotation));
    } else if (c.depth > 1) {
      EXPECT_LE(Median(weighted.placement), Median(svd.placement));
      EXPECT_LE(Median(weighted.rotation), Median(svd.rotation));
    } else {
      // Equal isotropic covariances: the weighted optimum is the SVD one.
      EXPECT_NEAR(Median(weighted.placement), Median(svd.placement),
                  0.02 * Median(svd.placement));
    }
  }
}

TEST(SyntheticTest, WeightedChi2MatchesDegreesOfFreedom) {
  // At the optimum Σ Mahalanobis² ~ χ²(3n - 6) when the covariances are true:
  // a mean over seeds of 30 for 12 holes (36 - 6).
  std::mt19937 rng(99);
  const Matrix3d cov = TrackerCovariance(0.3e-3, 6);
  double sum = 0;
  const int trials = 60;
  for (int t = 0; t < trials; ++t) {
    const Scene s = MakeScene(rng, 90 * kDeg);
    RegistrationOptions o = WithMethod(RegistrationMethod::kWeighted);
    o.workpiece_covariances.assign(12, cov);
    o.mount_covariances.assign(12, cov);
    absl::StatusOr<RegistrationResult> r = RegisterPointSets(
        AddNoise(s.wp_true, cov, rng), AddNoise(s.mount_true, cov, rng), o);
    ASSERT_TRUE(r.ok()) << r.status();
    ASSERT_TRUE(r->weighted.has_value());
    EXPECT_LE(r->weighted->final_chi2, r->weighted->initial_chi2 + 1e-9);
    sum += r->weighted->final_chi2;
  }
  EXPECT_NEAR(sum / trials, 30.0, 4.0);
}

// ---------------------------------------------------------------------------
// kRobust.

TEST(RobustTest, FindsMisprobedHole) {
  int found = 0, false_alarms = 0;
  std::vector<double> robust_error, svd_error;
  const int trials = 60;
  std::mt19937 rng(31);
  std::normal_distribution<double> g(0, 1);
  const Matrix3d cov = TrackerCovariance(0.2e-3, 1.5);
  for (int t = 0; t < trials; ++t) {
    const Scene s = MakeScene(rng, 90 * kDeg);
    PointList mount = AddNoise(s.mount_true, cov, rng);
    const PointList wp = AddNoise(s.wp_true, cov, rng);
    const int bad = t % 12;
    mount[bad] += 5e-3 * Vector3d(g(rng), g(rng), g(rng)).normalized();
    absl::StatusOr<RegistrationResult> r =
        RegisterPointSets(wp, mount, WithMethod(RegistrationMethod::kRobust));
    ASSERT_TRUE(r.ok()) << r.status();
    const bool hit =
        std::find(r->outlier_indices.begin(), r->outlier_indices.end(), bad) !=
        r->outlier_indices.end();
    found += hit;
    false_alarms += static_cast<int>(r->outlier_indices.size()) - hit;
    if (hit && r->outlier_indices.size() == 1) {
      ASSERT_EQ(r->outliers.size(), 1u);
      EXPECT_EQ(r->outliers[0].kind, OutlierReport::Kind::kMisprobed);
      EXPECT_THAT(r->outliers[0].reason,
                  HasSubstr(absl::StrCat("hole ", bad, ":")));
      EXPECT_THAT(r->outliers[0].reason, HasSubstr("mis-probed"));
      // The fit ignores it: as good as SVD on the clean holes.
      EXPECT_LT(PlacementError(r->motion_world, s), 0.5e-3);
      EXPECT_GT(r->rms_3d_m, r->inlier_rms_3d_m);
    }
    if (t == 0) {
      std::printf("robust: %s\n",
                  r->outliers.empty() ? "-" : r->outliers[0].reason.c_str());
    }
    // Plain SVD is pulled by the bad hole.
    absl::StatusOr<RegistrationResult> svd =
        RegisterPointSets(wp, mount, WithMethod(RegistrationMethod::kSvd));
    ASSERT_TRUE(svd.ok());
    robust_error.push_back(PlacementError(r->motion_world, s));
    svd_error.push_back(PlacementError(svd->motion_world, s));
  }
  std::printf(
      "robust, 5 mm mis-probe, sigma 0.2 mm depth x1.5: found %d/%d, "
      "false alarms %d; median placement error robust %.3f mm, svd "
      "%.3f mm\n",
      found, trials, false_alarms, Median(robust_error) / kMm,
      Median(svd_error) / kMm);
  EXPECT_EQ(found, trials);
  EXPECT_LE(false_alarms, 3);
  EXPECT_LT(Median(robust_error), 0.5 * Median(svd_error));
}

TEST(RobustTest, RarelyFlagsCleanData) {
  // No outliers. Without covariances the threshold is a scalar multiple of
  // the median leave-one-out residual, which under depth-dominated noise
  // (x6) flags several percent of clean 12-hole sets (measured 7/100); with
  // the covariances given it stays rare (0/100).
  struct Case {
    double depth;
    bool with_covariances;
    int max_flagged;  // of 100 sets
  };
  for (const Case c : {Case{1, false, 1}, Case{3, false, 4}, Case{6, false, 10},
                       Case{6, true, 2}}) {
    std::mt19937 rng(33);
    const Matrix3d cov = TrackerCovariance(0.2e-3, c.depth);
    int sets_flagged = 0;
    for (int t = 0; t < 100; ++t) {
      const Scene s = MakeScene(rng, 90 * kDeg);
      RegistrationOptions o = WithMethod(RegistrationMethod::kRobust);
      if (c.with_covariances) {
        o.workpiece_covariances.assign(12, cov);
        o.mount_covariances.assign(12, cov);
      }
      absl::StatusOr<RegistrationResult> r = RegisterPointSets(
          AddNoise(s.wp_true, cov, rng), AddNoise(s.mount_true, cov, rng), o);
      ASSERT_TRUE(r.ok()) << r.status();
      sets_flagged += !r->outlier_indices.empty();
    }
    std::printf(
        "robust, clean data, sigma 0.2 mm depth x%.0f%s: %d of 100 "
        "sets flagged\n",
        c.depth, c.with_covariances ? " (covariances)" : "", sets_flagged);
    EXPECT_LE(sets_flagged, c.max_flagged);
  }
}

TEST(RobustTest, FindsMisprobedHoleUnderAnisotropicNoiseWithCovariances) {
  // Depth 6x worse: a 5 mm lateral error is found by scoring Mahalanobis
  // distances with the given covariances. Where the rotation turns the
  // workpiece's depth noise into that lateral direction the error is no
  // longer distinguishable from noise; we require detection when its true
  // Mahalanobis distance is at least 8.
  int found = 0, detectable = 0, false_alarms = 0;
  const int trials = 40;
  std::mt19937 rng(32);
  const Matrix3d cov = TrackerCovariance(0.3e-3, 6);
  for (int t = 0; t < trials; ++t) {
    const Scene s = MakeScene(rng, 90 * kDeg);
    PointList mount = AddNoise(s.mount_true, cov, rng);
    const PointList wp = AddNoise(s.wp_true, cov, rng);
    const int bad = (5 * t) % 12;
    const Vector3d offset(3e-3, -4e-3, 0);
    mount[bad] += offset;
    const Matrix3d R = s.motion_true.linear();
    const Matrix3d C = R * cov * R.transpose() + cov;
    const double d_true = std::sqrt(offset.dot(C.llt().solve(offset)));
    RegistrationOptions o = WithMethod(RegistrationMethod::kRobust);
    o.workpiece_covariances.assign(12, cov);
    o.mount_covariances.assign(12, cov);
    absl::StatusOr<RegistrationResult> r = RegisterPointSets(wp, mount, o);
    ASSERT_TRUE(r.ok()) << r.status();
    const bool hit =
        std::find(r->outlier_indices.begin(), r->outlier_indices.end(), bad) !=
        r->outlier_indices.end();
    if (d_true >= 8) {
      ++detectable;
      found += hit;
      EXPECT_TRUE(hit) << "trial " << t << ": Mahalanobis " << d_true;
    }
    false_alarms += static_cast<int>(r->outlier_indices.size()) - hit;
  }
  std::printf(
      "robust+cov, 5 mm lateral mis-probe, sigma 0.3 mm depth x6: "
      "found %d of %d detectable (of %d), false alarms %d\n",
      found, detectable, trials, false_alarms);
  EXPECT_GE(detectable, 30);
  EXPECT_LE(false_alarms, 4);
}

TEST(RobustTest, FindsSwappedPair) {
  std::mt19937 rng(41);
  const Matrix3d cov = TrackerCovariance(0.2e-3, 2);
  int found = 0;
  const int trials = 30;
  for (int t = 0; t < trials; ++t) {
    const Scene s = MakeScene(rng, 90 * kDeg);
    PointList mount = AddNoise(s.mount_true, cov, rng);
    const PointList wp = AddNoise(s.wp_true, cov, rng);
    const int i = t % 12,
              j = (t * 7 + 3) % 12 == i ? (i + 1) % 12 : (t * 7 + 3) % 12;
    std::swap(mount[i], mount[j]);
    absl::StatusOr<RegistrationResult> r =
        RegisterPointSets(wp, mount, WithMethod(RegistrationMethod::kRobust));
    ASSERT_TRUE(r.ok()) << r.status();
    std::vector<int> expect = {std::min(i, j), std::max(i, j)};
    if (r->outlier_indices != expect) continue;
    ASSERT_EQ(r->outliers.size(), 2u);
    bool ok = true;
    for (const OutlierReport& o : r->outliers) {
      ok &= o.kind == OutlierReport::Kind::kSwappedPair;
      ok &= o.partner == (o.index == i ? j : i);
    }
    EXPECT_THAT(r->outliers[0].reason, HasSubstr("swapped"));
    if (t == 0) std::printf("robust: %s\n", r->outliers[0].reason.c_str());
    EXPECT_LT(PlacementError(r->motion_world, s), 0.5e-3);
    found += ok;
  }
  std::printf("robust, swapped pair: identified %d/%d\n", found, trials);
  EXPECT_EQ(found, trials);
}

TEST(RobustTest, RandomSubsetsWhenThereAreMany) {
  // 12 holes have 220 triples; with max_subsets = 60 they are sampled.
  std::mt19937 rng(51);
  const Matrix3d cov = TrackerCovariance(0.2e-3, 2);
  for (int t = 0; t < 10; ++t) {
    const Scene s = MakeScene(rng, 90 * kDeg);
    PointList mount = AddNoise(s.mount_true, cov, rng);
    mount[(3 * t) % 12] += Vector3d(0, 5e-3, 0);
    RegistrationOptions o = WithMethod(RegistrationMethod::kRobust);
    o.max_subsets = 60;
    o.seed = 100 + t;
    const PointList wp = AddNoise(s.wp_true, cov, rng);
    absl::StatusOr<RegistrationResult> r = RegisterPointSets(wp, mount, o);
    ASSERT_TRUE(r.ok()) << r.status();
    EXPECT_EQ(r->outlier_indices, std::vector<int>{(3 * t) % 12});
  }
}

// `n` holes spread over a 1 m x 1 m x 0.1 m volume ~1.5 m from the tracker,
// moved by a random motion; both sets with `sigma` isotropic noise.
Scene MakeCloud(std::mt19937& rng, int n) {
  std::uniform_real_distribution<double> u(-0.5, 0.5);
  Scene s;
  s.motion_true = geometry::MakeTransform(RandomRotation(rng, 30 * kDeg),
                                          Vector3d(u(rng), u(rng), u(rng)));
  for (int i = 0; i < n; ++i) {
    s.wp_true.push_back(Vector3d(u(rng), u(rng), 1.5 + 0.2 * u(rng)));
    s.mount_true.push_back(s.motion_true * s.wp_true.back());
  }
  return s;
}

TEST(RobustTest, LargeSetsUseTheLinearisedLeaveOneOut) {
  // 3000 holes (beyond the exact refits), 30 of them mis-probed by 3 mm:
  // exactly those are flagged, and the fit is the inliers' SVD fit.
  std::mt19937 rng(61);
  const Scene s = MakeCloud(rng, 3000);
  const Matrix3d cov = TrackerCovariance(0.1e-3, 1);
  const PointList wp = AddNoise(s.wp_true, cov, rng);
  PointList mount = AddNoise(s.mount_true, cov, rng);
  std::vector<int> bad;
  for (int i = 7; i < 3000; i += 100) {
    mount[i] += Vector3d(0.6, 0.0, 0.8) * 3e-3;
    bad.push_back(i);
  }
  absl::StatusOr<RegistrationResult> r =
      RegisterPointSets(wp, mount, WithMethod(RegistrationMethod::kRobust));
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_EQ(r->outlier_indices, bad);
  EXPECT_LT(PlacementError(r->motion_world, s), 0.05e-3);
}

TEST(RobustTest, TooTightAThresholdIsAnErrorNotAnEmptyFit) {
  // Issue 13: a 0.1 mm threshold on 0.2 mm noise answered OK with all 8
  // holes outliers and rms 0.
  std::mt19937 rng(62);
  const Scene s = MakeScene(rng, 30 * kDeg);
  const Matrix3d cov = TrackerCovariance(0.2e-3, 1);
  RegistrationOptions o = WithMethod(RegistrationMethod::kRobust);
  o.min_outlier_threshold_m = 1e-7;
  o.outlier_threshold_factor = 1e-12;
  absl::StatusOr<RegistrationResult> r = RegisterPointSets(
      AddNoise(s.wp_true, cov, rng), AddNoise(s.mount_true, cov, rng), o);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(r.status().message(), HasSubstr("holes agree"));
  EXPECT_THAT(r.status().message(), HasSubstr("at least 3"));
}

TEST(RobustTest, InterruptStopsTheSearch) {
  std::mt19937 rng(63);
  const Scene s = MakeCloud(rng, 500);
  RegistrationOptions o = WithMethod(RegistrationMethod::kRobust);
  int calls = 0;
  o.check_interrupt = [&calls] {
    return ++calls >= 3 ? absl::DeadlineExceededError("test deadline")
                        : absl::OkStatus();
  };
  absl::StatusOr<RegistrationResult> r =
      RegisterPointSets(s.wp_true, s.mount_true, o);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), absl::StatusCode::kDeadlineExceeded);
  EXPECT_EQ(calls, 3);
}

TEST(RegistrationErrorsTest, FarHolesAndTooManyHoles) {
  std::mt19937 rng(64);
  const Scene s = MakeScene(rng, 30 * kDeg);
  PointList mount = s.mount_true;
  mount[5].z() = 1e308;
  absl::StatusOr<RegistrationResult> r = RegisterPointSets(s.wp_true, mount);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(r.status().message(), HasSubstr("mount hole 5"));
  const Scene big = MakeCloud(rng, kMaxRegistrationPoints + 1);
  r = RegisterPointSets(big.wp_true, big.mount_true);
  ASSERT_FALSE(r.ok());
  EXPECT_THAT(r.status().message(), HasSubstr("at most 10000"));
}

TEST(RobustTest, NeedsFiveHoles) {
  const PointList wp = {{0, 0, 0}, {0.1, 0, 0}, {0, 0.1, 0}, {0.1, 0.1, 0.01}};
  absl::StatusOr<RegistrationResult> r =
      RegisterPointSets(wp, wp, WithMethod(RegistrationMethod::kRobust));
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(r.status().message(), HasSubstr("at least 5"));
}

// ---------------------------------------------------------------------------
// Degenerate and invalid inputs.

TEST(RegistrationErrorsTest, BadInputs) {
  const PointList wp = FaceHoles();
  auto expect_error = [](const absl::StatusOr<RegistrationResult>& r,
                         const std::string& text) {
    ASSERT_FALSE(r.ok()) << "expected an error containing " << text;
    EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_THAT(r.status().message(), HasSubstr(text));
  };
  expect_error(RegisterPointSets({wp[0], wp[1]}, {wp[0], wp[1]}),
               "at least 3 corresponding holes, got 2");
  expect_error(RegisterPointSets(wp, PointList(wp.begin(), wp.end() - 1)),
               "the workpiece has 12 holes but the mount has 11");
  PointList nan = wp;
  nan[4].y() = std::nan("");
  expect_error(RegisterPointSets(wp, nan), "mount hole 4 is not finite");
  PointList line;
  for (int i = 0; i < 5; ++i) line.emplace_back(0.1 * i, 0.2 * i, 0.05 * i);
  expect_error(RegisterPointSets(line, PointList(wp.begin(), wp.begin() + 5)),
               "the workpiece holes are collinear");
  expect_error(RegisterPointSets(PointList(wp.begin(), wp.begin() + 5), line),
               "the mount holes are collinear");
  // The four holes of one row: collinear too.
  const PointList row(wp.begin(), wp.begin() + 4);
  expect_error(RegisterPointSets(row, row), "collinear");
  const PointList same(5, Vector3d(0.3, 0.2, 1.0));
  expect_error(RegisterPointSets(same, same), "all workpiece holes coincide");
}

TEST(RegistrationErrorsTest, BadOptions) {
  const PointList wp = FaceHoles();
  RegistrationOptions o = WithMethod(RegistrationMethod::kRobust);
  o.max_subsets = 0;
  absl::StatusOr<RegistrationResult> r = RegisterPointSets(wp, wp, o);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(r.status().message(), HasSubstr("max_subsets = 0"));
  o = RegistrationOptions();
  o.outlier_threshold_factor = std::nan("");
  r = RegisterPointSets(wp, wp, o);
  ASSERT_FALSE(r.ok());
  EXPECT_THAT(r.status().message(), HasSubstr("outlier_threshold_factor"));
}

TEST(RegistrationErrorsTest, BadCovariances) {
  const PointList wp = FaceHoles();
  RegistrationOptions o = WithMethod(RegistrationMethod::kWeighted);
  absl::StatusOr<RegistrationResult> r = RegisterPointSets(wp, wp, o);
  ASSERT_FALSE(r.ok());
  EXPECT_THAT(r.status().message(), HasSubstr("kWeighted needs per-hole"));

  o.mount_covariances.assign(11, Matrix3d::Identity() * 1e-8);
  r = RegisterPointSets(wp, wp, o);
  ASSERT_FALSE(r.ok());
  EXPECT_THAT(r.status().message(),
              HasSubstr("mount_covariances has 11 entries for 12 holes"));

  o.mount_covariances.assign(12, Matrix3d::Identity() * 1e-8);
  o.mount_covariances[3](2, 2) = -1e-8;
  r = RegisterPointSets(wp, wp, o);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(r.status().message(),
              HasSubstr("mount covariance 3 is not positive definite"));

  o.mount_covariances[3] = Matrix3d::Identity() * 1e-8;
  o.workpiece_covariances.assign(12, Matrix3d::Identity() * 1e-8);
  o.workpiece_covariances[7](0, 1) = 5e-9;
  r = RegisterPointSets(wp, wp, o);
  ASSERT_FALSE(r.ok());
  EXPECT_THAT(r.status().message(),
              HasSubstr("workpiece covariance 7 is not symmetric"));

  o.workpiece_covariances[7] = Matrix3d::Zero();
  r = RegisterPointSets(wp, wp, o);
  ASSERT_FALSE(r.ok());
  EXPECT_THAT(r.status().message(),
              HasSubstr("workpiece covariance 7 is not positive definite"));

  o.workpiece_covariances[7](1, 1) = std::nan("");
  r = RegisterPointSets(wp, wp, o);
  ASSERT_FALSE(r.ok());
  EXPECT_THAT(r.status().message(),
              HasSubstr("workpiece covariance 7 is not finite"));

  // One exact set is fine.
  o.workpiece_covariances.clear();
  r = RegisterPointSets(wp, wp, o);
  EXPECT_TRUE(r.ok()) << r.status();
}

TEST(RegistrationErrorsTest, PaperAxisUndeterminedForInPlaneAxis) {
  // Flat hole pattern rotated 60° about an axis in its plane: every
  // displacement is parallel, eq. 30 has a 2-D null space.
  const PointList wp = FaceHoles();
  const Isometry3d M = geometry::MakeTransform(
      geometry::ExpSO3(Vector3d(1, 1, 0).normalized() * 60 * kDeg),
      Vector3d(0.2, 0.1, -0.3));
  PointList mount;
  for (const Vector3d& p : wp) mount.push_back(M * p);
  absl::StatusOr<RegistrationResult> r = RegisterPointSets(
      wp, mount, WithMethod(RegistrationMethod::kPaperAxisAngle));
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(r.status().message(), HasSubstr("axis undetermined"));
  absl::StatusOr<RegistrationResult> svd =
      RegisterPointSets(wp, mount, WithMethod(RegistrationMethod::kSvd));
  ASSERT_TRUE(svd.ok());
  EXPECT_LT(geometry::PoseDifference(svd->motion_world, M).rotation_rad, 1e-12);
}

TEST(RegistrationErrorsTest, ReflectionIsNotReturned) {
  // A mirrored copy of a flat pattern: the best orthogonal map is a
  // reflection; the det correction returns a proper rotation.
  const PointList wp = FaceHoles();
  PointList mirrored;
  for (const Vector3d& p : wp) mirrored.emplace_back(-p.x(), p.y(), p.z());
  mirrored[0].z() += 1e-3;  // not exactly planar
  absl::StatusOr<RegistrationResult> r =
      RegisterPointSets(wp, mirrored, WithMethod(RegistrationMethod::kSvd));
  ASSERT_TRUE(r.ok());
  EXPECT_NEAR(r->R_wp_to_mount.determinant(), 1.0, 1e-12);
  EXPECT_TRUE(geometry::CheckRotation(r->R_wp_to_mount, "R").ok());
}

TEST(RegistrationErrorsTest, EvaluateAndPaperErrorsCheckTheirInputs) {
  const PointList wp = FaceHoles();
  Isometry3d scaled = Isometry3d::Identity();
  scaled.linear() *= 1.01;
  absl::StatusOr<MatchingErrors> e = EvaluateMotion(scaled, wp, wp);
  ASSERT_FALSE(e.ok());
  EXPECT_THAT(e.status().message(), HasSubstr("motion_world"));
  e = EvaluateMotion(Isometry3d::Identity(), wp, wp);
  ASSERT_TRUE(e.ok());
  EXPECT_EQ(e->rms_3d_m, 0);
  absl::StatusOr<std::vector<Vector3d>> dp =
      PaperMatchingErrors(Matrix3d::Identity() * 1.01, wp, wp);
  ASSERT_FALSE(dp.ok());
  EXPECT_THAT(dp.status().message(), HasSubstr("R_paper"));
}

TEST(MatchingErrorsTest, HandComputedStatistics) {
  // Identity motion, errors (+1, 0, 0), (0, -2, 0), (0, 0, 2) mm.
  const PointList wp = {{0, 0, 0}, {0.1, 0, 0}, {0, 0.1, 0}};
  const PointList mount = {{-1e-3, 0, 0}, {0.1, 2e-3, 0}, {0, 0.1, -2e-3}};
  absl::StatusOr<MatchingErrors> e =
      EvaluateMotion(Isometry3d::Identity(), wp, mount);
  ASSERT_TRUE(e.ok());
  EXPECT_NEAR(e->rms_3d_m, std::sqrt((1.0 + 4 + 4) / 3) * kMm, 1e-15);
  EXPECT_NEAR(e->max_error_m, 2 * kMm, 1e-15);
  EXPECT_TRUE(e->max_abs_axis_error_m.isApprox(Vector3d(1, 2, 2) * kMm));
  EXPECT_TRUE(e->error_m[1].isApprox(Vector3d(0, -2, 0) * kMm));
  // Paper orientation: ΔP = -Rᵀ e.
  EXPECT_TRUE(e->paper_error_m[1].isApprox(Vector3d(0, 2, 0) * kMm));
}

}  // namespace
}  // namespace visforce::registration
