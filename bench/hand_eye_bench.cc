// Hand-eye accuracy and solve-time harness (issue 4; paper §3.1, eq. 6-12).
//
// For every solver of libs/calibration/hand_eye.h (and, when built with
// OpenCV, cv::calibrateRobotWorldHandEye and cv::calibrateHandEye on the same
// data) it reports the error of X_world_base (A) and X_tool_eebody (C)
// against the synthetic truth — median and 90th percentile over seeds, in deg
// and mm — and the median solve time, for N = 5, 10, 20, 40 poses at two
// noise levels. Not a test: it prints a table; it only fails (exit 2) if a
// method is not exact on noise-free data, which would mean a frame mix-up.
// Usage: hand_eye_bench [--seeds=50] [--poses=random|generator|both]; one
// pose mode at 50 seeds takes ~16 s of CPU (--seeds=5 for a quick look).
//
// Scene per seed (A B_i C = D_i, eq. 7):
//  - truth: A a random rotation, t ~ (2, -0.5, 0.8) +- 0.3 m; C a random
//    rotation, t ~ (+-0.08, +-0.08, 0.14 +- 0.03) m. The marker body faces
//    along its z axis; the cameras look straight at it in the nominal pose
//    (tool down, base (1.6, 0.2, 1.1) m), so the tracker's depth axis is the
//    nominal marker normal.
//  - poses (--poses, default random): "random": N tilts of the nominal pose
//    about the marker centre, each a rotation vector uniform in +-25 deg per
//    axis (so about three axes), plus a shift uniform in +-50 mm per axis
//    (new poses every seed); "generator": the first N poses of
//    GenerateCalibrationPoses (20 deg tilts about x, y, z, the face and body
//    diagonals, then 10 deg ones; 20 mm shifts), the same relative motions
//    every seed while the truth and the noise change.
//  - noise: tracker position (world, along the camera axes), tracker rotation
//    (ee_body, isotropic, sigma = lateral sigma / 0.1 m as for a ~100 mm
//    marker body), robot position (base) and rotation (tool), all Gaussian.
//  - kRefined is given the true noise model (as after characterising the
//    tracker); "kRefined/default-noise" runs it with HandEyeNoise{} instead
//    (0.2 mm isotropic, 1 mrad) to show what a mis-specified model costs
//    (it is too optimistic for the high level, where kRefined then refuses
//    with FailedPrecondition "too many outliers": counted under "fail").
//
// Frame mapping to OpenCV (its ^bT_a maps points in a to b, so ^bT_a is our
// X_b_a; its "camera" is our ee_body, its "gripper" our tool):
//  - calibrateRobotWorldHandEye solves ^cT_w ^wT_b = ^cT_g ^gT_b, i.e.
//    D_i^-1 A = C^-1 B_i^-1: inputs R/t_world2cam = D_i^-1, R/t_base2gripper
//    = B_i^-1; outputs R/t_base2world = A, R/t_gripper2cam = C^-1.
//  - calibrateHandEye (eye-in-hand, AX = XB) takes R/t_gripper2base = B_i,
//    R/t_target2cam = D_i^-1 (target = our world) and returns
//    R/t_cam2gripper = C. It does not give A; we take A as the average
//    (geometry::AverageTransforms) of D_i C^-1 B_i^-1 (eq. 6), inside the
//    timed region.
// OpenCV rotations are projected onto SO(3) before the errors are computed.
// Input conversion to cv::Mat is done before timing.

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <functional>
#include <map>
#include <random>
#include <string>
#include <tuple>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_format.h"
#include "libs/calibration/hand_eye.h"
#include "libs/calibration/pose_generator.h"
#include "libs/geometry/average.h"
#include "libs/geometry/rotation.h"
#include "libs/geometry/statistics.h"

#ifdef VISFORCE_HAVE_OPENCV
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#endif

namespace visforce::calibration {
namespace {

using geometry::Quantile;

constexpr double kDeg = M_PI / 180.0;
constexpr double kMm = 1e-3;

// ---------------------------------------------------------------- scene --

struct NoiseLevel {
  const char* name;
  double tracker_lateral_m;  // sigma across the camera depth axis
  double depth_factor;       // sigma along the depth axis / lateral
  double tracker_rotation_rad;
  double robot_translation_m;
  double robot_rotation_rad;
};

const NoiseLevel kNoiseLevels[] = {
    {"low (tracker 0.1 mm isotropic, 1 mrad; robot 0.05 mm, 0.01 deg)",
     0.1 * kMm, 1.0, 1e-3, 0.05 * kMm, 0.01 * kDeg},
    {"high (tracker 0.3 mm lateral, 1.8 mm depth, 3 mrad; robot 0.05 mm, "
     "0.01 deg)",
     0.3 * kMm, 6.0, 3e-3, 0.05 * kMm, 0.01 * kDeg},
};
const char* const kNoiseShort[] = {"low", "high"};

enum class PoseMode { kRandom, kGenerator };
const char* PoseModeName(PoseMode m) {
  return m == PoseMode::kRandom ? "random" : "generator";
}

Eigen::Isometry3d Pose(const Eigen::Matrix3d& R, const Eigen::Vector3d& t) {
  Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
  X.linear() = R;
  X.translation() = t;
  return X;
}

Eigen::Matrix3d RandomRotation(std::mt19937& rng) {
  std::normal_distribution<double> g(0, 1);
  return Eigen::Quaterniond(g(rng), g(rng), g(rng), g(rng))
      .normalized()
      .toRotationMatrix();
}

#ifdef VISFORCE_HAVE_OPENCV
cv::Mat ToCvR(const Eigen::Matrix3d& R) {
  cv::Mat m(3, 3, CV_64F);
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) m.at<double>(r, c) = R(r, c);
  return m;
}
cv::Mat ToCvT(const Eigen::Vector3d& t) {
  cv::Mat m(3, 1, CV_64F);
  for (int r = 0; r < 3; ++r) m.at<double>(r, 0) = t(r);
  return m;
}
Eigen::Isometry3d FromCv(const cv::Mat& R, const cv::Mat& t) {
  cv::Mat R64, t64;
  R.convertTo(R64, CV_64F);
  t.convertTo(t64, CV_64F);
  Eigen::Matrix3d M;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) M(r, c) = R64.at<double>(r, c);
  return Pose(
      geometry::ProjectToSO3(M),
      Eigen::Vector3d(t64.at<double>(0), t64.at<double>(1), t64.at<double>(2)));
}

// OpenCV's inputs, see the mapping at the top.
struct CvInputs {
  std::vector<cv::Mat> R_world2cam, t_world2cam;        // D_i^-1
  std::vector<cv::Mat> R_base2gripper, t_base2gripper;  // B_i^-1
  std::vector<cv::Mat> R_gripper2base, t_gripper2base;  // B_i
};
#endif

struct Problem {
  Eigen::Isometry3d X_world_base;      // truth A
  Eigen::Isometry3d X_tool_eebody;     // truth C
  std::vector<HandEyeSample> samples;  // with the true tracker covariance
  HandEyeNoise noise_model;            // the noise actually applied
  // The same samples without a per-sample covariance, so that
  // HandEyeOptions::noise alone sets the model.
  std::vector<HandEyeSample> samples_without_covariance;
#ifdef VISFORCE_HAVE_OPENCV
  CvInputs cv;
#endif
};

absl::StatusOr<Problem> MakeProblem(uint32_t seed, PoseMode mode, int num_poses,
                                    int level_index, bool noise_free) {
  const NoiseLevel& level = kNoiseLevels[level_index];
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-1, 1);
  auto u3 = [&] { return Eigen::Vector3d(u(rng), u(rng), u(rng)); };

  Problem p;
  p.X_world_base =
      Pose(RandomRotation(rng), Eigen::Vector3d(2.0, -0.5, 0.8) + 0.3 * u3());
  p.X_tool_eebody =
      Pose(RandomRotation(rng),
           Eigen::Vector3d(0.08 * u(rng), 0.08 * u(rng), 0.14 + 0.03 * u(rng)));
  const Eigen::Isometry3d nominal =
      Pose(Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitY()).toRotationMatrix(),
           Eigen::Vector3d(1.6, 0.2, 1.1));
  const Eigen::Vector3d centre_tool = p.X_tool_eebody.translation();
  const Eigen::Vector3d normal_tool = p.X_tool_eebody.linear().col(2);
  const Eigen::Vector3d viewing_base = -(nominal.linear() * normal_tool);

  // The tracker: depth axis along the viewing direction, random roll.
  Eigen::Matrix3d R_world_camera;
  {
    const Eigen::Vector3d z = p.X_world_base.linear() * viewing_base;
    Eigen::Vector3d x = z.unitOrthogonal();
    const double roll = M_PI * u(rng);
    x = Eigen::AngleAxisd(roll, z) * x;
    R_world_camera.col(0) = x;
    R_world_camera.col(1) = z.cross(x);
    R_world_camera.col(2) = z;
  }

  std::vector<Eigen::Isometry3d> X_base_tool;
  if (mode == PoseMode::kRandom) {
    for (int i = 0; i < num_poses; ++i) {
      const Eigen::Vector3d v = 25 * kDeg * u3();
      Eigen::Isometry3d tilt = Eigen::Isometry3d::Identity();
      tilt.linear() = geometry::ExpSO3(v);
      tilt.translation() = centre_tool - tilt.linear() * centre_tool;
      Eigen::Isometry3d shift = Eigen::Isometry3d::Identity();
      shift.translation() = 0.05 * u3();
      X_base_tool.push_back(nominal * shift * tilt);
    }
  } else {
    CalibrationPoseOptions o;
    o.rotation_angle_rad = 20 * kDeg;
    o.include_half_angle = true;
    o.rotation_center_tool = centre_tool;
    o.translation_step_m = 0.02;
    o.camera_viewing_direction_base = viewing_base;
    o.marker_normal_tool = normal_tool;
    o.max_poses = num_poses;
    absl::StatusOr<CalibrationPoseSet> set =
        GenerateCalibrationPoses(nominal, o);
    if (!set.ok()) return set.status();
    if (static_cast<int>(set->X_base_tool.size()) != num_poses) {
      return absl::FailedPreconditionError(
          absl::StrFormat("pose generator gave %d poses, wanted %d",
                          set->X_base_tool.size(), num_poses));
    }
    X_base_tool = set->X_base_tool;
  }

  const double k = noise_free ? 0.0 : 1.0;
  const Eigen::Vector3d sigma_camera =
      k * level.tracker_lateral_m *
      Eigen::Vector3d(1.0, 1.0, level.depth_factor);
  const Eigen::Matrix3d tracker_cov = R_world_camera *
                                      sigma_camera.cwiseAbs2().asDiagonal() *
                                      R_world_camera.transpose();
  std::mt19937 noise_rng(seed * 7919u + 104729u * (level_index + 1));
  std::normal_distribution<double> g(0, 1);
  auto g3 = [&] {
    return Eigen::Vector3d(g(noise_rng), g(noise_rng), g(noise_rng));
  };
  for (const Eigen::Isometry3d& B : X_base_tool) {
    const Eigen::Isometry3d D = p.X_world_base * B * p.X_tool_eebody;
    HandEyeSample s;
    s.X_world_eebody = Pose(
        D.linear() * geometry::ExpSO3(k * level.tracker_rotation_rad * g3()),
        D.translation() + R_world_camera * sigma_camera.cwiseProduct(g3()));
    s.X_base_tool =
        Pose(B.linear() * geometry::ExpSO3(k * level.robot_rotation_rad * g3()),
             B.translation() + k * level.robot_translation_m * g3());
    p.samples.push_back(s);
  }
  // Tiny floors keep the noise model positive definite without noise.
  p.noise_model.tracker_translation_covariance_world =
      tracker_cov + Eigen::Matrix3d::Identity() * 1e-18;
  p.noise_model.tracker_rotation_sigma_rad =
      std::max(k * level.tracker_rotation_rad, 1e-9);
  p.noise_model.robot_translation_sigma_m =
      std::max(k * level.robot_translation_m, 1e-9);
  p.noise_model.robot_rotation_sigma_rad =
      std::max(k * level.robot_rotation_rad, 1e-9);
  for (HandEyeSample& s : p.samples) {
    s.tracker_translation_covariance_world =
        p.noise_model.tracker_translation_covariance_world;
  }
  p.samples_without_covariance = p.samples;
  for (HandEyeSample& s : p.samples_without_covariance) {
    s.tracker_translation_covariance_world.reset();
  }

#ifdef VISFORCE_HAVE_OPENCV
  for (const HandEyeSample& s : p.samples) {
    const Eigen::Isometry3d D_inv = s.X_world_eebody.inverse();
    const Eigen::Isometry3d B_inv = s.X_base_tool.inverse();
    p.cv.R_world2cam.push_back(ToCvR(D_inv.linear()));
    p.cv.t_world2cam.push_back(ToCvT(D_inv.translation()));
    p.cv.R_base2gripper.push_back(ToCvR(B_inv.linear()));
    p.cv.t_base2gripper.push_back(ToCvT(B_inv.translation()));
    p.cv.R_gripper2base.push_back(ToCvR(s.X_base_tool.linear()));
    p.cv.t_gripper2base.push_back(ToCvT(s.X_base_tool.translation()));
  }
#endif
  return p;
}

// -------------------------------------------------------------- methods --

struct Estimate {
  Eigen::Isometry3d X_world_base;
  Eigen::Isometry3d X_tool_eebody;
};
using SolveFn = std::function<absl::StatusOr<Estimate>(const Problem&)>;

struct Method {
  std::string name;
  bool opencv = false;
  SolveFn solve;
};

SolveFn Ours(HandEyeMethod method, bool true_noise_model) {
  return
      [method, true_noise_model](const Problem& p) -> absl::StatusOr<Estimate> {
        HandEyeOptions o;
        o.method = method;
        if (true_noise_model) o.noise = p.noise_model;
        absl::StatusOr<HandEyeResult> r = SolveHandEye(
            true_noise_model ? p.samples : p.samples_without_covariance, o);
        if (!r.ok()) return r.status();
        return Estimate{r->X_world_base, r->X_tool_eebody};
      };
}

#ifdef VISFORCE_HAVE_OPENCV
SolveFn CvRobotWorld(cv::RobotWorldHandEyeCalibrationMethod method) {
  return [method](const Problem& p) -> absl::StatusOr<Estimate> {
    cv::Mat R_base2world, t_base2world, R_gripper2cam, t_gripper2cam;
    try {
      cv::calibrateRobotWorldHandEye(p.cv.R_world2cam, p.cv.t_world2cam,
                                     p.cv.R_base2gripper, p.cv.t_base2gripper,
                                     R_base2world, t_base2world, R_gripper2cam,
                                     t_gripper2cam, method);
    } catch (const cv::Exception& e) {
      return absl::InternalError(e.what());
    }
    return Estimate{FromCv(R_base2world, t_base2world),
                    FromCv(R_gripper2cam, t_gripper2cam).inverse()};
  };
}

SolveFn CvHandEye(cv::HandEyeCalibrationMethod method) {
  return [method](const Problem& p) -> absl::StatusOr<Estimate> {
    cv::Mat R_cam2gripper, t_cam2gripper;
    try {
      cv::calibrateHandEye(p.cv.R_gripper2base, p.cv.t_gripper2base,
                           p.cv.R_world2cam, p.cv.t_world2cam, R_cam2gripper,
                           t_cam2gripper, method);
    } catch (const cv::Exception& e) {
      return absl::InternalError(e.what());
    }
    Estimate est;
    est.X_tool_eebody = FromCv(R_cam2gripper, t_cam2gripper);
    if (!est.X_tool_eebody.matrix().allFinite()) {
      return absl::InternalError("non-finite cam2gripper");
    }
    // A = average of D_i C^-1 B_i^-1 (eq. 6).
    geometry::TransformList As;
    const Eigen::Isometry3d C_inv = est.X_tool_eebody.inverse();
    for (const HandEyeSample& s : p.samples) {
      As.push_back(s.X_world_eebody * C_inv * s.X_base_tool.inverse());
    }
    absl::StatusOr<Eigen::Isometry3d> A = geometry::AverageTransforms(As);
    if (!A.ok()) return A.status();
    est.X_world_base = *A;
    return est;
  };
}
#endif

std::vector<Method> AllMethods() {
  std::vector<Method> m = {
      {"kParkMartin", false, Ours(HandEyeMethod::kParkMartin, true)},
      {"kTsaiLenz", false, Ours(HandEyeMethod::kTsaiLenz, true)},
      {"kShah", false, Ours(HandEyeMethod::kShah, true)},
      {"kRefined", false, Ours(HandEyeMethod::kRefined, true)},
      {"kRefined/default-noise", false, Ours(HandEyeMethod::kRefined, false)},
  };
#ifdef VISFORCE_HAVE_OPENCV
  m.push_back({"cv RW-HE SHAH", true,
               CvRobotWorld(cv::CALIB_ROBOT_WORLD_HAND_EYE_SHAH)});
  m.push_back(
      {"cv RW-HE LI", true, CvRobotWorld(cv::CALIB_ROBOT_WORLD_HAND_EYE_LI)});
  m.push_back({"cv HE TSAI", true, CvHandEye(cv::CALIB_HAND_EYE_TSAI)});
  m.push_back({"cv HE PARK", true, CvHandEye(cv::CALIB_HAND_EYE_PARK)});
  m.push_back({"cv HE HORAUD", true, CvHandEye(cv::CALIB_HAND_EYE_HORAUD)});
  m.push_back({"cv HE ANDREFF", true, CvHandEye(cv::CALIB_HAND_EYE_ANDREFF)});
  m.push_back(
      {"cv HE DANIILIDIS", true, CvHandEye(cv::CALIB_HAND_EYE_DANIILIDIS)});
#endif
  return m;
}

// ---------------------------------------------------------------- stats --

// Errors of one estimate: A rotation (deg), A translation (mm), C rotation
// (deg), C translation (mm).
struct Errors {
  double v[4];
};
Errors ErrorsOf(const Estimate& e, const Problem& p) {
  Errors r;
  r.v[0] =
      geometry::AngleBetween(e.X_world_base.linear(), p.X_world_base.linear()) /
      kDeg;
  r.v[1] =
      (e.X_world_base.translation() - p.X_world_base.translation()).norm() /
      kMm;
  r.v[2] = geometry::AngleBetween(e.X_tool_eebody.linear(),
                                  p.X_tool_eebody.linear()) /
           kDeg;
  r.v[3] =
      (e.X_tool_eebody.translation() - p.X_tool_eebody.translation()).norm() /
      kMm;
  return r;
}

// Linear interpolation between order statistics; q in [0, 1].
struct Cell {
  std::vector<double> err[4];      // successful runs only
  std::vector<double> by_seed[4];  // one per seed, NaN where it failed
  std::vector<double> time_us;
  int failures = 0;
  std::string first_failure;
};

struct RunResult {
  absl::StatusOr<Estimate> estimate;
  double time_us;
};
RunResult Run(const Method& m, const Problem& p) {
  const auto t0 = std::chrono::steady_clock::now();
  absl::StatusOr<Estimate> e = m.solve(p);
  const auto t1 = std::chrono::steady_clock::now();
  return {std::move(e),
          std::chrono::duration<double, std::micro>(t1 - t0).count()};
}

// ------------------------------------------------------------ harness --

const int kPoseCounts[] = {5, 10, 20, 40};

// Every method must reproduce the truth on noise-free data; otherwise a
// frame convention is wrong and the accuracy table would be meaningless.
bool SanityCheck(const std::vector<Method>& methods,
                 const std::vector<PoseMode>& modes) {
  std::printf(
      "Sanity check: noise-free data (seeds 1-3, N = 5 and 40, "
      "pose modes");
  for (PoseMode m : modes) std::printf(" %s", PoseModeName(m));
  std::printf("); limit 1e-6 rad and 1e-6 m\n");
  bool ok = true;
  for (const Method& m : methods) {
    double max_rot = 0, max_trans = 0;
    std::string failure;
    for (PoseMode mode : modes) {
      for (int n : {5, 40}) {
        for (uint32_t seed : {1u, 2u, 3u}) {
          absl::StatusOr<Problem> p = MakeProblem(seed, mode, n, 0, true);
          if (!p.ok()) {
            std::printf("  scene: %s\n", p.status().ToString().c_str());
            return false;
          }
          absl::StatusOr<Estimate> e = m.solve(*p);
          if (!e.ok()) {
            failure = absl::StrFormat("%s N=%d seed %d: %s", PoseModeName(mode),
                                      n, seed, e.status().ToString());
            continue;
          }
          const Errors err = ErrorsOf(*e, *p);
          max_rot = std::max({max_rot, err.v[0] * kDeg, err.v[2] * kDeg});
          max_trans = std::max({max_trans, err.v[1] * kMm, err.v[3] * kMm});
        }
      }
    }
    const bool pass = failure.empty() && max_rot < 1e-6 && max_trans < 1e-6;
    ok = ok && pass;
    std::printf("  %-24s max rot %.1e rad  max trans %.1e m  %s%s\n",
                m.name.c_str(), max_rot, max_trans, pass ? "ok" : "FAILED ",
                failure.c_str());
  }
  return ok;
}

void PrintTable(const std::vector<Method>& methods,
                std::map<std::tuple<int, int, int, int>, Cell>& cells,
                PoseMode mode, int level, int seeds) {
  std::printf("\n=== poses: %s | noise: %s | %d seeds ===\n",
              PoseModeName(mode), kNoiseLevels[level].name, seeds);
  std::printf("%-24s %3s %4s | %17s %17s | %17s %17s | %9s\n", "method", "N",
              "fail", "A rot deg", "A trans mm", "C rot deg", "C trans mm",
              "time us");
  std::printf("%-24s %3s %4s | %17s %17s | %17s %17s | %9s\n", "", "", "",
              "median    p90", "median    p90", "median    p90",
              "median    p90", "median");
  for (int n : kPoseCounts) {
    for (size_t mi = 0; mi < methods.size(); ++mi) {
      const Cell& c =
          cells[{static_cast<int>(mode), level, n, static_cast<int>(mi)}];
      std::printf("%-24s %3d %4d |", methods[mi].name.c_str(), n, c.failures);
      for (int k = 0; k < 4; ++k) {
        std::printf(" %8.4f %8.4f", Quantile(c.err[k], 0.5),
                    Quantile(c.err[k], 0.9));
        if (k == 1) std::printf(" |");
      }
      std::printf(" | %9.1f\n", Quantile(c.time_us, 0.5));
    }
    std::printf("\n");
  }
  for (int n : kPoseCounts) {
    for (size_t mi = 0; mi < methods.size(); ++mi) {
      const Cell& c =
          cells[{static_cast<int>(mode), level, n, static_cast<int>(mi)}];
      if (c.failures > 0) {
        std::printf("  note: %s N=%d failed %d times, e.g. %s\n",
                    methods[mi].name.c_str(), n, c.failures,
                    c.first_failure.c_str());
      }
    }
  }
}

// Fraction of the seeds (both succeeded) where a's error is below b's.
double WinRate(const std::vector<double>& a, const std::vector<double>& b) {
  int wins = 0, total = 0;
  for (size_t i = 0; i < a.size() && i < b.size(); ++i) {
    if (std::isnan(a[i]) || std::isnan(b[i])) continue;
    ++total;
    wins += a[i] < b[i];
  }
  return total > 0 ? static_cast<double>(wins) / total : NAN;
}

// kRefined against the best OpenCV method (by median), metric by metric:
// ratio of the medians, ratio of the p90s (best OpenCV p90) and the paired
// win rate on the same seeds against the best-median method.
void PrintVerdict(const std::vector<Method>& methods,
                  std::map<std::tuple<int, int, int, int>, Cell>& cells,
                  PoseMode mode, int level) {
  int refined = -1;
  bool any_cv = false;
  for (size_t i = 0; i < methods.size(); ++i) {
    if (methods[i].name == "kRefined") refined = static_cast<int>(i);
    any_cv = any_cv || methods[i].opencv;
  }
  if (refined < 0 || !any_cv) return;
  static const char* const kMetric[4] = {"A rot", "A trans", "C rot",
                                         "C trans"};
  std::printf(
      "\nkRefined vs best OpenCV, poses %s, noise %s: median ratio / p90 "
      "ratio / paired win rate (< 1, < 1, > 50%% = kRefined better)\n",
      PoseModeName(mode), kNoiseShort[level]);
  for (int n : kPoseCounts) {
    const Cell& r = cells[{static_cast<int>(mode), level, n, refined}];
    std::printf("  N=%2d", n);
    bool beats_all = true;
    for (int k = 0; k < 4; ++k) {
      double best_med = INFINITY, best_p90 = INFINITY;
      int best = -1;
      for (size_t i = 0; i < methods.size(); ++i) {
        if (!methods[i].opencv) continue;
        const Cell& c =
            cells[{static_cast<int>(mode), level, n, static_cast<int>(i)}];
        if (c.err[k].empty()) continue;
        const double med = Quantile(c.err[k], 0.5);
        if (med < best_med) {
          best_med = med;
          best = static_cast<int>(i);
        }
        best_p90 = std::min(best_p90, Quantile(c.err[k], 0.9));
      }
      if (best < 0) continue;
      const Cell& b = cells[{static_cast<int>(mode), level, n, best}];
      const double med_ratio = Quantile(r.err[k], 0.5) / best_med;
      const double p90_ratio = Quantile(r.err[k], 0.9) / best_p90;
      beats_all = beats_all && med_ratio < 1;
      std::printf(" | %s %.2f %.2f %3.0f%% %s", kMetric[k], med_ratio,
                  p90_ratio, 100 * WinRate(r.by_seed[k], b.by_seed[k]),
                  methods[best].name.substr(3).c_str());
    }
    std::printf(" | %s\n", beats_all ? "beats all" : "does NOT beat all");
  }
}

int Main(int argc, char** argv) {
  int seeds = 50;
  std::vector<PoseMode> modes = {PoseMode::kRandom};
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a.rfind("--seeds=", 0) == 0) {
      if (!absl::SimpleAtoi(a.substr(8), &seeds) || seeds < 1) {
        std::fprintf(stderr, "--seeds=%s: need a positive integer\n",
                     a.substr(8).c_str());
        return 1;
      }
    } else if (a == "--poses=random") {
      modes = {PoseMode::kRandom};
    } else if (a == "--poses=generator") {
      modes = {PoseMode::kGenerator};
    } else if (a == "--poses=both") {
      modes = {PoseMode::kRandom, PoseMode::kGenerator};
    } else {
      std::fprintf(stderr,
                   "usage: %s [--seeds=N (default 50)] "
                   "[--poses=random|generator|both (default random)]\n",
                   argv[0]);
      return a == "--help" ? 0 : 1;
    }
  }

  const std::vector<Method> methods = AllMethods();
#ifndef VISFORCE_HAVE_OPENCV
  std::printf("OpenCV not found at configure time: OpenCV rows left out.\n");
#endif
  if (!SanityCheck(methods, modes)) {
    std::printf("ABORT: a method is not exact on noise-free data.\n");
    return 2;
  }

  std::map<std::tuple<int, int, int, int>, Cell> cells;
  const auto start = std::chrono::steady_clock::now();
  for (PoseMode mode : modes) {
    for (int level = 0; level < 2; ++level) {
      for (int n : kPoseCounts) {
        for (int seed = 1; seed <= seeds; ++seed) {
          absl::StatusOr<Problem> p =
              MakeProblem(static_cast<uint32_t>(seed), mode, n, level, false);
          if (!p.ok()) {
            std::printf("scene %s N=%d seed %d: %s\n", PoseModeName(mode), n,
                        seed, p.status().ToString().c_str());
            return 1;
          }
          for (size_t mi = 0; mi < methods.size(); ++mi) {
            Cell& c =
                cells[{static_cast<int>(mode), level, n, static_cast<int>(mi)}];
            RunResult r = Run(methods[mi], *p);
            if (!r.estimate.ok()) {
              if (c.failures++ == 0) {
                c.first_failure = absl::StrFormat(
                    "seed %d: %s", seed, r.estimate.status().ToString());
              }
              for (int k = 0; k < 4; ++k) c.by_seed[k].push_back(NAN);
              continue;
            }
            const Errors e = ErrorsOf(*r.estimate, *p);
            for (int k = 0; k < 4; ++k) {
              c.err[k].push_back(e.v[k]);
              c.by_seed[k].push_back(e.v[k]);
            }
            c.time_us.push_back(r.time_us);
          }
        }
      }
    }
  }
  const double elapsed_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start)
          .count();

  std::printf(
      "\nErrors vs truth: A = X_world_base, C = X_tool_eebody. OpenCV "
      "calibrateHandEye rows get A from the average of D_i C^-1 B_i^-1.\n");
  for (PoseMode mode : modes) {
    for (int level = 0; level < 2; ++level) {
      PrintTable(methods, cells, mode, level, seeds);
      PrintVerdict(methods, cells, mode, level);
    }
  }
  std::printf("\nTotal %.1f s\n", elapsed_s);
  return 0;
}

}  // namespace
}  // namespace visforce::calibration

int main(int argc, char** argv) {
  return visforce::calibration::Main(argc, argv);
}
