#include "libs/calibration/hand_eye.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <optional>
#include <random>
#include <vector>

#include "libs/calibration/pose_generator.h"
#include "libs/geometry/statistics.h"

namespace visforce::calibration {
namespace {

using geometry::Median;
using ::testing::HasSubstr;

constexpr double kDeg = M_PI / 180.0;
constexpr double kMm = 1e-3;

// ---- Test-local geometry (independent of the code under test). ----

Eigen::Matrix3d Skew(const Eigen::Vector3d& v) {
  Eigen::Matrix3d K;
  K << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
  return K;
}

Eigen::Matrix3d Rot(const Eigen::Vector3d& v) {
  const double a = v.norm();
  if (a == 0) return Eigen::Matrix3d::Identity();
  return Eigen::AngleAxisd(a, v / a).toRotationMatrix();
}

Eigen::Matrix3d RandomRotation(std::mt19937& rng) {
  std::normal_distribution<double> g(0, 1);
  Eigen::Quaterniond q(g(rng), g(rng), g(rng), g(rng));
  return q.normalized().toRotationMatrix();
}

Eigen::Isometry3d Pose(const Eigen::Matrix3d& R, const Eigen::Vector3d& t) {
  Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
  X.linear() = R;
  X.translation() = t;
  return X;
}

double RotationError(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b) {
  return Eigen::AngleAxisd(a.linear().transpose() * b.linear()).angle();
}
double TranslationError(const Eigen::Isometry3d& a,
                        const Eigen::Isometry3d& b) {
  return (a.translation() - b.translation()).norm();
}

// ---- Synthetic cell: truth, noise, samples. ----

struct Scenario {
  Eigen::Isometry3d X_world_base;   // truth A
  Eigen::Isometry3d X_tool_eebody;  // truth C
  std::vector<Eigen::Isometry3d> X_base_tool_true;
  std::vector<HandEyeSample> samples;
  HandEyeOptions options;
};

struct NoiseLevels {
  double tracker_lateral_m;  // sigma across the camera axis
  double depth_factor;       // sigma along the camera axis / lateral
  double tracker_rotation_rad;
  double robot_translation_m = 0.05 * kMm;
  double robot_rotation_rad = 0.01 * kDeg;
};

// Random truth; robot poses around a tool-down nominal with random tilts of
// up to +-25 deg per axis and +-0.1 m shifts (or the given poses).
Scenario MakeScenario(uint32_t seed, const NoiseLevels& noise, int num_poses,
                      const std::vector<Eigen::Isometry3d>& poses = {}) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-1, 1);
  std::normal_distribution<double> g(0, 1);
  auto gauss3 = [&] { return Eigen::Vector3d(g(rng), g(rng), g(rng)); };

  Scenario s;
  s.X_world_base = Pose(RandomRotation(rng),
                        Eigen::Vector3d(2.0 + 0.3 * u(rng), -0.5 + 0.3 * u(rng),
                                        0.8 + 0.3 * u(rng)));
  s.X_tool_eebody =
      Pose(RandomRotation(rng),
           Eigen::Vector3d(0.08 * u(rng), 0.08 * u(rng), 0.14 + 0.03 * u(rng)));
  const Eigen::Matrix3d R_world_camera = RandomRotation(rng);
  const Eigen::Vector3d sigma_camera(
      noise.tracker_lateral_m, noise.tracker_lateral_m,
      noise.tracker_lateral_m * noise.depth_factor);
  const Eigen::Matrix3d tracker_cov = R_world_camera *
                                      sigma_camera.cwiseAbs2().asDiagonal() *
                                      R_world_camera.transpose();

  if (poses.empty()) {
    const Eigen::Isometry3d nominal =
        Pose(Rot(Eigen::Vector3d(0, M_PI, 0)), Eigen::Vector3d(1.6, 0.2, 1.1));
    for (int i = 0; i < num_poses; ++i) {
      const Eigen::Vector3d tilt(25 * kDeg * u(rng), 25 * kDeg * u(rng),
                                 25 * kDeg * u(rng));
      const Eigen::Vector3d shift(0.1 * u(rng), 0.1 * u(rng), 0.1 * u(rng));
      s.X_base_tool_true.push_back(nominal * Pose(Rot(tilt), shift));
    }
  } else {
    s.X_base_tool_true = poses;
  }

  for (const Eigen::Isometry3d& B : s.X_base_tool_true) {
    const Eigen::Isometry3d D = s.X_world_base * B * s.X_tool_eebody;
    HandEyeSample sample;
    // Tracker: rotation noise in ee_body, position noise along camera axes.
    sample.X_world_eebody = Pose(
        D.linear() * Rot(noise.tracker_rotation_rad * gauss3()),
        D.translation() + R_world_camera * sigma_camera.cwiseProduct(gauss3()));
    // Robot: rotation noise in tool, position noise in base.
    sample.X_base_tool =
        Pose(B.linear() * Rot(noise.robot_rotation_rad * gauss3()),
             B.translation() + noise.robot_translation_m * gauss3());
    sample.tracker_translation_covariance_world = tracker_cov;
    s.samples.push_back(sample);
  }
  // Tiny floors keep the noise model positive definite for noise-free data.
  s.options.noise.tracker_translation_covariance_world = tracker_cov;
  s.options.noise.tracker_rotation_sigma_rad =
      std::max(noise.tracker_rotation_rad, 1e-9);
  s.options.noise.robot_translation_sigma_m =
      std::max(noise.robot_translation_m, 1e-9);
  s.options.noise.robot_rotation_sigma_rad =
      std::max(noise.robot_rotation_rad, 1e-9);
  return s;
}

NoiseLevels PaperLikeNoise(uint32_t seed) {
  // Tracker sigma 0.1-0.5 mm, depth axis 1-6x worse, per seed.
  std::mt19937 rng(seed * 7919u + 1);
  std::uniform_real_distribution<double> u(0, 1);
  NoiseLevels n;
  n.tracker_lateral_m = (0.1 + 0.4 * u(rng)) * kMm;
  n.depth_factor = 1 + 5 * u(rng);
  // A ~100 mm marker body: rotation sigma ~ position sigma / 0.1 m.
  n.tracker_rotation_rad = n.tracker_lateral_m / 0.1;
  return n;
}

NoiseLevels NoNoise() {
  NoiseLevels n;
  n.tracker_lateral_m = 0;
  n.depth_factor = 1;
  n.tracker_rotation_rad = 0;
  n.robot_translation_m = 0;
  n.robot_rotation_rad = 0;
  return n;
}

// Squared Mahalanobis distance of the estimate's error in the covariance's
// convention: [t_true - t; Log(R_true R^T)].
double Mahalanobis2(const Eigen::Isometry3d& estimate,
                    const Eigen::Isometry3d& truth, const Matrix6d& cov) {
  Vector6d e;
  e.head<3>() = truth.translation() - estimate.translation();
  const Eigen::AngleAxisd aa(truth.linear() * estimate.linear().transpose());
  e.tail<3>() = aa.angle() * aa.axis();
  return e.dot(cov.ldlt().solve(e));
}

// chi2 with 6 degrees of freedom: P(chi2 > 22.46) = 1e-3.
constexpr double kChi2_6_999 = 22.46;

absl::StatusOr<HandEyeResult> Solve(HandEyeMethod method, const Scenario& s) {
  HandEyeOptions o = s.options;
  o.method = method;
  return SolveHandEye(s.samples, o);
}

const HandEyeMethod kAllMethods[] = {
    HandEyeMethod::kParkMartin, HandEyeMethod::kTsaiLenz, HandEyeMethod::kShah,
    HandEyeMethod::kRefined};

// ---- Exactness on noise-free data. ----

TEST(HandEyeTest, EveryMethodIsExactWithoutNoise) {
  for (uint32_t seed : {1u, 2u, 3u}) {
    const Scenario s = MakeScenario(seed, NoNoise(), 12);
    for (HandEyeMethod m : kAllMethods) {
      SCOPED_TRACE(HandEyeMethodName(m));
      absl::StatusOr<HandEyeResult> r = Solve(m, s);
      ASSERT_TRUE(r.ok()) << r.status();
      EXPECT_EQ(r->method, m);
      EXPECT_LT(RotationError(r->X_world_base, s.X_world_base), 1e-9);
      EXPECT_LT(TranslationError(r->X_world_base, s.X_world_base), 1e-9);
      EXPECT_LT(RotationError(r->X_tool_eebody, s.X_tool_eebody), 1e-9);
      EXPECT_LT(TranslationError(r->X_tool_eebody, s.X_tool_eebody), 1e-9);
      EXPECT_LT(r->rms_translation_m, 1e-9);
      EXPECT_LT(r->rms_rotation_rad, 1e-9);
      ASSERT_EQ(r->samples.size(), s.samples.size());
      EXPECT_TRUE(r->outlier_indices.empty());
    }
  }
}

TEST(HandEyeTest, ResidualsOfAGivenCalibration) {
  const Scenario s = MakeScenario(4, NoNoise(), 8);
  HandEyeNoise noise;
  absl::StatusOr<std::vector<HandEyeSampleResidual>> at_truth =
      HandEyeResiduals(s.samples, s.X_world_base, s.X_tool_eebody, noise);
  ASSERT_TRUE(at_truth.ok()) << at_truth.status();
  ASSERT_EQ(at_truth->size(), 8u);
  for (const HandEyeSampleResidual& r : *at_truth) {
    EXPECT_LT(r.translation_m, 1e-12);
    EXPECT_LT(r.rotation_rad, 1e-12);
    EXPECT_FALSE(r.outlier);
  }
  // The tool-side transform off by 2 mm along its x: every sample's
  // predicted ee_body is 2 mm away, with no rotation error.
  Eigen::Isometry3d C = s.X_tool_eebody;
  C.translate(Eigen::Vector3d(0.002, 0, 0));
  absl::StatusOr<std::vector<HandEyeSampleResidual>> off =
      HandEyeResiduals(s.samples, s.X_world_base, C, noise);
  ASSERT_TRUE(off.ok()) << off.status();
  for (const HandEyeSampleResidual& r : *off) {
    EXPECT_NEAR(r.translation_m, 0.002, 1e-12);
    EXPECT_LT(r.rotation_rad, 1e-12);
    EXPECT_GT(r.normalized, 0);
  }
}

// ---- Accuracy over seeds: the refinement beats every closed form. ----

TEST(HandEyeTest, RefinedBeatsClosedFormsOverSeeds) {
  constexpr int kSeeds = 20;
  struct Errors {
    std::vector<double> A_rot, A_trans, C_rot, C_trans;
  };
  Errors errors[4];
  std::vector<double> mahalanobis2_A, mahalanobis2_C, chi2;
  int flagged = 0;
  for (int seed = 0; seed < kSeeds; ++seed) {
    const Scenario s = MakeScenario(100 + seed, PaperLikeNoise(seed), 20);
    for (int k = 0; k < 4; ++k) {
      absl::StatusOr<HandEyeResult> r = Solve(kAllMethods[k], s);
      ASSERT_TRUE(r.ok()) << HandEyeMethodName(kAllMethods[k]) << " seed "
                          << seed << ": " << r.status();
      errors[k].A_rot.push_back(RotationError(r->X_world_base, s.X_world_base));
      errors[k].A_trans.push_back(
          TranslationError(r->X_world_base, s.X_world_base));
      errors[k].C_rot.push_back(
          RotationError(r->X_tool_eebody, s.X_tool_eebody));
      errors[k].C_trans.push_back(
          TranslationError(r->X_tool_eebody, s.X_tool_eebody));
      if (kAllMethods[k] != HandEyeMethod::kRefined) continue;

      flagged += static_cast<int>(r->outlier_indices.size());
      chi2.push_back(r->diagnostics.reduced_chi_square);
      ASSERT_TRUE(r->has_covariance);
      mahalanobis2_A.push_back(Mahalanobis2(r->X_world_base, s.X_world_base,
                                            r->covariance_world_base));
      mahalanobis2_C.push_back(Mahalanobis2(r->X_tool_eebody, s.X_tool_eebody,
                                            r->covariance_tool_eebody));
    }
  }
  double med[4][4];
  std::printf(
      "median error over %d seeds  A_rot[deg] A_trans[mm] C_rot[deg] "
      "C_trans[mm]\n",
      kSeeds);
  for (int k = 0; k < 4; ++k) {
    med[k][0] = Median(errors[k].A_rot);
    med[k][1] = Median(errors[k].A_trans);
    med[k][2] = Median(errors[k].C_rot);
    med[k][3] = Median(errors[k].C_trans);
    std::printf("  %-12s %10.4f %10.4f %10.4f %10.4f\n",
                std::string(HandEyeMethodName(kAllMethods[k])).c_str(),
                med[k][0] / kDeg, med[k][1] / kMm, med[k][2] / kDeg,
                med[k][3] / kMm);
  }
  for (int k = 0; k < 3; ++k) {
    SCOPED_TRACE(HandEyeMethodName(kAllMethods[k]));
    for (int q = 0; q < 4; ++q)
      EXPECT_LT(med[3][q], med[k][q]) << "quantity " << q;
  }
  // Sanity bounds for the refinement at these noise levels (tracker rotation
  // sigma up to 0.29 deg, depth sigma up to 3 mm; X_world_base's origin is
  // ~2 m from the poses, so its translation carries the rotation error).
  EXPECT_LT(med[3][0], 0.2 * kDeg);
  EXPECT_LT(med[3][1], 5.0 * kMm);
  EXPECT_LT(med[3][2], 0.2 * kDeg);
  EXPECT_LT(med[3][3], 1.0 * kMm);

  // The reported covariance matches the actual errors: E[chi2_6] = 6, and the
  // mean over 20 seeds has a standard deviation of ~0.8.
  double mean_A = 0, mean_C = 0;
  for (double v : mahalanobis2_A) mean_A += v / kSeeds;
  for (double v : mahalanobis2_C) mean_C += v / kSeeds;
  std::printf(
      "mean Mahalanobis^2 of the refined error: A %.2f, C %.2f; "
      "median reduced chi2 %.3f\n",
      mean_A, mean_C, Median(chi2));
  EXPECT_GT(mean_A, 3.0);
  EXPECT_LT(mean_A, 10.0);
  EXPECT_GT(mean_C, 3.0);
  EXPECT_LT(mean_C, 10.0);
  // The noise model is right, so the reduced chi-square is ~1 and clean data
  // raise (almost) no flags.
  EXPECT_NEAR(Median(chi2), 1.0, 0.3);
  EXPECT_LE(flagged, 1);
}

// ---- A noise model the user did not characterise (issue 10). ----

// The tracker of issue 10: 0.12 mm lateral, 0.74 mm depth noise per marker
// along random camera axes. The ee_body pose is fitted (Kabsch, test-local)
// to four noisy markers of a ~100 mm tree centred on its origin, so its
// rotation noise is the depth noise over the marker levers (several mrad),
// and its position noise the marker noise / 2. The robot noise is as above.
struct MarkerScenario {
  Scenario scenario;
  HandEyeNoise true_model;  // tracker position and mean rotation sigma
};

MarkerScenario MakeMarkerScenario(uint32_t seed, int num_poses,
                                  double lateral_m = 0.12 * kMm,
                                  double depth_m = 0.74 * kMm) {
  NoiseLevels robot_only = NoNoise();
  robot_only.robot_translation_m = 0.05 * kMm;
  robot_only.robot_rotation_rad = 0.01 * kDeg;
  MarkerScenario out;
  out.scenario = MakeScenario(seed, robot_only, num_poses);
  Scenario& s = out.scenario;
  std::vector<Eigen::Vector3d> markers_eebody = {{0.05, 0.0, 0.0},
                                                 {-0.04, 0.03, 0.0},
                                                 {-0.02, -0.05, 0.01},
                                                 {0.03, 0.04, 0.02}};
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
  for (const Eigen::Vector3d& m : markers_eebody) centroid += m / 4;
  for (Eigen::Vector3d& m : markers_eebody) m -= centroid;

  std::mt19937 rng(seed * 31u + 7u);
  std::normal_distribution<double> g(0, 1);
  const Eigen::Matrix3d R_world_camera = RandomRotation(rng);
  const Eigen::Vector3d sigma_camera(lateral_m, lateral_m, depth_m);
  const Eigen::Matrix3d marker_cov = R_world_camera *
                                     sigma_camera.cwiseAbs2().asDiagonal() *
                                     R_world_camera.transpose();
  double rotation_variance = 0;  // mean over poses of trace(cov) / 3
  for (size_t i = 0; i < s.samples.size(); ++i) {
    const Eigen::Isometry3d D =
        s.X_world_base * s.X_base_tool_true[i] * s.X_tool_eebody;
    // Noisy markers in world, then the best rigid fit of the model to them.
    Eigen::Matrix3d H = Eigen::Matrix3d::Zero(), info = H, spread = H;
    Eigen::Vector3d mean = Eigen::Vector3d::Zero();
    std::vector<Eigen::Vector3d> seen;
    for (const Eigen::Vector3d& m : markers_eebody) {
      const Eigen::Vector3d noise(g(rng), g(rng), g(rng));
      seen.push_back(D * m + R_world_camera * sigma_camera.cwiseProduct(noise));
      mean += seen.back() / 4;
    }
    for (size_t k = 0; k < 4; ++k) {
      H += (seen[k] - mean) * markers_eebody[k].transpose();
      const Eigen::Matrix3d K = Skew(D.linear() * markers_eebody[k]);
      info += K.transpose() * K;
      spread += K.transpose() * marker_cov * K;
    }
    Eigen::JacobiSVD<Eigen::Matrix3d> svd(
        H, Eigen::ComputeFullU | Eigen::ComputeFullV);
    Eigen::Matrix3d R = svd.matrixU() * svd.matrixV().transpose();
    if (R.determinant() < 0) {
      Eigen::Matrix3d U = svd.matrixU();
      U.col(2) = -U.col(2);
      R = U * svd.matrixV().transpose();
    }
    s.samples[i].X_world_eebody = Pose(R, mean);
    s.samples[i].tracker_translation_covariance_world.reset();
    const Eigen::Matrix3d info_inv = info.inverse();
    rotation_variance += (info_inv * spread * info_inv).trace() / 3 /
                         static_cast<double>(s.samples.size());
  }
  out.true_model = s.options.noise;
  out.true_model.tracker_translation_covariance_world = marker_cov / 4;
  out.true_model.tracker_rotation_sigma_rad = std::sqrt(rotation_variance);
  return out;
}

// 30 seeded cells of `num_poses` poses; `noise_model` is what the request
// says (nullopt = the true model of each scenario). Counts the refusals.
int CountRefusals(int num_poses, const std::optional<HandEyeNoise>& model) {
  int refused = 0;
  for (int seed = 0; seed < 30; ++seed) {
    const MarkerScenario m = MakeMarkerScenario(500 + seed, num_poses);
    HandEyeOptions o;
    o.noise = model.value_or(m.true_model);
    absl::StatusOr<HandEyeResult> r = SolveHandEye(m.scenario.samples, o);
    if (!r.ok()) {
      ++refused;
      std::printf("  seed %d (%d poses) refused: %s\n", seed, num_poses,
                  std::string(r.status().message()).c_str());
    }
  }
  return refused;
}

// Solves the marker cells of seeds [first, first + count) with `model`
// scaled by `sigma_factor` (1 = the true one) and collects what the tests
// below look at.
struct ScaleRun {
  int refused = 0;
  int flagged = 0;  // clean samples flagged as outliers, over all cells
  std::vector<double> scale, A_trans, C_trans, C_rot, m2_A, m2_C;
  std::vector<HandEyeDiagnostics::NoiseModelFit> fit;
};
ScaleRun RunCells(int first, int count, int num_poses,
                  const std::optional<HandEyeNoise>& model,
                  double sigma_factor = 1, bool estimate = true) {
  ScaleRun run;
  for (int seed = first; seed < first + count; ++seed) {
    const MarkerScenario m = MakeMarkerScenario(seed, num_poses);
    HandEyeOptions o;
    o.noise = model.value_or(m.true_model);
    o.noise.tracker_translation_covariance_world *= sigma_factor * sigma_factor;
    o.noise.tracker_rotation_sigma_rad *= sigma_factor;
    o.noise.robot_translation_sigma_m *= sigma_factor;
    o.noise.robot_rotation_sigma_rad *= sigma_factor;
    o.estimate_noise_scale = estimate;
    absl::StatusOr<HandEyeResult> r = SolveHandEye(m.scenario.samples, o);
    if (!r.ok()) {
      ++run.refused;
      continue;
    }
    const Scenario& s = m.scenario;
    run.flagged += static_cast<int>(r->outlier_indices.size());
    run.scale.push_back(r->diagnostics.noise_scale);
    run.fit.push_back(r->diagnostics.noise_model_fit);
    run.A_trans.push_back(TranslationError(r->X_world_base, s.X_world_base));
    run.C_trans.push_back(TranslationError(r->X_tool_eebody, s.X_tool_eebody));
    run.C_rot.push_back(RotationError(r->X_tool_eebody, s.X_tool_eebody));
    if (r->has_covariance) {
      run.m2_A.push_back(Mahalanobis2(r->X_world_base, s.X_world_base,
                                      r->covariance_world_base));
      run.m2_C.push_back(Mahalanobis2(r->X_tool_eebody, s.X_tool_eebody,
                                      r->covariance_tool_eebody));
    }
  }
  return run;
}

double Mean(const std::vector<double>& v) {
  double sum = 0;
  for (double x : v) sum += x;
  return v.empty() ? 0 : sum / static_cast<double>(v.size());
}

TEST(HandEyeNoiseScaleTest, ScaleIsReportedAndTheCovarianceRescaled) {
  // The true model given 10x too small, too large, and right: always
  // solved, the factor found, the verdict given, and the rescaled covariance
  // consistent with the actual errors (E[Mahalanobis^2] = 6; the mean over
  // 30 seeds has a standard deviation of ~0.6).
  for (double factor : {0.1, 1.0, 10.0}) {
    SCOPED_TRACE(factor);
    const ScaleRun run = RunCells(700, 30, 20, std::nullopt, factor);
    EXPECT_EQ(run.refused, 0);
    EXPECT_LE(run.flagged, 2);
    std::printf(
        "model x%-4g: noise_scale median %.3f (%.3f-%.3f), flagged %d, mean "
        "Mahalanobis^2 A %.2f C %.2f\n",
        factor, Median(run.scale),
        *std::min_element(run.scale.begin(), run.scale.end()),
        *std::max_element(run.scale.begin(), run.scale.end()), run.flagged,
        Mean(run.m2_A), Mean(run.m2_C));
    EXPECT_NEAR(Median(run.scale), 1.0 / factor, 0.15 / factor);
    const auto expected =
        factor < 1   ? HandEyeDiagnostics::NoiseModelFit::kTooOptimistic
        : factor > 1 ? HandEyeDiagnostics::NoiseModelFit::kTooPessimistic
                     : HandEyeDiagnostics::NoiseModelFit::kConsistent;
    int agree = 0;
    for (auto f : run.fit) agree += f == expected ? 1 : 0;
    EXPECT_GE(agree, factor == 1.0 ? 27 : 30);
    EXPECT_GT(Mean(run.m2_A), 4.0);
    EXPECT_LT(Mean(run.m2_A), 8.5);
    EXPECT_GT(Mean(run.m2_C), 4.0);
    EXPECT_LT(Mean(run.m2_C), 8.5);
  }
}

TEST(HandEyeNoiseScaleTest, CleanDataAtSeveralNoiseLevelsIsSolved) {
  // The default model (0.2 mm, 1 mrad) against trackers from 0.05 / 0.3 mm
  // to 0.5 / 3 mm per marker: never refused, few clean samples flagged.
  const double levels[][2] = {{0.05, 0.3}, {0.12, 0.74}, {0.5, 3.0}};
  for (const auto& level : levels) {
    SCOPED_TRACE(level[1]);
    int refused = 0, flagged = 0, solved = 0;
    std::vector<double> scale, m2_C;
    for (int seed = 0; seed < 30; ++seed) {
      const MarkerScenario m =
          MakeMarkerScenario(900 + seed, 20, level[0] * kMm, level[1] * kMm);
      absl::StatusOr<HandEyeResult> r = SolveHandEye(m.scenario.samples);
      if (!r.ok()) {
        ++refused;
        continue;
      }
      ++solved;
      flagged += static_cast<int>(r->outlier_indices.size());
      scale.push_back(r->diagnostics.noise_scale);
      m2_C.push_back(Mahalanobis2(r->X_tool_eebody, m.scenario.X_tool_eebody,
                                  r->covariance_tool_eebody));
    }
    std::printf(
        "tracker %.2f / %.2f mm, default model: refused %d of 30, clean "
        "samples flagged %d of %d, noise_scale median %.2f, mean "
        "Mahalanobis^2 of C %.1f (6 if the model's shape were right)\n",
        level[0], level[1], refused, flagged, 20 * solved, Median(scale),
        Mean(m2_C));
    EXPECT_EQ(refused, 0);
    EXPECT_LE(flagged, 20 * solved / 50);  // at most 2% of the clean samples
  }
}

TEST(HandEyeNoiseScaleTest, AccuracyWithTheRightModelIsUnchanged) {
  // The right model: the estimates of the model taken as given (today's
  // behaviour), to the few samples at the threshold.
  const ScaleRun fixed = RunCells(700, 30, 20, std::nullopt, 1.0, false);
  const ScaleRun scaled = RunCells(700, 30, 20, std::nullopt, 1.0, true);
  ASSERT_EQ(fixed.refused, 0);
  ASSERT_EQ(scaled.refused, 0);
  std::printf(
      "median errors (fixed / estimated scale): A %.3f / %.3f mm, C %.3f / "
      "%.3f mm, C %.4f / %.4f deg\n",
      Median(fixed.A_trans) / kMm, Median(scaled.A_trans) / kMm,
      Median(fixed.C_trans) / kMm, Median(scaled.C_trans) / kMm,
      Median(fixed.C_rot) / kDeg, Median(scaled.C_rot) / kDeg);
  // Only where a sample near the threshold is judged differently (the
  // estimated scale is within ~20% of 1) can the estimates differ at all.
  std::printf("clean samples flagged: fixed %d, estimated %d of 600\n",
              fixed.flagged, scaled.flagged);
  EXPECT_LE(std::abs(scaled.flagged - fixed.flagged), 3);
  EXPECT_LE(Median(scaled.A_trans), 1.05 * Median(fixed.A_trans));
  EXPECT_LE(Median(scaled.C_trans), 1.05 * Median(fixed.C_trans));
  EXPECT_LE(Median(scaled.C_rot), 1.05 * Median(fixed.C_rot));
}

TEST(HandEyeNoiseScaleTest, BadSamplesAreStillFlaggedWithTheDefaultModel) {
  // A 10 mm jump and a swapped pair of robot poses, in data whose model the
  // user never gave: flagged and left out, the rest solved as without them.
  int found = 0;
  for (int seed = 0; seed < 10; ++seed) {
    MarkerScenario m = MakeMarkerScenario(1100 + seed, 20);
    std::vector<HandEyeSample>& samples = m.scenario.samples;
    samples[3].X_world_eebody.translation() +=
        10 * kMm * Eigen::Vector3d(0.6, -0.8, 0);
    std::swap(samples[11].X_base_tool, samples[16].X_base_tool);
    absl::StatusOr<HandEyeResult> r = SolveHandEye(samples);
    ASSERT_TRUE(r.ok()) << "seed " << seed << ": " << r.status();
    EXPECT_THAT(r->outlier_indices, ::testing::IsSupersetOf({3, 11, 16}))
        << "seed " << seed;
    EXPECT_LE(r->outlier_indices.size(), 4u) << "seed " << seed;
    if (r->outlier_indices.size() == 3) ++found;
    EXPECT_LT(TranslationError(r->X_tool_eebody, m.scenario.X_tool_eebody),
              2 * kMm);
  }
  EXPECT_GE(found, 8);
}

TEST(HandEyeNoiseScaleTest, CleanDataWithTheDefaultModelIsNeverRefused) {
  EXPECT_EQ(CountRefusals(20, HandEyeNoise{}), 0);
  EXPECT_EQ(CountRefusals(40, HandEyeNoise{}), 0);
}

TEST(HandEyeNoiseScaleTest, CleanDataWithTheTrueModelIsNeverRefused) {
  EXPECT_EQ(CountRefusals(20, std::nullopt), 0);
  EXPECT_EQ(CountRefusals(40, std::nullopt), 0);
}

// ---- Pairs spread over the samples: linear work, all-pairs accuracy. ----

TEST(HandEyePairsTest, SpreadPairsMatchAllPairsAtTwentyAndFortyPoses) {
  for (int num_poses : {20, 40}) {
    SCOPED_TRACE(num_poses);
    std::vector<double> pm_spread, pm_all, refined_diff;
    int pairs_spread = 0, pairs_all = 0;
    for (int seed = 0; seed < 30; ++seed) {
      const Scenario s =
          MakeScenario(1300 + seed, PaperLikeNoise(seed), num_poses);
      HandEyeOptions all = s.options;
      all.max_pair_step = num_poses - 1;
      for (HandEyeMethod method :
           {HandEyeMethod::kParkMartin, HandEyeMethod::kRefined}) {
        HandEyeOptions o = s.options, a = all;
        o.method = a.method = method;
        absl::StatusOr<HandEyeResult> spread = SolveHandEye(s.samples, o);
        absl::StatusOr<HandEyeResult> every = SolveHandEye(s.samples, a);
        ASSERT_TRUE(spread.ok() && every.ok());
        if (method == HandEyeMethod::kParkMartin) {
          pm_spread.push_back(
              TranslationError(spread->X_tool_eebody, s.X_tool_eebody) +
              0.1 * RotationError(spread->X_tool_eebody, s.X_tool_eebody));
          pm_all.push_back(
              TranslationError(every->X_tool_eebody, s.X_tool_eebody) +
              0.1 * RotationError(every->X_tool_eebody, s.X_tool_eebody));
          pairs_spread = spread->diagnostics.num_pairs;
          pairs_all = every->diagnostics.num_pairs;
        } else {
          // The refinement uses the samples, not the pairs: the same optimum.
          refined_diff.push_back(
              TranslationError(spread->X_tool_eebody, every->X_tool_eebody));
        }
      }
    }
    std::printf(
        "%d poses: park_martin C error (mm + 0.1 mm/mrad) median %.4f "
        "(spread, %d pairs) vs %.4f (all, %d pairs); refined difference max "
        "%.2g m\n",
        num_poses, Median(pm_spread) / kMm, pairs_spread, Median(pm_all) / kMm,
        pairs_all, *std::max_element(refined_diff.begin(), refined_diff.end()));
    EXPECT_EQ(pairs_all, num_poses * (num_poses - 1) / 2);
    EXPECT_LT(pairs_spread, pairs_all);
    EXPECT_LT(Median(pm_spread), 1.15 * Median(pm_all));
    EXPECT_LT(*std::max_element(refined_diff.begin(), refined_diff.end()),
              1e-7);
  }
}

TEST(HandEyePairsTest, PairCountIsLinearInTheSamples) {
  const Scenario s = MakeScenario(1400, PaperLikeNoise(1), 2000);
  HandEyeOptions o = s.options;
  o.method = HandEyeMethod::kParkMartin;
  absl::StatusOr<HandEyeResult> r = SolveHandEye(s.samples, o);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_LE(r->diagnostics.num_pairs, o.num_pair_steps * 2000);
  EXPECT_GT(r->diagnostics.num_pairs, 2000);
}

// ---- One bad sample. ----

class BadSampleTest : public ::testing::TestWithParam<RobustLoss> {};

TEST_P(BadSampleTest, IsFlaggedAndTheEstimateStaysClose) {
  constexpr int kBad = 7;
  NoiseLevels noise;
  noise.tracker_lateral_m = 0.2 * kMm;
  noise.depth_factor = 4;
  noise.tracker_rotation_rad = 2e-3;
  Scenario s = MakeScenario(42, noise, 20);
  s.options.robust_loss = GetParam();
  absl::StatusOr<HandEyeResult> clean = Solve(HandEyeMethod::kRefined, s);
  ASSERT_TRUE(clean.ok()) << clean.status();
  EXPECT_TRUE(clean->outlier_indices.empty());
  EXPECT_TRUE(clean->samples[kBad].normalized < 5.0);

  // 10 mm off along a direction across the camera axis.
  s.samples[kBad].X_world_eebody.translation() +=
      10 * kMm * Eigen::Vector3d(1, 1, 0).normalized();
  absl::StatusOr<HandEyeResult> r = Solve(HandEyeMethod::kRefined, s);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_THAT(r->outlier_indices, ::testing::ElementsAre(kBad));
  EXPECT_TRUE(r->samples[kBad].outlier);
  EXPECT_GT(r->samples[kBad].normalized, 20.0);
  EXPECT_GT(r->samples[kBad].translation_m, 8 * kMm);
  for (int i = 0; i < 20; ++i) {
    if (i != kBad) {
      EXPECT_LT(r->samples[i].normalized, 5.0) << "sample " << i;
    }
  }
  // Close to the truth within the reported uncertainty, and to the clean
  // data's answer to a fraction of the noise.
  ASSERT_TRUE(r->has_covariance);
  EXPECT_LT(
      Mahalanobis2(r->X_world_base, s.X_world_base, r->covariance_world_base),
      kChi2_6_999);
  EXPECT_LT(Mahalanobis2(r->X_tool_eebody, s.X_tool_eebody,
                         r->covariance_tool_eebody),
            kChi2_6_999);
  EXPECT_LT(TranslationError(r->X_tool_eebody, s.X_tool_eebody), 1.0 * kMm);
  EXPECT_LT(RotationError(r->X_tool_eebody, s.X_tool_eebody), 0.2 * kDeg);
  // The final fit is the plain fit over the other 19 samples.
  Scenario without = s;
  without.samples.erase(without.samples.begin() + kBad);
  absl::StatusOr<HandEyeResult> reference =
      Solve(HandEyeMethod::kRefined, without);
  ASSERT_TRUE(reference.ok()) << reference.status();
  EXPECT_TRUE(reference->outlier_indices.empty());
  EXPECT_LT(TranslationError(r->X_tool_eebody, reference->X_tool_eebody), 1e-8);
  EXPECT_LT(RotationError(r->X_tool_eebody, reference->X_tool_eebody), 1e-8);
  EXPECT_LT(TranslationError(r->X_world_base, reference->X_world_base), 1e-8);
  EXPECT_LT(RotationError(r->X_world_base, reference->X_world_base), 1e-8);
  // A closed form swallows the bad sample: its error is visibly larger.
  absl::StatusOr<HandEyeResult> pm = Solve(HandEyeMethod::kParkMartin, s);
  ASSERT_TRUE(pm.ok());
  EXPECT_GT(TranslationError(pm->X_world_base, s.X_world_base),
            TranslationError(r->X_world_base, s.X_world_base));
}

TEST(HandEyeTest, WithoutRobustLossTheBadSampleIsOnlyReported) {
  constexpr int kBad = 7;
  NoiseLevels noise;
  noise.tracker_lateral_m = 0.2 * kMm;
  noise.depth_factor = 4;
  noise.tracker_rotation_rad = 2e-3;
  Scenario s = MakeScenario(42, noise, 20);
  s.samples[kBad].X_world_eebody.translation() +=
      10 * kMm * Eigen::Vector3d(1, 1, 0).normalized();
  Scenario without = s;
  without.samples.erase(without.samples.begin() + kBad);
  absl::StatusOr<HandEyeResult> reference =
      Solve(HandEyeMethod::kRefined, without);
  s.options.robust_loss = RobustLoss::kNone;
  absl::StatusOr<HandEyeResult> r = Solve(HandEyeMethod::kRefined, s);
  ASSERT_TRUE(r.ok() && reference.ok());
  // The plain fit spreads the bad sample over the others, but judged against
  // the robust noise scale only it is flagged (informational here).
  EXPECT_THAT(r->outlier_indices, ::testing::ElementsAre(kBad));
  for (int i = 0; i < 20; ++i) {
    if (i != kBad) {
      EXPECT_LT(r->samples[i].normalized, r->samples[kBad].normalized);
    }
  }
  // It stayed in the fit and pulled the estimate.
  EXPECT_GT(TranslationError(r->X_tool_eebody, reference->X_tool_eebody),
            0.05 * kMm);
}

INSTANTIATE_TEST_SUITE_P(Losses, BadSampleTest,
                         ::testing::Values(RobustLoss::kCauchy,
                                           RobustLoss::kHuber));

TEST(HandEyeTest, TooManyBadSamplesIsAnError) {
  NoiseLevels noise = PaperLikeNoise(3);
  Scenario s = MakeScenario(43, noise, 12);
  for (int i = 0; i < 12; i += 2) {
    s.samples[i].X_world_eebody.translation() +=
        Eigen::Vector3d(0.01 * i, 0, 0.02);
  }
  absl::StatusOr<HandEyeResult> r = Solve(HandEyeMethod::kRefined, s);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(r.status().message(), HasSubstr("exceed the outlier threshold"));
}

// ---- Poses from the generator. ----

TEST(HandEyeTest, RecoversTruthFromGeneratedPoses) {
  CalibrationPoseOptions po;
  po.rotation_angle_rad = 20 * kDeg;
  po.camera_viewing_direction_base = Eigen::Vector3d(0, 0, -1);
  po.marker_normal_tool = Eigen::Vector3d(0, 0, -1);  // tool z points down
  const Eigen::Isometry3d nominal =
      Pose(Rot(Eigen::Vector3d(M_PI, 0, 0)), Eigen::Vector3d(1.5, 0, 1.0));
  absl::StatusOr<CalibrationPoseSet> poses =
      GenerateCalibrationPoses(nominal, po);
  ASSERT_TRUE(poses.ok()) << poses.status();
  NoiseLevels noise;
  noise.tracker_lateral_m = 0.2 * kMm;
  noise.depth_factor = 6;
  noise.tracker_rotation_rad = 2e-3;
  const Scenario s = MakeScenario(7, noise, 0, poses->X_base_tool);
  absl::StatusOr<HandEyeResult> r = Solve(HandEyeMethod::kRefined, s);
  ASSERT_TRUE(r.ok()) << r.status();
  ASSERT_TRUE(r->has_covariance);
  EXPECT_LT(
      Mahalanobis2(r->X_world_base, s.X_world_base, r->covariance_world_base),
      kChi2_6_999);
  EXPECT_LT(Mahalanobis2(r->X_tool_eebody, s.X_tool_eebody,
                         r->covariance_tool_eebody),
            kChi2_6_999);
  EXPECT_LT(RotationError(r->X_tool_eebody, s.X_tool_eebody), 0.3 * kDeg);
  EXPECT_LT(TranslationError(r->X_tool_eebody, s.X_tool_eebody), 1.5 * kMm);
  EXPECT_EQ(r->diagnostics.num_samples, 27);
  EXPECT_GT(r->diagnostics.rotation_axis_spread_rad, 30 * kDeg);
}

// ---- Diagnostics on hand-built motions. ----

TEST(HandEyeTest, DiagnosticsOfTwoOrthogonalMotions) {
  // Poses I, Rx(20), Rx(20) Ry(20), Rx(20) Ry(20.5) with pairs (i, i+1):
  // relative rotations about x (20 deg), y (20 deg) and y (0.5 deg, too small
  // to use).
  const std::vector<Eigen::Isometry3d> poses = {
      Pose(Eigen::Matrix3d::Identity(), Eigen::Vector3d(1, 0, 1)),
      Pose(Rot(Eigen::Vector3d(20 * kDeg, 0, 0)), Eigen::Vector3d(1, 0.1, 1)),
      Pose(Rot(Eigen::Vector3d(20 * kDeg, 0, 0)) *
               Rot(Eigen::Vector3d(0, 20 * kDeg, 0)),
           Eigen::Vector3d(1.1, 0, 1)),
      Pose(Rot(Eigen::Vector3d(20 * kDeg, 0, 0)) *
               Rot(Eigen::Vector3d(0, 20.5 * kDeg, 0)),
           Eigen::Vector3d(1.1, 0, 1.05))};
  Scenario s = MakeScenario(5, NoNoise(), 0, poses);
  s.options.max_pair_step = 1;
  absl::StatusOr<HandEyeResult> r = Solve(HandEyeMethod::kParkMartin, s);
  ASSERT_TRUE(r.ok()) << r.status();
  const HandEyeDiagnostics& d = r->diagnostics;
  EXPECT_EQ(d.num_samples, 4);
  EXPECT_EQ(d.num_pairs, 3);
  EXPECT_EQ(d.num_pairs_used, 2);
  EXPECT_NEAR(d.min_pair_rotation_rad, 20 * kDeg, 1e-12);
  EXPECT_NEAR(d.max_pair_rotation_rad, 20 * kDeg, 1e-12);
  EXPECT_NEAR(d.axis_singular_values(0), std::sqrt(0.5), 1e-12);
  EXPECT_NEAR(d.axis_singular_values(1), std::sqrt(0.5), 1e-12);
  EXPECT_NEAR(d.axis_singular_values(2), 0, 1e-7);
  EXPECT_NEAR(d.rotation_axis_spread_rad, 90 * kDeg, 1e-9);
  // Two motions about non-parallel axes determine the solution exactly.
  EXPECT_LT(RotationError(r->X_tool_eebody, s.X_tool_eebody), 1e-9);
  EXPECT_LT(TranslationError(r->X_tool_eebody, s.X_tool_eebody), 1e-9);
}

// ---- Degenerate and bad inputs: every method reports them. ----

TEST(HandEyeTest, FewerThanThreeSamples) {
  Scenario s = MakeScenario(9, NoNoise(), 2);
  for (HandEyeMethod m : kAllMethods) {
    absl::StatusOr<HandEyeResult> r = Solve(m, s);
    ASSERT_FALSE(r.ok());
    EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_THAT(r.status().message(), HasSubstr("at least 3 samples"));
    EXPECT_THAT(r.status().message(), HasSubstr("got 2"));
  }
}

TEST(HandEyeTest, ParallelRotationAxes) {
  // Every pose turns about the same tool axis (z), by different angles.
  std::vector<Eigen::Isometry3d> poses;
  for (int i = 0; i < 8; ++i) {
    poses.push_back(Pose(Rot(Eigen::Vector3d(0, 0, (10.0 * i - 30) * kDeg)),
                         Eigen::Vector3d(1 + 0.05 * i, 0.3, 1 - 0.02 * i)));
  }
  const Scenario s = MakeScenario(10, PaperLikeNoise(1), 0, poses);
  for (HandEyeMethod m : kAllMethods) {
    absl::StatusOr<HandEyeResult> r = Solve(m, s);
    ASSERT_FALSE(r.ok()) << HandEyeMethodName(m);
    EXPECT_EQ(r.status().code(), absl::StatusCode::kFailedPrecondition);
    EXPECT_THAT(r.status().message(), HasSubstr("parallel rotation axes"));
    EXPECT_THAT(r.status().message(), HasSubstr("1.000) in the tool frame"));
  }
}

TEST(HandEyeTest, PureTranslations) {
  std::vector<Eigen::Isometry3d> poses;
  for (int i = 0; i < 6; ++i) {
    poses.push_back(Pose(Eigen::Matrix3d::Identity(),
                         Eigen::Vector3d(1 + 0.1 * (i % 3), 0.1 * (i / 3), 1)));
  }
  const Scenario s = MakeScenario(11, PaperLikeNoise(2), 0, poses);
  for (HandEyeMethod m : kAllMethods) {
    absl::StatusOr<HandEyeResult> r = Solve(m, s);
    ASSERT_FALSE(r.ok()) << HandEyeMethodName(m);
    EXPECT_EQ(r.status().code(), absl::StatusCode::kFailedPrecondition);
    EXPECT_THAT(r.status().message(), HasSubstr("pure translations"));
  }
}

TEST(HandEyeTest, NaNInASample) {
  Scenario s = MakeScenario(12, NoNoise(), 8);
  s.samples[4].X_world_eebody.translation().y() =
      std::numeric_limits<double>::quiet_NaN();
  Scenario t = MakeScenario(12, NoNoise(), 8);
  t.samples[5].X_base_tool.linear()(1, 2) =
      std::numeric_limits<double>::quiet_NaN();
  for (HandEyeMethod m : kAllMethods) {
    absl::StatusOr<HandEyeResult> r = Solve(m, s);
    ASSERT_FALSE(r.ok());
    EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_THAT(r.status().message(), HasSubstr("samples[4].X_world_eebody"));
    EXPECT_THAT(r.status().message(), HasSubstr("non-finite"));
    r = Solve(m, t);
    ASSERT_FALSE(r.ok());
    EXPECT_THAT(r.status().message(), HasSubstr("samples[5].X_base_tool"));
    EXPECT_THAT(r.status().message(), HasSubstr("non-finite"));
  }
}

TEST(HandEyeTest, NonOrthonormalRotation) {
  Scenario s = MakeScenario(13, NoNoise(), 8);
  s.samples[2].X_base_tool.linear() *= 1.03;
  for (HandEyeMethod m : kAllMethods) {
    absl::StatusOr<HandEyeResult> r = Solve(m, s);
    ASSERT_FALSE(r.ok());
    EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_THAT(r.status().message(), HasSubstr("samples[2].X_base_tool"));
    EXPECT_THAT(r.status().message(), HasSubstr("not orthonormal"));
  }
}

TEST(HandEyeTest, BadNoiseModel) {
  Scenario s = MakeScenario(14, PaperLikeNoise(4), 8);
  HandEyeOptions o = s.options;
  o.noise.robot_rotation_sigma_rad = -1;
  absl::StatusOr<HandEyeResult> r = SolveHandEye(s.samples, o);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(r.status().message(),
              HasSubstr("noise.robot_rotation_sigma_rad"));

  s.samples[3].tracker_translation_covariance_world =
      Eigen::Vector3d(1e-8, -1e-8, 1e-8).asDiagonal();
  r = SolveHandEye(s.samples, s.options);
  ASSERT_FALSE(r.ok());
  EXPECT_THAT(r.status().message(),
              HasSubstr("samples[3].tracker_translation_covariance_world"));
  EXPECT_THAT(r.status().message(), HasSubstr("not positive semi-definite"));

  // All sigmas zero: the residual covariance is singular.
  Scenario z = MakeScenario(14, PaperLikeNoise(4), 8);
  HandEyeOptions zero;
  zero.noise.tracker_translation_covariance_world.setZero();
  zero.noise.tracker_rotation_sigma_rad = 0;
  zero.noise.robot_translation_sigma_m = 0;
  zero.noise.robot_rotation_sigma_rad = 0;
  for (HandEyeSample& sample : z.samples) {
    sample.tracker_translation_covariance_world.reset();
  }
  r = SolveHandEye(z.samples, zero);
  ASSERT_FALSE(r.ok());
  // The model is at fault, not the first sample (issue 13).
  EXPECT_THAT(std::string(r.status().message()),
              ::testing::StartsWith("noise: "));
  EXPECT_THAT(r.status().message(), HasSubstr("not positive definite"));
  // A sample's own singular covariance names that sample.
  z.samples[5].tracker_translation_covariance_world = Eigen::Matrix3d::Zero();
  zero.noise = HandEyeNoise{};
  zero.noise.robot_translation_sigma_m = 0;
  r = SolveHandEye(z.samples, zero);
  ASSERT_FALSE(r.ok());
  EXPECT_THAT(std::string(r.status().message()),
              ::testing::StartsWith("samples[5]: "));
}

// ---- Noise model. ----

TEST(HandEyeTest, TrackerCovarianceFromCameraAxes) {
  // Camera z (depth) along world x; camera x along world y.
  Eigen::Matrix3d R_world_camera;
  R_world_camera << 0, 0, 1,  //
      1, 0, 0,                //
      0, 1, 0;
  const Eigen::Matrix3d S =
      TrackerCovarianceFromCameraAxes(R_world_camera, 1, 2, 3);
  EXPECT_TRUE(S.isApprox(Eigen::Vector3d(9, 1, 4).asDiagonal().toDenseMatrix()))
      << S;
}

TEST(HandEyeTest, ResidualCovarianceMatchesMonteCarlo) {
  std::mt19937 rng(77);
  std::normal_distribution<double> g(0, 1);
  auto gauss3 = [&] { return Eigen::Vector3d(g(rng), g(rng), g(rng)); };
  const Eigen::Isometry3d A =
      Pose(RandomRotation(rng), Eigen::Vector3d(2, -1, 0.5));
  const Eigen::Isometry3d C =
      Pose(RandomRotation(rng), Eigen::Vector3d(0.05, -0.08, 0.2));
  const Eigen::Isometry3d B =
      Pose(RandomRotation(rng), Eigen::Vector3d(1.2, 0.3, 0.9));
  HandEyeNoise noise;
  noise.tracker_translation_covariance_world =
      Eigen::Vector3d(1e-8, 4e-8, 9e-7).asDiagonal();
  noise.tracker_rotation_sigma_rad = 1e-3;
  noise.robot_translation_sigma_m = 1e-4;
  noise.robot_rotation_sigma_rad = 2e-3;  // large so its lever arm shows
  HandEyeSample sample;
  sample.X_base_tool = B;
  sample.X_world_eebody = A * B * C;
  const Matrix6d S = HandEyeResidualCovariance(sample, A, C, noise);

  // Simulate both sensors and compute the residual of eq. 7 directly.
  const int kDraws = 40000;
  Matrix6d empirical = Matrix6d::Zero();
  const Eigen::Vector3d sd_t =
      noise.tracker_translation_covariance_world.diagonal().cwiseSqrt();
  for (int k = 0; k < kDraws; ++k) {
    const Eigen::Isometry3d D_true = A * B * C;
    const Eigen::Isometry3d D =
        Pose(D_true.linear() * Rot(1e-3 * gauss3()),
             D_true.translation() + sd_t.cwiseProduct(gauss3()));
    const Eigen::Isometry3d B_meas = Pose(B.linear() * Rot(2e-3 * gauss3()),
                                          B.translation() + 1e-4 * gauss3());
    const Eigen::Isometry3d P = A * B_meas * C;
    Vector6d r;
    r.head<3>() = P.translation() - D.translation();
    const Eigen::AngleAxisd aa(D.linear().transpose() * P.linear());
    r.tail<3>() = aa.angle() * aa.axis();
    empirical += r * r.transpose() / kDraws;
  }
  // Agreement to a few percent of the largest entries in each block.
  for (int bi = 0; bi < 2; ++bi) {
    for (int bj = 0; bj < 2; ++bj) {
      const Eigen::Matrix3d Sb = S.block<3, 3>(3 * bi, 3 * bj);
      const Eigen::Matrix3d Eb = empirical.block<3, 3>(3 * bi, 3 * bj);
      const double scale = std::sqrt(S.block<3, 3>(3 * bi, 3 * bi).trace() *
                                     S.block<3, 3>(3 * bj, 3 * bj).trace());
      EXPECT_LT((Sb - Eb).cwiseAbs().maxCoeff(), 0.05 * scale)
          << "block " << bi << bj << "\nmodel\n"
          << Sb << "\nempirical\n"
          << Eb;
    }
  }
  // The cross term is really there (robot rotation moves both residuals).
  const double cross = S.block<3, 3>(0, 3).cwiseAbs().maxCoeff();
  EXPECT_GT(cross, 1e-7);
}

}  // namespace
}  // namespace visforce::calibration
