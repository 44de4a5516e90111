#include "libs/metrology/pivot_coverage.h"

#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>
#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "libs/geometry/average.h"
#include "libs/geometry/rotation.h"

namespace visforce::metrology {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kDeg = kPi / 180;

}  // namespace

absl::Status CheckPivotCoverageOptions(const PivotCoverageOptions& o) {
  const auto bad = [](absl::string_view field, double value,
                      absl::string_view range) {
    return absl::InvalidArgumentError(
        absl::StrFormat("%s = %g: must be in %s", field, value, range));
  };
  if (!(o.min_rotation_range_rad > 0 && o.min_rotation_range_rad <= kPi)) {
    return bad("min_rotation_range_rad", o.min_rotation_range_rad, "(0, pi]");
  }
  if (!(o.min_axis_spread >= 0 && o.min_axis_spread <= 1)) {
    return bad("min_axis_spread", o.min_axis_spread, "[0, 1]");
  }
  if (!(o.bucket_size_rad > 0 && o.bucket_size_rad <= kPi / 4)) {
    return bad("bucket_size_rad", o.bucket_size_rad, "(0, pi/4]");
  }
  if (o.min_buckets < 1) return bad("min_buckets", o.min_buckets, "[1, inf)");
  if (!(o.max_bucket_fraction > 0 && o.max_bucket_fraction <= 1)) {
    return bad("max_bucket_fraction", o.max_bucket_fraction, "(0, 1]");
  }
  if (o.min_samples < 3) return bad("min_samples", o.min_samples, "[3, inf)");
  if (!(o.max_tip_stddev_m >= 0) || !std::isfinite(o.max_tip_stddev_m)) {
    return bad("max_tip_stddev_m", o.max_tip_stddev_m, "[0, inf)");
  }
  return absl::OkStatus();
}

void PivotCoverage::Add(const Eigen::Isometry3d& X_world_probebody) {
  const Eigen::Matrix3d R_world_probebody = X_world_probebody.linear();
  Eigen::Matrix<double, 3, 6> A;
  A << R_world_probebody, -Eigen::Matrix3d::Identity();
  const Eigen::Vector3d b = -X_world_probebody.translation();
  normal_ += A.transpose() * A;
  rhs_ += A.transpose() * b;
  bb_ += b.squaredNorm();
  if (samples_ == 0) R_first_ = R_world_probebody;
  ++samples_;
  const Eigen::Vector3d v =
      geometry::LogSO3(R_first_.transpose() * R_world_probebody);
  Cell cell;
  for (int i = 0; i < 3; ++i) {
    cell[i] = static_cast<int>(std::floor(v[i] / options_.bucket_size_rad));
  }
  auto [it, inserted] = buckets_.try_emplace(cell);
  if (inserted) it->second.R_world_probebody = R_world_probebody;
  ++it->second.count;
}

PivotCoverageReport PivotCoverage::Evaluate() const {
  PivotCoverageReport r;
  r.samples = samples_;
  r.buckets = static_cast<int>(buckets_.size());
  if (samples_ == 0) return r;
  std::vector<Eigen::Matrix3d> reps;
  geometry::QuaternionList quaternions;
  int largest = 0;
  for (const auto& [cell, bucket] : buckets_) {
    reps.push_back(bucket.R_world_probebody);
    quaternions.emplace_back(bucket.R_world_probebody);
    quaternions.back().normalize();
    largest = std::max(largest, bucket.count);
  }
  r.largest_bucket_fraction = static_cast<double>(largest) / samples_;
  for (size_t i = 0; i < reps.size(); ++i) {
    for (size_t j = i + 1; j < reps.size(); ++j) {
      r.rotation_range_rad =
          std::max(r.rotation_range_rad, geometry::AngleBetween(reps[i], reps[j]));
    }
  }
  // The rotations about the mean: one axis, or two and more?
  if (absl::StatusOr<Eigen::Quaterniond> mean =
          geometry::AverageRotations(quaternions);
      mean.ok()) {
    const Eigen::Matrix3d R_mean = mean->toRotationMatrix();
    Eigen::Matrix3d M = Eigen::Matrix3d::Zero();
    for (const Eigen::Matrix3d& R : reps) {
      const Eigen::Vector3d v = geometry::LogSO3(R_mean.transpose() * R);
      M += v * v.transpose();
    }
    const Eigen::Vector3d l =
        Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(M).eigenvalues();
    // Ascending: l(2) the largest.
    if (l(2) > 0) r.axis_spread = std::sqrt(std::max(0.0, l(1)) / l(2));
  }
  // The tip's predicted precision from the normal equations.
  r.tip_stddev_m = std::numeric_limits<double>::infinity();
  const Eigen::FullPivLU<Eigen::Matrix<double, 6, 6>> lu(normal_);
  if (samples_ > 2 && lu.isInvertible()) {
    const Eigen::Matrix<double, 6, 1> x = lu.solve(rhs_);
    const double sse = std::max(0.0, bb_ - x.dot(rhs_));
    const double variance = std::max(1.0, options_.variance_factor) * sse /
                            (3.0 * samples_ - 6);
    const Eigen::Matrix3d tip_block = lu.inverse().topLeftCorner<3, 3>();
    const double l_max =
        Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(tip_block)
            .eigenvalues()(2);
    r.tip_stddev_m = std::sqrt(variance * std::max(0.0, l_max));
  }
  r.usable = r.samples >= options_.min_samples &&
             r.rotation_range_rad >= options_.min_rotation_range_rad &&
             r.axis_spread >= options_.min_axis_spread &&
             r.buckets >= options_.min_buckets &&
             r.largest_bucket_fraction <= options_.max_bucket_fraction;
  r.enough = r.usable && (options_.max_tip_stddev_m == 0 ||
                          r.tip_stddev_m <= options_.max_tip_stddev_m);
  return r;
}

absl::Status PivotCoverage::Check() const {
  const PivotCoverageReport r = Evaluate();
  if (r.usable) return absl::OkStatus();
  const PivotCoverageOptions& o = options_;
  std::vector<std::string> short_of;
  if (r.samples < o.min_samples) {
    short_of.push_back(absl::StrFormat("%d valid probe poses of the %d needed",
                                       r.samples, o.min_samples));
  }
  if (r.rotation_range_rad < o.min_rotation_range_rad) {
    short_of.push_back(absl::StrFormat(
        "rotation range %.1f deg of the %.1f deg needed",
        r.rotation_range_rad / kDeg, o.min_rotation_range_rad / kDeg));
  }
  if (r.axis_spread < o.min_axis_spread) {
    short_of.push_back(absl::StrFormat(
        "rotation axis spread %.2f of the %.2f needed (the probe turned about "
        "one axis only)",
        r.axis_spread, o.min_axis_spread));
  }
  if (r.buckets < o.min_buckets) {
    short_of.push_back(absl::StrFormat(
        "orientations in %d buckets of %.0f deg of the %d needed", r.buckets,
        o.bucket_size_rad / kDeg, o.min_buckets));
  }
  if (r.largest_bucket_fraction > o.max_bucket_fraction) {
    short_of.push_back(absl::StrFormat(
        "%.0f%% of the poses in one bucket (at most %.0f%%)",
        100 * r.largest_bucket_fraction, 100 * o.max_bucket_fraction));
  }
  return absl::FailedPreconditionError(absl::StrCat(
      "the pivot did not cover enough orientations: ",
      absl::StrJoin(short_of, "; "),
      ". Keep the tip in the divot and tilt the probe round a cone of 20-30 "
      "deg"));
}

std::vector<Eigen::Isometry3d> ThinForDifferences(
    const std::vector<Eigen::Isometry3d>& X_world_probebody,
    double min_angle_rad) {
  std::vector<Eigen::Isometry3d> kept;
  for (const Eigen::Isometry3d& X : X_world_probebody) {
    if (kept.empty() ||
        geometry::AngleBetween(kept.back().linear(), X.linear()) >=
            min_angle_rad) {
      kept.push_back(X);
    }
  }
  return kept;
}

bool PivotRecorder::Add(const BodyPose& pose) {
  if (pose.body != probe_body_) return enough_;
  if (!pose.valid) {
    ++invalid_frames_;
    return enough_;
  }
  coverage_.Add(pose.X_world_body);
  if (valid_frames_++ % stride_ == 0) {
    poses_.push_back(pose.X_world_body);
    if (poses_.size() >= max_poses_) {
      for (size_t i = 1; 2 * i < poses_.size(); ++i) poses_[i] = poses_[2 * i];
      poses_.resize(poses_.size() / 2);
      stride_ *= 2;
    }
  }
  if (!enough_ && valid_frames_ % 12 == 0) {
    enough_ = coverage_.Evaluate().enough;
  }
  return enough_;
}

absl::Status PivotRecorder::Check() const {
  if (poses_.empty()) {
    return absl::FailedPreconditionError(absl::StrCat(
        "probe_body \"", probe_body_, "\" was not tracked in any of the ",
        invalid_frames_,
        " frames recorded; bring the probe's markers into the cameras' view"));
  }
  absl::Status s = coverage_.Check();
  if (s.ok()) return s;
  return absl::FailedPreconditionError(
      absl::StrCat(s.message(), " (", valid_frames_, " valid and ",
                   invalid_frames_, " untracked frames recorded)"));
}

}  // namespace visforce::metrology
