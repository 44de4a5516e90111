#include "libs/tracking/pose_window.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "libs/geometry/average.h"
#include "libs/geometry/rotation.h"

namespace visforce::tracking {

bool SampleValid(bool tracking_valid, double mean_marker_error_m,
                 double max_mean_marker_error_m) {
  const double limit = max_mean_marker_error_m > 0
                           ? max_mean_marker_error_m
                           : kDefaultMaxMeanMarkerError_m;
  return tracking_valid && mean_marker_error_m <= limit;
}

void PoseWindow::Add(const PoseSample& sample) {
  samples_.push_back(sample);
  while (!samples_.empty() &&
         samples_.front().receive_time_s < sample.receive_time_s - capacity_s_) {
    samples_.pop_front();
  }
}

const PoseSample* PoseWindow::Latest() const {
  return samples_.empty() ? nullptr : &samples_.back();
}

void PoseWindow::ForEach(
    absl::FunctionRef<void(const PoseSample&)> f) const {
  for (const PoseSample& s : samples_) f(s);
}

absl::StatusOr<AveragedPose> PoseWindow::Average(
    const std::string& body, double now_s,
    const AverageCriteria& criteria) const {
  geometry::TransformList poses;
  AveragedPose out;
  double error_sum = 0;
  for (const PoseSample& s : samples_) {
    if (s.receive_time_s <= now_s - criteria.window_s || s.receive_time_s > now_s) {
      continue;
    }
    out.last = &s;
    if (!s.valid) {
      ++out.invalid_frames;
      continue;
    }
    poses.push_back(s.X_world_body);
    error_sum += s.mean_marker_error_m;
  }
  out.samples = static_cast<uint32_t>(poses.size());
  if (out.samples < std::max<uint32_t>(criteria.min_samples, 1)) {
    return absl::FailedPreconditionError(absl::StrFormat(
        "body %s: %d valid frames in the last %.3g s (%d invalid), need %d; "
        "is it in view of the cameras?",
        body, out.samples, criteria.window_s, out.invalid_frames,
        criteria.min_samples));
  }
  auto mean = geometry::AverageTransforms(poses);
  if (!mean.ok()) return mean.status();
  out.X_world_body = *mean;
  Eigen::Vector3d sq = Eigen::Vector3d::Zero();
  double angle_sq = 0;
  for (const auto& X : poses) {
    const Eigen::Vector3d d = X.translation() - mean->translation();
    sq += d.cwiseProduct(d);
    const double a = geometry::AngleBetween(X.linear(), mean->linear());
    angle_sq += a * a;
  }
  const double n = static_cast<double>(poses.size());
  out.position_stddev_m = (sq / n).cwiseSqrt();
  out.rotation_stddev_rad = std::sqrt(angle_sq / n);
  out.mean_marker_error_m = error_sum / n;
  if (out.position_stddev_m.maxCoeff() > criteria.max_position_stddev_m) {
    return absl::FailedPreconditionError(absl::StrFormat(
        "body %s: position not stable, stddev (%.3f, %.3f, %.3f) mm over %.3g "
        "s exceeds %.3f mm; keep it still",
        body, 1e3 * out.position_stddev_m.x(), 1e3 * out.position_stddev_m.y(),
        1e3 * out.position_stddev_m.z(), criteria.window_s,
        1e3 * criteria.max_position_stddev_m));
  }
  if (out.rotation_stddev_rad > criteria.max_rotation_stddev_rad) {
    return absl::FailedPreconditionError(absl::StrFormat(
        "body %s: rotation not stable, stddev %.4f deg exceeds %.4f deg; keep "
        "it still",
        body, out.rotation_stddev_rad * 180 / M_PI,
        criteria.max_rotation_stddev_rad * 180 / M_PI));
  }
  return out;
}

absl::Status CheckMarkerLayout(const std::vector<Eigen::Vector3d>& markers,
                               double min_distance_difference_m) {
  if (markers.size() < 3) {
    return absl::FailedPreconditionError(absl::StrCat(
        "markers: ", markers.size(), " given, a rigid body needs at least 3"));
  }
  for (size_t i = 0; i < markers.size(); ++i) {
    if (!markers[i].allFinite()) {
      return absl::InvalidArgumentError(
          absl::StrCat("markers[", i, "]: NaN or infinite"));
    }
  }
  // Not collinear: some marker off the line through the first two.
  const Eigen::Vector3d axis = markers[1] - markers[0];
  double off_line = 0;
  for (const auto& m : markers) {
    off_line = std::max(off_line, axis.normalized().cross(m - markers[0]).norm());
  }
  if (axis.norm() < 1e-4 || off_line < 1e-3) {
    return absl::FailedPreconditionError(
        "markers: collinear (or coincident); the orientation about their line "
        "would be undefined");
  }
  struct Pair {
    size_t a, b;
    double d;
  };
  std::vector<Pair> pairs;
  for (size_t i = 0; i < markers.size(); ++i) {
    for (size_t j = i + 1; j < markers.size(); ++j) {
      pairs.push_back({i, j, (markers[i] - markers[j]).norm()});
    }
  }
  std::sort(pairs.begin(), pairs.end(),
            [](const Pair& x, const Pair& y) { return x.d < y.d; });
  for (size_t k = 1; k < pairs.size(); ++k) {
    const Pair& p = pairs[k - 1];
    const Pair& q = pairs[k];
    if (q.d - p.d < min_distance_difference_m) {
      return absl::FailedPreconditionError(absl::StrFormat(
          "markers: distances %d-%d (%.1f mm) and %d-%d (%.1f mm) differ by "
          "less than %.1f mm; the tracker could confuse the markers",
          p.a, p.b, 1e3 * p.d, q.a, q.b, 1e3 * q.d,
          1e3 * min_distance_difference_m));
    }
  }
  return absl::OkStatus();
}

}  // namespace visforce::tracking
