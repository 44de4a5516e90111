// Registration of corresponding hole sets (paper §3.3.1-3.3.2, eq. 24-34, 45).
//
// Inputs are two point sets in the tracker `world` frame, index by index:
//   p_workpiece_world[i]  hole i of the workpiece, probed while the robot holds
//                         it (the paper's P_s1, centroid O_s1);
//   p_mount_world[i]      the matching hole of the mounting surface (P_s2,
//                         centroid O_s2).
//
// Directions (read this before using R):
//   * Our motion M = motion_world = [R_wp_to_mount, t_wp_to_mount_m] is the
//     rigid motion, expressed in world, to apply to the workpiece (and to
//     everything rigidly held with it, e.g. ee_body) so that its holes land on
//     the mount holes:  p_mount_world[i] ≈ M · p_workpiece_world[i].
//   * The paper's R (Table 2, eq. 34, 45) goes the other way: it maps the
//     centred MOUNT holes onto the centred WORKPIECE holes,
//       (Ps1_i − Os1) ≈ R_paper · (Ps2_i − Os2),   R_paper = R_wp_to_mountᵀ.
//     Its T (eq. 26) is the centroid shift O_s2 − O_s1, not our t.
#ifndef VISFORCE_LIBS_REGISTRATION_REGISTRATION_H_
#define VISFORCE_LIBS_REGISTRATION_REGISTRATION_H_

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace visforce::registration {

// The most corresponding holes RegisterPointSets accepts (kRobust is linear
// in them: ~1 s at the limit, see bench/solver_limits_bench).
inline constexpr int kMaxRegistrationPoints = 10000;
// |p| of every hole must be at most this (m).
inline constexpr double kMaxRegistrationCoordinateM = 100.0;

using PointList = std::vector<Eigen::Vector3d>;
using CovarianceList = std::vector<Eigen::Matrix3d>;

enum class RegistrationMethod {
  // The paper's axis/angle construction (eq. 24-34): axis from the SVD of
  // the displacements, one eq. 32 angle per pair, combined per
  // PaperAngleCombination. Ill-conditioned when the holes are (nearly)
  // coplanar and the rotation axis lies (nearly) in their plane, which is
  // the paper's own experiment: on Table 1 (rounded to 0.1 mm) it gives
  // max |ΔZ| = 7.4 mm where the paper printed 2.9 mm, and re-rounding the
  // table by ±0.05 mm spreads that over ~1.9-15 mm (5-95 %); SVD stays at
  // 0.74-0.90 mm. A warning says so; exactly parallel displacements are an
  // error.
  kPaperAxisAngle,
  // Least squares (Arun/Umeyama), rigid, no scale, det-corrected.
  kSvd,
  // Maximum-likelihood fit with per-hole 3x3 covariances of both sets
  // (Ceres, unit-quaternion manifold), started from kSvd.
  kWeighted,
  // Reweighted least trimmed squares over 3-hole subsets: finds mis-probed
  // holes and swapped correspondences, fits the rest.
  kRobust,
};
std::string_view RegistrationMethodName(RegistrationMethod method);

// How kPaperAxisAngle combines the per-pair angles of eq. 31-32 (the paper
// gives one angle per pair and does not say how it combines them).
enum class PaperAngleCombination {
  // Plain mean over the used pairs. Default: with Table 2's own axis it gives
  // Table 2's angle to 0.006°, the lever-weighted mean is 0.05° off.
  kMean,
  // Mean weighted by the lever |p_i q_i × v| (pairs near the axis are noisy).
  kLeverWeightedMean,
  kMedian,
};

struct RegistrationOptions {
  RegistrationMethod method = RegistrationMethod::kSvd;

  // A set is collinear when the RMS spread off its best-fit line is below
  // this fraction of its RMS extent along the line: the rotation about that
  // line would be set by noise alone.
  double min_spread_ratio = 1e-3;

  // kPaperAxisAngle.
  PaperAngleCombination paper_angle_combination = PaperAngleCombination::kMean;
  // Pairs whose lever |p_i q_i × v| is below this fraction of the largest
  // lever are skipped (eq. 31 divides by it).
  double paper_min_lever_ratio = 1e-3;
  // Warn when the displacement vectors span little more than one direction
  // (second singular value of N below this fraction of the first): the axis
  // of eq. 30 is then poorly determined. Below 1e-9 it is an error.
  double paper_axis_warning_ratio = 0.05;

  // kWeighted (required there) and kRobust (optional: residuals are then
  // scored as Mahalanobis distances). Per-hole covariances in world, m²,
  // one per hole or empty (= that set is exact). Not both empty for
  // kWeighted.
  CovarianceList workpiece_covariances;
  CovarianceList mount_covariances;
  int max_iterations = 100;  // Ceres iterations.

  // kRobust. Without covariances a hole is an outlier when its residual —
  // against the fit of the other consistent holes (leave-one-out for holes in
  // the fit) — exceeds max(outlier_threshold_factor · median of those
  // residuals over the fitted holes, min_outlier_threshold_m). That scalar
  // scale suits roughly isotropic noise; under depth-dominated noise (6x) it
  // misses errors of a few depth sigmas and flags ~5% of clean 12-hole sets.
  // Give covariances then: a hole is an outlier when its Mahalanobis
  // distance under cov(e_i) = R Σwp_i Rᵀ + Σmount_i exceeds
  // outlier_mahalanobis_threshold (measured, σ 0.2 mm, depth 6x: a 5 mm
  // error in a random direction found in 183 of 200 sets, 0 of 200 clean
  // sets flagged).
  double outlier_threshold_factor = 5.0;
  double min_outlier_threshold_m = 0.5e-3;
  double outlier_mahalanobis_threshold = 5.0;
  // All 3-hole subsets are tried when there are at most this many, otherwise
  // this many random ones (std::mt19937 seeded with `seed`).
  int max_subsets = 2000;
  std::uint32_t seed = 1;

  // Called between kRobust's subsets and iterations; a non-OK status (e.g.
  // the caller's CANCELLED or DEADLINE_EXCEEDED) stops the fit and is
  // returned as is. Unset = never interrupted.
  std::function<absl::Status()> check_interrupt;
};

// Per-hole matching errors of a given motion (fields shared by
// RegistrationResult).
struct MatchingErrors {
  // Ours, world frame at the target: e_i = M · p_workpiece_world[i] −
  // p_mount_world[i] (where the moved workpiece hole lands, minus the mount
  // hole), metres.
  std::vector<Eigen::Vector3d> error_m;
  // Eq. 45 in the paper's orientation (Table 3):
  //   ΔP_i = R_paper (Ps2_i − Os2) + T45 − (Ps1_i − Os1) = −R_wp_to_mountᵀ e_i
  // with T45 = R_paper (Os2 − t) − Os1 the leftover centroid offset. T45 is 0
  // for the paper and SVD methods (both sets centred, "T cancels", as in
  // Table 3); weighting and outlier rejection can move the fit off the plain
  // centroids. Metres.
  std::vector<Eigen::Vector3d> paper_error_m;
  double rms_3d_m = 0;     // sqrt(mean_i |e_i|²), all holes (= for ΔP_i).
  double max_error_m = 0;  // max_i |e_i|.
  Eigen::Vector3d max_abs_axis_error_m = Eigen::Vector3d::Zero();  // of e_i
  Eigen::Vector3d max_abs_axis_paper_error_m =
      Eigen::Vector3d::Zero();  // of ΔP_i (Table 3's axes)
  double inlier_rms_3d_m = 0;   // as rms_3d_m over the holes not flagged.
};

// Internals of kPaperAxisAngle, in the paper's orientation: p_i = Ps2_i − Os2
// (mount, centred), q_i = Ps1_i − Os1 (workpiece, centred), rotation about v
// by angle takes p_i to q_i.
struct PaperAxisAngleDetails {
  Eigen::Vector3d axis = Eigen::Vector3d::UnitZ();  // v, eq. 30, unit
  double angle_rad = 0;                             // combined θ
  // Singular values of N (eq. 29-30), descending, m. v belongs to the last;
  // a second one near zero means the axis is undetermined.
  Eigen::Vector3d displacement_singular_values_m = Eigen::Vector3d::Zero();
  std::vector<double> pair_angle_rad;  // eq. 32 per pair (0 when skipped)
  std::vector<double> pair_lever_m;    // |p_i q_i × v|
  std::vector<bool> pair_used;
};

struct WeightedDetails {
  double initial_chi2 = 0;          // Σ Mahalanobis² at the SVD start
  double final_chi2 = 0;            // Σ Mahalanobis² at the optimum
  std::vector<double> mahalanobis;  // per hole, at the optimum
  int iterations = 0;
};

struct OutlierReport {
  enum class Kind {
    kMisprobed,    // off the consensus (the workpiece or the mount probe)
    kSwappedPair,  // fits once its mount hole is exchanged with `partner`'s
  };
  int index = -1;
  Kind kind = Kind::kMisprobed;
  int partner = -1;                                      // kSwappedPair only
  Eigen::Vector3d residual_m = Eigen::Vector3d::Zero();  // e_i
  std::string reason;  // for a person: sizes, threshold, what to do
};

struct RegistrationResult : MatchingErrors {
  RegistrationMethod method = RegistrationMethod::kSvd;

  // The motion to apply in world to the workpiece (see the top of the file):
  //   p_mount_world ≈ R_wp_to_mount · p_workpiece_world + t_wp_to_mount_m.
  Eigen::Matrix3d R_wp_to_mount = Eigen::Matrix3d::Identity();
  Eigen::Vector3d t_wp_to_mount_m = Eigen::Vector3d::Zero();
  Eigen::Isometry3d motion_world = Eigen::Isometry3d::Identity();

  // The paper's numbers (Table 2): R_paper = R_wp_to_mountᵀ (mount-centred →
  // workpiece-centred) and T_paper_m = O_s2 − O_s1 (eq. 26).
  Eigen::Matrix3d R_paper = Eigen::Matrix3d::Identity();
  Eigen::Vector3d T_paper_m = Eigen::Vector3d::Zero();
  Eigen::Vector3d centroid_workpiece_m = Eigen::Vector3d::Zero();  // O_s1
  Eigen::Vector3d centroid_mount_m = Eigen::Vector3d::Zero();      // O_s2

  // kRobust: flagged holes (ascending) and why; they are left out of the
  // fit. Swapped pairs list both indices.
  std::vector<int> outlier_indices;
  std::vector<OutlierReport> outliers;

  // Conditions worth a look that did not stop the fit.
  std::vector<std::string> warnings;

  std::optional<PaperAxisAngleDetails> paper;  // kPaperAxisAngle
  std::optional<WeightedDetails> weighted;     // kWeighted
};

// Registers the workpiece holes onto the mount holes with options.method.
// Errors (InvalidArgument unless noted), each naming the set/hole and why:
// fewer than 3 or more than kMaxRegistrationPoints holes, sizes differ,
// coordinates non-finite or beyond kMaxRegistrationCoordinateM, all holes
// coincident or collinear, covariance list of the wrong size / covariance
// non-finite, asymmetric or not positive definite, kWeighted without
// covariances, kRobust with fewer than 5 holes; FailedPrecondition when the
// method cannot decide on this data (paper axis undetermined, no consistent
// 3-hole subset, fewer than 3 holes within kRobust's threshold, solver
// failure, a result CheckRegistrationResult refuses); whatever
// check_interrupt returned.
absl::StatusOr<RegistrationResult> RegisterPointSets(
    const PointList& p_workpiece_world, const PointList& p_mount_world,
    const RegistrationOptions& options = {});

// The one check of a result before it is returned: finite rotation (a
// rotation), translation and errors, and at least 3 inliers;
// FailedPrecondition saying what is not.
absl::Status CheckRegistrationResult(const RegistrationResult& result);

// Matching errors of a given motion_world (checked as a rigid transform).
// inlier_rms_3d_m = rms_3d_m.
absl::StatusOr<MatchingErrors> EvaluateMotion(
    const Eigen::Isometry3d& motion_world, const PointList& p_workpiece_world,
    const PointList& p_mount_world);

// Eq. 45 for a rotation in the paper's orientation with both sets centred:
// ΔP_i = R_paper (Ps2_i − Os2) − (Ps1_i − Os1), metres. R_paper must be a
// rotation to 1e-3 (the paper prints it to 4 digits) and is used as given.
absl::StatusOr<std::vector<Eigen::Vector3d>> PaperMatchingErrors(
    const Eigen::Matrix3d& R_paper, const PointList& p_s1_world,
    const PointList& p_s2_world);

// Eq. 31-32 for one pair: the angle in (−π, π] of the rotation about the unit
// axis v (through the origin) that takes p to q, and its lever |(q − p) × v|.
// Lever 0 (q − p parallel to v, or p = q) gives angle 0.
struct PairAngle {
  double angle_rad = 0;
  double lever_m = 0;
};
PairAngle PaperPairAngle(const Eigen::Vector3d& p, const Eigen::Vector3d& q,
                         const Eigen::Vector3d& v);

}  // namespace visforce::registration

#endif  // VISFORCE_LIBS_REGISTRATION_REGISTRATION_H_
