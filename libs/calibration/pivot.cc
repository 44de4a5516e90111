#include "libs/calibration/pivot.h"

#include <Eigen/Eigenvalues>
#include <Eigen/QR>
#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

#include "absl/status/status.h"
#include "absl/strings/str_format.h"
#include "libs/geometry/rotation.h"
#include "libs/geometry/statistics.h"

namespace visforce::calibration {
namespace {

using geometry::Median;

constexpr double kRadToDeg = 180.0 / M_PI;

using TransformVector = std::vector<Eigen::Isometry3d>;

struct Conditioning {
  double range_rad = 0;
  double condition = 0;
  Eigen::Vector3d weakest_probebody = Eigen::Vector3d::Zero();
};

// Rotation range and condition of the samples in `idx` (see PivotOptions).
Conditioning Measure(const TransformVector& X, const std::vector<int>& idx) {
  Conditioning out;
  std::vector<Eigen::Quaterniond> q;
  q.reserve(idx.size());
  Eigen::Matrix3d R_mean = Eigen::Matrix3d::Zero();
  for (int i : idx) {
    q.emplace_back(Eigen::Quaterniond(X[i].linear()).normalized());
    R_mean += X[i].linear();
  }
  R_mean /= static_cast<double>(idx.size());
  double min_abs_dot = 1;
  for (size_t a = 0; a < q.size(); ++a) {
    for (size_t b = a + 1; b < q.size(); ++b) {
      min_abs_dot = std::min(min_abs_dot, std::abs(q[a].dot(q[b])));
    }
  }
  // Angle between unit quaternions: 2 acos|q_a . q_b|.
  out.range_rad = 2 * std::acos(std::min(1.0, min_abs_dot));

  Eigen::Matrix3d M = Eigen::Matrix3d::Zero();
  for (int i : idx) {
    const Eigen::Matrix3d D = X[i].linear() - R_mean;
    M += D.transpose() * D;
  }
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(M);
  const double lo = eig.eigenvalues()(0), hi = eig.eigenvalues()(2);
  out.condition = lo > 0 && hi > 0 ? std::sqrt(hi / lo)
                                   : std::numeric_limits<double>::infinity();
  out.weakest_probebody = eig.eigenvectors().col(0);
  return out;
}

absl::Status Validate(const TransformVector& X, const PivotOptions& o) {
  if (X.size() < 3) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "pivot calibration needs at least 3 probe poses (tilted about the tip "
        "in two directions), got %d",
        X.size()));
  }
  for (size_t i = 0; i < X.size(); ++i) {
    const std::string what = absl::StrFormat("sample %d X_world_probebody", i);
    if (absl::Status s =
            geometry::CheckRotation(X[i].linear(), what, o.rotation_tolerance);
        !s.ok()) {
      return s;
    }
    if (!X[i].translation().allFinite()) {
      return absl::InvalidArgumentError(
          absl::StrFormat("%s: translation has non-finite entries", what));
    }
  }
  auto bad = [](double v) { return !std::isfinite(v) || v < 0; };
  if (bad(o.min_rotation_range_rad) || bad(o.rotation_tolerance) ||
      bad(o.trim_threshold_m) || bad(o.trim_floor_m)) {
    return absl::InvalidArgumentError(
        "min_rotation_range_rad, rotation_tolerance, trim_threshold_m and "
        "trim_floor_m must be finite and >= 0");
  }
  if (!(o.max_condition_number >= 1)) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "max_condition_number = %g: must be >= 1", o.max_condition_number));
  }
  if (!(o.trim_median_factor > 1) || !std::isfinite(o.trim_median_factor)) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "trim_median_factor = %g: must be > 1", o.trim_median_factor));
  }
  if (o.max_trim_iterations < 0) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "max_trim_iterations = %d: must be >= 0", o.max_trim_iterations));
  }
  if (!(o.max_trim_fraction >= 0 && o.max_trim_fraction < 1)) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "max_trim_fraction = %g: must be in [0, 1)", o.max_trim_fraction));
  }
  return absl::OkStatus();
}

absl::Status CheckConditioning(const Conditioning& c, int n,
                               const PivotOptions& o) {
  if (c.range_rad < o.min_rotation_range_rad) {
    return absl::FailedPreconditionError(absl::StrFormat(
        "pivot calibration: rotation range %.2f deg (largest angle between "
        "two of the %d probe orientations) is below the %.2f deg minimum "
        "(min_rotation_range_rad); condition number %.3g. Tilt the probe "
        "further about its tip, in two directions",
        c.range_rad * kRadToDeg, n, o.min_rotation_range_rad * kRadToDeg,
        c.condition));
  }
  if (!(c.condition <= o.max_condition_number)) {
    return absl::FailedPreconditionError(absl::StrFormat(
        "pivot calibration: the probe orientations are ill-conditioned: "
        "condition number %.3g > %.3g (max_condition_number) at a rotation "
        "range of %.2f deg; the probe turned about (nearly) one axis, the tip "
        "is undetermined along (%.2f, %.2f, %.2f) in probe_body. Tilt it in a "
        "second direction",
        c.condition, o.max_condition_number, c.range_rad * kRadToDeg,
        c.weakest_probebody.x(), c.weakest_probebody.y(),
        c.weakest_probebody.z()));
  }
  return absl::OkStatus();
}

struct Solution {
  Eigen::Vector3d p_tip;
  Eigen::Vector3d p_pivot;
};

Solution SolveDifference(const TransformVector& X, const std::vector<int>& idx,
                         PivotPairing pairing) {
  // Normal equations of eq. 21-23: sum D_R^T D_R p = sum D_R^T D_T.
  Eigen::Matrix3d N = Eigen::Matrix3d::Zero();
  Eigen::Vector3d b = Eigen::Vector3d::Zero();
  auto add = [&](int i, int j) {
    const Eigen::Matrix3d D_R = X[i].linear() - X[j].linear();  // eq. 19
    const Eigen::Vector3d D_T = X[j].translation() - X[i].translation();
    N += D_R.transpose() * D_R;
    b += D_R.transpose() * D_T;
  };
  const size_t n = idx.size();
  for (size_t a = 0; a + 1 < n; ++a) {
    if (pairing == PivotPairing::kConsecutive) {
      add(idx[a], idx[a + 1]);
    } else {
      for (size_t c = a + 1; c < n; ++c) add(idx[a], idx[c]);
    }
  }
  Solution s;
  s.p_tip = N.colPivHouseholderQr().solve(b);
  s.p_pivot.setZero();
  for (int i : idx) s.p_pivot += X[i].linear() * s.p_tip + X[i].translation();
  s.p_pivot /= static_cast<double>(n);
  return s;
}

Solution SolveLeastSquares(const TransformVector& X,
                           const std::vector<int>& idx) {
  // [R_i  -I] [p_tip; p_pivot] = -t_i, all samples stacked.
  const int n = static_cast<int>(idx.size());
  Eigen::MatrixXd A(3 * n, 6);
  Eigen::VectorXd rhs(3 * n);
  for (int k = 0; k < n; ++k) {
    A.block<3, 3>(3 * k, 0) = X[idx[k]].linear();
    A.block<3, 3>(3 * k, 3) = -Eigen::Matrix3d::Identity();
    rhs.segment<3>(3 * k) = -X[idx[k]].translation();
  }
  const Eigen::Matrix<double, 6, 1> x = A.colPivHouseholderQr().solve(rhs);
  return {x.head<3>(), x.tail<3>()};
}

absl::StatusOr<PivotResult> Solve(const TransformVector& X,
                                  const PivotOptions& options,
                                  PivotMethod method) {
  if (absl::Status s = Validate(X, options); !s.ok()) return s;
  const int n = static_cast<int>(X.size());
  std::vector<int> kept(n);
  for (int i = 0; i < n; ++i) kept[i] = i;
  std::vector<bool> dropped(n, false);

  PivotResult result;
  result.method = method;
  std::vector<Eigen::Vector3d> e(n);
  Conditioning cond;
  for (int iter = 0;; ++iter) {
    cond = Measure(X, kept);
    if (absl::Status s =
            CheckConditioning(cond, static_cast<int>(kept.size()), options);
        !s.ok()) {
      if (iter == 0) return s;
      return absl::FailedPreconditionError(
          absl::StrFormat("after trimming %d sample(s): %s",
                          n - static_cast<int>(kept.size()), s.message()));
    }
    const Solution sol = method == PivotMethod::kDifference
                             ? SolveDifference(X, kept, options.pairing)
                             : SolveLeastSquares(X, kept);
    if (!sol.p_tip.allFinite() || !sol.p_pivot.allFinite()) {
      return absl::FailedPreconditionError(
          "pivot calibration: the solution is not finite (degenerate poses)");
    }
    result.p_probebody_tip = sol.p_tip;
    result.p_world_pivot = sol.p_pivot;
    for (int i = 0; i < n; ++i) {
      e[i] = X[i].linear() * sol.p_tip + X[i].translation() - sol.p_pivot;
    }
    if (!options.trim_outliers || iter >= options.max_trim_iterations) break;

    std::vector<double> d;
    for (int i : kept) d.push_back(e[i].norm());
    double threshold =
        std::max(options.trim_median_factor * Median(d), options.trim_floor_m);
    if (options.trim_threshold_m > 0) {
      threshold = std::min(threshold, options.trim_threshold_m);
    }
    std::vector<int> next;
    for (int i : kept) {
      if (e[i].norm() > threshold) {
        dropped[i] = true;
      } else {
        next.push_back(i);
      }
    }
    if (next.size() == kept.size()) break;
    const int total_dropped = n - static_cast<int>(next.size());
    if (total_dropped > options.max_trim_fraction * n || next.size() < 3) {
      return absl::FailedPreconditionError(absl::StrFormat(
          "pivot calibration: trimming would drop %d of %d samples (errors "
          "above %.3f mm; at most %.0f%% may go): the tip slipped repeatedly "
          "or the probe is loose; record the pivot again",
          total_dropped, n, threshold * 1e3, options.max_trim_fraction * 100));
    }
    kept = std::move(next);
    result.trim_iterations = iter + 1;
  }

  result.sample_error_m.resize(n);
  for (int i = 0; i < n; ++i) {
    result.sample_error_m[i] = e[i].norm();
    if (dropped[i]) result.dropped_indices.push_back(i);
  }
  result.num_samples_used = static_cast<int>(kept.size());
  Eigen::Vector3d sum_sq = Eigen::Vector3d::Zero();
  double sum_d = 0;
  for (int i : kept) {
    sum_sq += e[i].cwiseAbs2();
    sum_d += e[i].norm();
    result.max_distance_m = std::max(result.max_distance_m, e[i].norm());
  }
  const double m = static_cast<double>(kept.size());
  result.rms_3d_m = std::sqrt(sum_sq.sum() / m);
  result.mean_distance_m = sum_d / m;
  result.rms_x_m = std::sqrt(sum_sq.x() / m);
  result.rms_y_m = std::sqrt(sum_sq.y() / m);
  result.rms_z_m = std::sqrt(sum_sq.z() / m);
  result.rotation_range_rad = cond.range_rad;
  result.condition_number = cond.condition;
  return result;
}

}  // namespace

std::string_view PivotMethodName(PivotMethod method) {
  switch (method) {
    case PivotMethod::kDifference:
      return "difference";
    case PivotMethod::kLeastSquares:
      return "least_squares";
  }
  return "unknown";
}

absl::StatusOr<PivotResult> SolvePivot(
    const std::vector<Eigen::Isometry3d>& X_world_probebody,
    const PivotOptions& options) {
  return Solve(X_world_probebody, options, options.method);
}

absl::StatusOr<PivotResult> SolvePivotDifference(
    const std::vector<Eigen::Isometry3d>& X_world_probebody,
    const PivotOptions& options) {
  return Solve(X_world_probebody, options, PivotMethod::kDifference);
}

absl::StatusOr<PivotResult> SolvePivotLeastSquares(
    const std::vector<Eigen::Isometry3d>& X_world_probebody,
    const PivotOptions& options) {
  return Solve(X_world_probebody, options, PivotMethod::kLeastSquares);
}

}  // namespace visforce::calibration
