// Probe (pivot) calibration (paper §3.2, eq. 13-23).
//
// The probe is turned about its tip resting in a fixed divot; every sample
// X_world_probebody = (R_i, t_i) then satisfies R_i p_tip + t_i = p_pivot
// (eq. 15-16), with p_tip the tip in probe_body and p_pivot the divot in
// world. Two formulations:
//  - kDifference (eq. 18-23): subtracting samples pairwise eliminates the
//    pivot, (R_i - R_j) p_tip = t_j - t_i, stacked over consecutive pairs
//    (the paper) or all pairs, solved by the normal equations (eq. 23); the
//    pivot is then the mean of R_i p_tip + t_i.
//  - kLeastSquares: [R_i  -I] [p_tip; p_pivot] = -t_i for all samples at
//    once (QR). This is the maximum-likelihood fit for isotropic noise;
//    over all pairs the difference form gives exactly the same answer.
// Bad samples (the tip slipped) are trimmed iteratively.
#ifndef VISFORCE_LIBS_CALIBRATION_PIVOT_H_
#define VISFORCE_LIBS_CALIBRATION_PIVOT_H_

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <string_view>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace visforce::calibration {

// The most samples SolvePivot accepts (the rotation range compares every
// pair of orientations: ~0.1 s at the limit).
inline constexpr int kMaxPivotSamples = 10000;
// |translation| of every input pose must be at most this (m).
inline constexpr double kMaxPivotTranslationM = 100.0;

enum class PivotMethod { kDifference, kLeastSquares };
std::string_view PivotMethodName(PivotMethod method);

enum class PivotPairing {
  kConsecutive,  // (i, i+1), eq. 21
  kAllPairs,     // every (i, j), i < j
};

struct PivotOptions {
  PivotMethod method = PivotMethod::kLeastSquares;
  PivotPairing pairing = PivotPairing::kConsecutive;  // kDifference only

  // Conditioning. The rotation range is the largest angle between two
  // sample orientations; below 15 deg the tip is poorly determined (its
  // error grows as noise / angle). The condition number is
  // s_max / s_min of the stacked centred rotations [R_i - mean(R)] (the
  // p_tip block of the normal equations): ~1.4 for a cone of tilts, infinite
  // for a spin about one axis (the tip's position along it is then unknown).
  double min_rotation_range_rad = 0.2617993877991494;  // 15 deg
  double max_condition_number = 20.0;
  // Tolerance on |R^T R - I|_max of every input rotation.
  double rotation_tolerance = 1e-6;

  // Trimming: after each solve the tip residual noise is estimated from the
  // data: the covariance S of e_i = R_i p_tip + t_i - p_pivot over the kept
  // samples within 20x the low median of |e|^2 (so a slip cannot inflate
  // it), divided by the degrees of freedom (n - 2 per axis). Each error is
  // then measured in that noise, m_i = sqrt(e_i^T S^-1 e_i), whatever axis
  // dominates it (a slip across the depth axis stands out as much as one
  // along it). Samples with m_i > trim_median_factor * median(m) and |e_i| >
  // trim_floor_m, or with |e_i| > trim_threshold_m when that is > 0, are
  // dropped and the fit repeated, up to max_trim_iterations times. The
  // factor 5 is ~7.7 sigma of a 3-D Gaussian; trim_floor_m keeps the trim
  // from eating good samples when the errors are all tiny.
  bool trim_outliers = true;
  double trim_median_factor = 5.0;
  double trim_threshold_m = 0.0;
  double trim_floor_m = 1e-4;
  int max_trim_iterations = 5;
  // More trimmed than this fraction of the samples is an error (the tip
  // slipped too often or the probe is loose).
  double max_trim_fraction = 0.3;
};

struct PivotResult {
  PivotMethod method = PivotMethod::kLeastSquares;
  Eigen::Vector3d p_probebody_tip = Eigen::Vector3d::Zero();  // m
  Eigen::Vector3d p_world_pivot = Eigen::Vector3d::Zero();    // m
  // |R_i p_tip + t_i - p_pivot| (m) for every input sample, dropped ones too.
  std::vector<double> sample_error_m;
  std::vector<int> dropped_indices;  // ascending
  int num_samples_used = 0;
  // Over the samples used (e_i = R_i p_tip + t_i - p_pivot, world axes):
  double rms_3d_m = 0;         // sqrt(mean |e|^2)
  double mean_distance_m = 0;  // mean |e|
  double max_distance_m = 0;   // max |e|
  double rms_x_m = 0;          // sqrt(mean e_x^2)
  double rms_y_m = 0;
  double rms_z_m = 0;
  // Of the samples used; see PivotOptions.
  double rotation_range_rad = 0;
  double condition_number = 0;
  int trim_iterations = 0;
  // The tip residual noise estimated from the samples used (see
  // PivotOptions' trimming): its covariance S (m^2, world) and
  // sqrt(trace(S) / 3), the per-axis sigma.
  Eigen::Matrix3d residual_covariance_world = Eigen::Matrix3d::Zero();
  double residual_sigma_m = 0;
  // Covariance of the estimates under that noise (m^2; p_tip in probe_body,
  // p_pivot in world), from the least-squares system (the sandwich
  // N^-1 (sum A_i^T S A_i) N^-1 with A_i = [R_i -I]); kDifference reports
  // that of the least-squares fit, which it equals over all pairs.
  Eigen::Matrix3d tip_covariance_probebody = Eigen::Matrix3d::Zero();
  Eigen::Matrix3d pivot_covariance_world = Eigen::Matrix3d::Zero();
};

// Errors: InvalidArgument for fewer than 3 or more than kMaxPivotSamples
// samples, non-finite or non-orthonormal rotations, translations that are
// not finite or beyond kMaxPivotTranslationM, or bad options (naming the
// sample as samples[i] or the field); FailedPrecondition when the rotation
// range is below min_rotation_range_rad or the condition number above
// max_condition_number (both reported), when trimming would drop more than
// max_trim_fraction of the samples, or when the result is not finite
// (CheckPivotResult).
absl::StatusOr<PivotResult> SolvePivot(
    const std::vector<Eigen::Isometry3d>& X_world_probebody,
    const PivotOptions& options = {});

// The one check of a result before it is returned or stored: finite tip,
// pivot, errors, metrics and covariances, and at least 3 samples used;
// FailedPrecondition saying what is not.
absl::Status CheckPivotResult(const PivotResult& result);

// The two formulations, regardless of options.method.
absl::StatusOr<PivotResult> SolvePivotDifference(
    const std::vector<Eigen::Isometry3d>& X_world_probebody,
    const PivotOptions& options = {});
absl::StatusOr<PivotResult> SolvePivotLeastSquares(
    const std::vector<Eigen::Isometry3d>& X_world_probebody,
    const PivotOptions& options = {});

}  // namespace visforce::calibration

#endif  // VISFORCE_LIBS_CALIBRATION_PIVOT_H_
