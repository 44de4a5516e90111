// How well a pivot session has covered the probe's orientations (paper §3.2):
// the metrology service records probe poses while the operator pivots the
// probe about its tip and stops as soon as this says the poses are enough
// for the solver (libs/calibration/pivot.h), or tells the operator what is
// missing.
//
// Three things make a pivot well posed, and each is measured here:
//  - the rotation range: the largest angle between two orientations (the
//    tip's error grows as noise / range; the solver refuses less than its
//    min_rotation_range_rad);
//  - rotations about two non-parallel axes: a tilt back and forth in one
//    plane leaves the tip's position along the tilt axis unknown. Measured
//    as axis_spread = sqrt(l2 / l1), l1 >= l2 the two largest eigenvalues of
//    sum w_k a_k a_k^T over the bucket representatives k, a_k the unit axis
//    of R_mean^T R_k and w_k its angle squared: 0 for one axis, 1 for a
//    cone swept all round;
//  - samples spread over orientation buckets rather than piled in one: the
//    orientations are binned on a grid of rotation vectors log(R_0^T R_i)
//    (R_0 the first sample) with cells of bucket_size_rad; at least
//    min_buckets cells must be occupied and none may hold more than
//    max_bucket_fraction of the samples (an operator who rests most of the
//    session in one pose weights the fit towards it).
// Every statistic is computed over the buckets' first samples (at most one
// per cell), so Evaluate costs O(buckets^2) whatever the session length.
//
// And the precision: the least-squares pivot system [R_i -I][p_tip; p_pivot]
// = -t_i is accumulated as the poses come (normal equations, O(1) per
// pose), and its tip standard deviation predicted as sqrt(s^2 l_max) with
// s^2 the residual variance per axis and l_max the largest eigenvalue of
// the tip block of the inverse normal matrix. The tracker's noise on the
// tip of one frame is about a millimetre, so it takes thousands of frames
// (seconds of pivoting at 240 Hz) to bring the tip to a few hundredths.
// A session is `usable` once the geometry is right (the solver will not
// refuse it) and `enough` once the predicted tip deviation is also at most
// max_tip_stddev_m.
#ifndef VISFORCE_LIBS_METROLOGY_PIVOT_COVERAGE_H_
#define VISFORCE_LIBS_METROLOGY_PIVOT_COVERAGE_H_

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <algorithm>
#include <array>
#include <cstdint>
#include <map>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "libs/metrology/probe_samples.h"

namespace visforce::metrology {

struct PivotCoverageOptions {
  // The solver's minimum (PivotOptions::min_rotation_range_rad, 15 deg).
  double min_rotation_range_rad = 0.2617993877991494;
  double min_axis_spread = 0.3;
  double bucket_size_rad = 0.0872664625997165;  // 5 deg
  int min_buckets = 20;
  double max_bucket_fraction = 0.5;
  // Valid samples needed whatever the coverage.
  int min_samples = 200;
  // Predicted tip standard deviation (largest axis) to stop at, m; 0 = stop
  // as soon as the geometry is right.
  double max_tip_stddev_m = 0.03e-3;
  // The residual variance is multiplied by this for a tracker whose noise
  // is correlated from frame to frame (LongRunVarianceFactor; 1 = white):
  // neighbouring frames then carry less than a frame's information each.
  double variance_factor = 1;
};

// InvalidArgument naming the field: ranges in (0, pi], spread in [0, 1],
// bucket size in (0, pi/4], min_buckets >= 1, fraction in (0, 1],
// min_samples >= 3, max_tip_stddev_m >= 0.
absl::Status CheckPivotCoverageOptions(const PivotCoverageOptions& options);

struct PivotCoverageReport {
  int samples = 0;
  double rotation_range_rad = 0;
  double axis_spread = 0;
  int buckets = 0;
  // Samples in the fullest bucket / samples.
  double largest_bucket_fraction = 0;
  // Predicted tip standard deviation, largest axis, m (infinite while the
  // system is singular).
  double tip_stddev_m = 0;
  // The geometry criteria met (samples, range, axes, buckets).
  bool usable = false;
  // And the tip's precision.
  bool enough = false;
};

class PivotCoverage {
 public:
  explicit PivotCoverage(const PivotCoverageOptions& options)
      : options_(options) {}

  // One valid pose X_world_probebody (orthonormal; not checked).
  void Add(const Eigen::Isometry3d& X_world_probebody);

  PivotCoverageReport Evaluate() const;

  // OK when usable; else FailedPrecondition saying which criterion fails
  // and by how much, e.g. "the pivot did not cover enough orientations:
  // rotation range 8.1 deg of the 15.0 deg needed; orientations in 4
  // buckets of 5 deg of the 20 needed. Keep the tip in the divot and tilt
  // the probe round a cone of 20-30 deg".
  absl::Status Check() const;

  const PivotCoverageOptions& options() const { return options_; }

 private:
  using Cell = std::array<int, 3>;
  struct Bucket {
    Eigen::Matrix3d R_world_probebody;  // the first sample in the cell
    int count = 0;
  };

  PivotCoverageOptions options_;
  int samples_ = 0;
  Eigen::Matrix3d R_first_ = Eigen::Matrix3d::Identity();
  std::map<Cell, Bucket> buckets_;
  // Normal equations of the least-squares pivot: N = sum A^T A,
  // g = sum A^T b, bb = sum b^T b with A = [R -I], b = -t.
  Eigen::Matrix<double, 6, 6> normal_ = Eigen::Matrix<double, 6, 6>::Zero();
  Eigen::Matrix<double, 6, 1> rhs_ = Eigen::Matrix<double, 6, 1>::Zero();
  double bb_ = 0;
};

// The poses the paper's difference formulation is given (eq. 18-21
// subtract consecutive samples): in recording order, each kept pose at
// least min_angle_rad from the last kept one. Consecutive tracker frames
// differ by a fraction of a degree, so their differences R_i - R_j are all
// noise (on the twin the tip comes out ~0.1 m off); the paper takes its
// samples "at intervals".
std::vector<Eigen::Isometry3d> ThinForDifferences(
    const std::vector<Eigen::Isometry3d>& X_world_probebody,
    double min_angle_rad);

// A CalibrateProbe session: the probe body's poses from the pose stream,
// with their coverage.
class PivotRecorder {
 public:
  // The solver's limit (libs/calibration kMaxPivotSamples).
  static constexpr size_t kDefaultMaxPoses = 10000;

  // At most `max_poses` (even, >= 2) are kept: when they are reached, every
  // other one is dropped and from then on only every other valid frame is
  // kept (the stride doubles), so a long session keeps its whole time span
  // at a lower rate. The coverage and the predicted precision still see
  // every valid frame.
  PivotRecorder(std::string probe_body, const PivotCoverageOptions& options,
                size_t max_poses = kDefaultMaxPoses)
      : probe_body_(std::move(probe_body)),
        coverage_(options),
        max_poses_(std::max<size_t>(2, max_poses & ~size_t{1})) {}

  // Samples of other bodies are ignored; a sample with the body not
  // tracked is counted. True once the coverage is enough (judged every
  // 12 valid poses).
  bool Add(const BodyPose& pose);
  bool enough() const { return enough_; }

  const std::vector<Eigen::Isometry3d>& poses() const { return poses_; }
  // Valid frames seen, and 1 in how many of them is kept in poses().
  int64_t valid_frames() const { return valid_frames_; }
  int64_t stride() const { return stride_; }
  int64_t invalid_frames() const { return invalid_frames_; }
  PivotCoverageReport Evaluate() const { return coverage_.Evaluate(); }
  // OK when usable (the tip's precision may fall short of the target; the
  // solve reports it). FailedPrecondition: `probe_body "probe" was not
  // tracked in any of the 4800 frames recorded` when never valid, else
  // PivotCoverage::Check's message with the valid and invalid frame counts.
  absl::Status Check() const;

 private:
  const std::string probe_body_;
  PivotCoverage coverage_;
  const size_t max_poses_;
  std::vector<Eigen::Isometry3d> poses_;
  int64_t valid_frames_ = 0;
  int64_t stride_ = 1;
  int64_t invalid_frames_ = 0;
  bool enough_ = false;
};

}  // namespace visforce::metrology

#endif  // VISFORCE_LIBS_METROLOGY_PIVOT_COVERAGE_H_
