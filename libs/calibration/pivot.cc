#include "libs/calibration/pivot.h"

#include <Eigen/Cholesky>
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
  if (X.size() > static_cast<size_t>(kMaxPivotSamples)) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "samples: %d given, at most %d are accepted (kMaxPivotSamples)",
        X.size(), kMaxPivotSamples));
  }
  for (size_t i = 0; i < X.size(); ++i) {
    const std::string what =
        absl::StrFormat("samples[%d] (X_world_probebody)", i);
    if (absl::Status s =
            geometry::CheckRotation(X[i].linear(), what, o.rotation_tolerance);
        !s.ok()) {
      return s;
    }
    if (!X[i].translation().allFinite()) {
      return absl::InvalidArgumentError(
          absl::StrFormat("%s: translation has non-finite entries", what));
    }
    if (X[i].translation().norm() > kMaxPivotTranslationM) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "%s: translation (%g, %g, %g) m is beyond the %g m a tracker can "
          "see; check the units (metres)",
          what, X[i].translation().x(), X[i].translation().y(),
          X[i].translation().z(), kMaxPivotTranslationM));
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

// m_i = sqrt(e_i^T S^-1 e_i), S regularised by (1 nm)^2 for noise-free data.
std::vector<double> NoiseDistances(const std::vector<Eigen::Vector3d>& e,
                                   const std::vector<int>& kept,
                                   const Eigen::Matrix3d& S) {
  const Eigen::LDLT<Eigen::Matrix3d> ldlt(S +
                                          1e-18 * Eigen::Matrix3d::Identity());
  std::vector<double> m(e.size(), 0.0);
  for (int i : kept) {
    m[i] = std::sqrt(std::max(0.0, e[i].dot(ldlt.solve(e[i]))));
  }
  return m;
}

// The tip residual covariance of PivotOptions' trimming over `kept`: first
// over the samples within 20x the low median of |e|^2, then twice over
// those within 4 sigma of the previous estimate (so that a slip across a
// dominant depth axis, which passes a Euclidean screen, is left out too).
Eigen::Matrix3d ResidualCovariance(const std::vector<Eigen::Vector3d>& e,
                                   const std::vector<int>& kept) {
  std::vector<double> d2;
  d2.reserve(kept.size());
  for (int i : kept) d2.push_back(e[i].squaredNorm());
  std::vector<double> sorted = d2;
  const auto low_median = sorted.begin() + (sorted.size() - 1) / 2;
  std::nth_element(sorted.begin(), low_median, sorted.end());
  std::vector<bool> in(kept.size());
  for (size_t k = 0; k < kept.size(); ++k) in[k] = d2[k] <= 20.0 * *low_median;
  // 6 parameters over 3 n equations: n - 2 per axis (the screened share).
  const double n = static_cast<double>(kept.size());
  Eigen::Matrix3d S = Eigen::Matrix3d::Zero();
  for (int round = 0; round < 3; ++round) {
    S.setZero();
    int m = 0;
    for (size_t k = 0; k < kept.size(); ++k) {
      if (!in[k]) continue;
      S += e[kept[k]] * e[kept[k]].transpose();
      ++m;
    }
    S /= std::max(m * (1.0 - 2.0 / n), 1.0);
    if (round == 2) break;
    const std::vector<double> dist = NoiseDistances(e, kept, S);
    for (size_t k = 0; k < kept.size(); ++k) in[k] = dist[kept[k]] <= 4.0;
  }
  return S;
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

    // Errors in the data's own noise (see PivotOptions).
    const std::vector<double> m =
        NoiseDistances(e, kept, ResidualCovariance(e, kept));
    std::vector<double> kept_m;
    for (int i : kept) kept_m.push_back(m[i]);
    const double threshold = options.trim_median_factor * geometry::Median(kept_m);
    std::vector<int> next;
    for (int i : kept) {
      const double d = e[i].norm();
      if ((m[i] > threshold && d > options.trim_floor_m) ||
          (options.trim_threshold_m > 0 && d > options.trim_threshold_m)) {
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
          "above %.1f sigma of the tip noise estimated from the samples%s; "
          "at most %.0f%% may go, at least 3 must stay): the tip slipped "
          "repeatedly or the probe is loose; record the pivot again",
          total_dropped, n, threshold,
          options.trim_threshold_m > 0
              ? absl::StrFormat(" or above %.3f mm",
                                options.trim_threshold_m * 1e3)
              : "",
          options.max_trim_fraction * 100));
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

  // The noise of the samples used and what it means for the estimates.
  result.residual_covariance_world = ResidualCovariance(e, kept);
  result.residual_sigma_m =
      std::sqrt(result.residual_covariance_world.trace() / 3);
  Eigen::Matrix<double, 6, 6> N = Eigen::Matrix<double, 6, 6>::Zero();
  Eigen::Matrix<double, 6, 6> M = N;
  for (int i : kept) {
    Eigen::Matrix<double, 3, 6> A;
    A << X[i].linear(), -Eigen::Matrix3d::Identity();
    N += A.transpose() * A;
    M += A.transpose() * result.residual_covariance_world * A;
  }
  const Eigen::Matrix<double, 6, 6> N_inv =
      N.ldlt().solve(Eigen::Matrix<double, 6, 6>::Identity());
  const Eigen::Matrix<double, 6, 6> cov = N_inv * M * N_inv;
  result.tip_covariance_probebody = cov.topLeftCorner<3, 3>();
  result.pivot_covariance_world = cov.bottomRightCorner<3, 3>();
  if (absl::Status s = CheckPivotResult(result); !s.ok()) return s;
  return result;
}

}  // namespace

absl::Status CheckPivotResult(const PivotResult& r) {
  bool finite = r.p_probebody_tip.allFinite() && r.p_world_pivot.allFinite() &&
                std::isfinite(r.rms_3d_m) && std::isfinite(r.mean_distance_m) &&
                std::isfinite(r.max_distance_m) &&
                std::isfinite(r.rotation_range_rad) &&
                std::isfinite(r.condition_number) &&
                r.residual_covariance_world.allFinite() &&
                r.tip_covariance_probebody.allFinite() &&
                r.pivot_covariance_world.allFinite();
  for (double d : r.sample_error_m) finite = finite && std::isfinite(d);
  if (!finite) {
    return absl::FailedPreconditionError(
        "pivot calibration: the tip, pivot, errors or covariances of the "
        "solution are not finite; check the samples' units (metres)");
  }
  if (r.num_samples_used < 3) {
    return absl::FailedPreconditionError(absl::StrFormat(
        "pivot calibration: %d samples used, at least 3 are needed",
        r.num_samples_used));
  }
  return absl::OkStatus();
}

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
