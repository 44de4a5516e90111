#include "libs/registration/registration.h"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/SVD>
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <limits>
#include <numeric>
#include <random>
#include <utility>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "ceres/ceres.h"
#include "libs/geometry/rotation.h"
#include "libs/geometry/transform.h"

namespace visforce::registration {
namespace {

using Eigen::Isometry3d;
using Eigen::Matrix3d;
using Eigen::Vector3d;

constexpr double kPi = 3.14159265358979323846;

// Holes closer together than this (RMS extent of a set) count as one point.
constexpr double kMinExtentM = 1e-6;
// kRobust refits exactly for every left-out hole up to this many holes in the
// fit, and linearises beyond (see Robust::Scores).
constexpr size_t kExactLeaveOneOut = 64;
// kRobust pairs up at most this many outliers to look for swapped
// correspondences (the search compares every pair of them).
constexpr size_t kMaxSwapSearch = 200;
// Minimal subsets of kRobust must be well-shaped triangles: a nearly
// collinear triple (e.g. three holes of one row) fixes no rotation.
constexpr double kMinimalSubsetSpreadRatio = 0.05;
// Below this ratio of singular values of N (eq. 29) the paper's axis is
// undetermined outright (e.g. exactly coplanar holes, axis in their plane).
constexpr double kPaperAxisUndeterminedRatio = 1e-9;

std::string Mm(double m) { return absl::StrFormat("%.3f mm", m * 1e3); }
std::string VecMm(const Vector3d& v) {
  return absl::StrFormat("(%.3f, %.3f, %.3f) mm", v.x() * 1e3, v.y() * 1e3,
                         v.z() * 1e3);
}

absl::Status CheckPoints(const PointList& wp, const PointList& mount) {
  if (wp.size() != mount.size()) {
    return absl::InvalidArgumentError(absl::StrCat(
        "the workpiece has ", wp.size(), " holes but the mount has ",
        mount.size(), ": the sets must correspond index by index"));
  }
  if (wp.size() < 3) {
    return absl::InvalidArgumentError(absl::StrCat(
        "registration needs at least 3 corresponding holes, got ", wp.size()));
  }
  if (wp.size() > static_cast<size_t>(kMaxRegistrationPoints)) {
    return absl::InvalidArgumentError(
        absl::StrFormat("%d corresponding holes given, at most %d are accepted "
                        "(kMaxRegistrationPoints)",
                        wp.size(), kMaxRegistrationPoints));
  }
  for (size_t i = 0; i < wp.size(); ++i) {
    for (const auto& [p, set] :
         {std::pair{&wp[i], "workpiece"}, std::pair{&mount[i], "mount"}}) {
      if (p->allFinite() && p->norm() > kMaxRegistrationCoordinateM) {
        return absl::InvalidArgumentError(absl::StrFormat(
            "%s hole %d (%g, %g, %g) m is beyond the %g m a tracker can see; "
            "check the units (metres)",
            set, i, p->x(), p->y(), p->z(), kMaxRegistrationCoordinateM));
      }
    }
    if (!wp[i].allFinite()) {
      return absl::InvalidArgumentError(
          absl::StrFormat("workpiece hole %d is not finite (%g, %g, %g)", i,
                          wp[i].x(), wp[i].y(), wp[i].z()));
    }
    if (!mount[i].allFinite()) {
      return absl::InvalidArgumentError(
          absl::StrFormat("mount hole %d is not finite (%g, %g, %g)", i,
                          mount[i].x(), mount[i].y(), mount[i].z()));
    }
  }
  return absl::OkStatus();
}

std::vector<int> AllIndices(size_t n) {
  std::vector<int> idx(n);
  std::iota(idx.begin(), idx.end(), 0);
  return idx;
}

Vector3d Centroid(const PointList& p) {
  Vector3d c = Vector3d::Zero();
  for (const Vector3d& x : p) c += x;
  return c / static_cast<double>(p.size());
}

// RMS extent along the best-fit line and RMS spread off it, relative.
struct Spread {
  double extent_m = 0;
  double ratio = 0;
};
Spread SpreadOf(const PointList& p, const std::vector<int>& idx) {
  Vector3d c = Vector3d::Zero();
  for (int i : idx) c += p[i];
  c /= static_cast<double>(idx.size());
  Matrix3d S = Matrix3d::Zero();
  for (int i : idx) S += (p[i] - c) * (p[i] - c).transpose();
  S /= static_cast<double>(idx.size());
  const Vector3d lambda =
      Eigen::SelfAdjointEigenSolver<Matrix3d>(S, Eigen::EigenvaluesOnly)
          .eigenvalues()
          .cwiseMax(0.0);  // ascending
  Spread s;
  s.extent_m = std::sqrt(lambda(2));
  s.ratio = lambda(2) > 0 ? std::sqrt((lambda(0) + lambda(1)) / lambda(2)) : 0;
  return s;
}

absl::Status CheckSpread(const PointList& p, const std::vector<int>& idx,
                         std::string_view name, double min_ratio) {
  const Spread s = SpreadOf(p, idx);
  if (s.extent_m < kMinExtentM) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "all %s holes coincide (RMS extent %.3g m): no rotation can be fixed",
        name, s.extent_m));
  }
  if (s.ratio < min_ratio) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "the %s holes are collinear: their RMS spread off the best-fit line is "
        "%.3g of their extent (min_spread_ratio %.3g), so the rotation about "
        "that line is undetermined; include a hole off the line",
        name, s.ratio, min_ratio));
  }
  return absl::OkStatus();
}

absl::Status CheckOptions(const RegistrationOptions& o) {
  auto bad = [](std::string_view field, double value, std::string_view need) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "RegistrationOptions.%s = %g: must be %s", field, value, need));
  };
  if (!(o.min_spread_ratio >= 0 && o.min_spread_ratio < 1)) {
    return bad("min_spread_ratio", o.min_spread_ratio, "in [0, 1)");
  }
  if (!(o.paper_min_lever_ratio >= 0 && o.paper_min_lever_ratio < 1)) {
    return bad("paper_min_lever_ratio", o.paper_min_lever_ratio, "in [0, 1)");
  }
  if (!(o.paper_axis_warning_ratio >= 0)) {
    return bad("paper_axis_warning_ratio", o.paper_axis_warning_ratio, ">= 0");
  }
  if (o.max_iterations < 1) {
    return bad("max_iterations", o.max_iterations, ">= 1");
  }
  if (!(o.outlier_threshold_factor > 0)) {
    return bad("outlier_threshold_factor", o.outlier_threshold_factor, "> 0");
  }
  if (!(o.min_outlier_threshold_m >= 0)) {
    return bad("min_outlier_threshold_m", o.min_outlier_threshold_m, ">= 0");
  }
  if (!(o.outlier_mahalanobis_threshold > 0)) {
    return bad("outlier_mahalanobis_threshold", o.outlier_mahalanobis_threshold,
               "> 0");
  }
  if (o.max_subsets < 1) return bad("max_subsets", o.max_subsets, ">= 1");
  return absl::OkStatus();
}

absl::Status CheckCovariances(const CovarianceList& cov, size_t n,
                              std::string_view name) {
  if (cov.empty()) return absl::OkStatus();
  if (cov.size() != n) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "%s_covariances has %d entries for %d holes (give one per hole, or "
        "none for an exact set)",
        name, cov.size(), n));
  }
  for (size_t i = 0; i < n; ++i) {
    const Matrix3d& S = cov[i];
    if (!S.allFinite()) {
      return absl::InvalidArgumentError(
          absl::StrFormat("%s covariance %d is not finite", name, i));
    }
    const double scale = S.cwiseAbs().maxCoeff();
    if ((S - S.transpose()).cwiseAbs().maxCoeff() > 1e-9 * scale) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "%s covariance %d is not symmetric (|S - S^T|max = %.3g m^2)", name,
          i, (S - S.transpose()).cwiseAbs().maxCoeff()));
    }
    const Vector3d lambda =
        Eigen::SelfAdjointEigenSolver<Matrix3d>(0.5 * (S + S.transpose()),
                                                Eigen::EigenvaluesOnly)
            .eigenvalues();
    if (!(lambda(0) > 1e-12 * lambda(2))) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "%s covariance %d is not positive definite (eigenvalues %.3g, %.3g, "
          "%.3g m^2); an exact set is given as an empty list",
          name, i, lambda(0), lambda(1), lambda(2)));
    }
  }
  return absl::OkStatus();
}

struct Rigid {
  Matrix3d R = Matrix3d::Identity();
  Vector3d t = Vector3d::Zero();
};

// Weighted Arun/Umeyama without scale: minimises Σ w_i |R a_i + t − b_i|²;
// the det correction keeps R a rotation when the best orthogonal fit would be
// a reflection (coplanar or noisy sets). Weights >= 0, not all zero.
Rigid FitSvd(const PointList& a, const PointList& b,
             const std::vector<double>& w) {
  double W = 0;
  Vector3d ca = Vector3d::Zero(), cb = Vector3d::Zero();
  for (size_t i = 0; i < a.size(); ++i) {
    W += w[i];
    ca += w[i] * a[i];
    cb += w[i] * b[i];
  }
  ca /= W;
  cb /= W;
  Matrix3d H = Matrix3d::Zero();
  for (size_t i = 0; i < a.size(); ++i) {
    H += w[i] * (a[i] - ca) * (b[i] - cb).transpose();
  }
  Eigen::JacobiSVD<Matrix3d> svd(H, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Matrix3d D = Matrix3d::Identity();
  D(2, 2) = (svd.matrixV() * svd.matrixU().transpose()).determinant() < 0 ? -1.0
                                                                          : 1.0;
  Rigid fit;
  fit.R = svd.matrixV() * D * svd.matrixU().transpose();
  fit.t = cb - fit.R * ca;
  return fit;
}

absl::Status Interrupted(const RegistrationOptions& options) {
  return options.check_interrupt ? options.check_interrupt() : absl::OkStatus();
}

std::vector<double> MaskWeights(size_t n, const std::vector<int>& idx) {
  std::vector<double> w(n, 0.0);
  for (int i : idx) w[i] = 1.0;
  return w;
}

// r = L⁻¹ e with C = L Lᵀ (3x3 Cholesky, written out so it runs on Jets).
template <typename T>
void Whiten(const Eigen::Matrix<T, 3, 3>& C, const Eigen::Matrix<T, 3, 1>& e,
            T* r) {
  using std::sqrt;
  const T l00 = sqrt(C(0, 0));
  const T l10 = C(1, 0) / l00;
  const T l20 = C(2, 0) / l00;
  const T l11 = sqrt(C(1, 1) - l10 * l10);
  const T l21 = (C(2, 1) - l20 * l10) / l11;
  const T l22 = sqrt(C(2, 2) - l20 * l20 - l21 * l21);
  r[0] = e(0) / l00;
  r[1] = (e(1) - l10 * r[0]) / l11;
  r[2] = (e(2) - l20 * r[0] - l21 * r[1]) / l22;
}

// Covariances of hole i of each set (zero for an exact set).
struct CovarianceModel {
  const CovarianceList* workpiece = nullptr;
  const CovarianceList* mount = nullptr;
  bool enabled() const { return !workpiece->empty() || !mount->empty(); }
  Matrix3d Wp(int i) const {
    return workpiece->empty() ? Matrix3d::Zero() : (*workpiece)[i];
  }
  Matrix3d Mount(int i) const {
    return mount->empty() ? Matrix3d::Zero() : (*mount)[i];
  }
  // Mahalanobis distance of e = R a_i + t − b_j: cov(e) = R Σa_i Rᵀ + Σb_j.
  double Distance(const Matrix3d& R, const Vector3d& e, int i, int j) const {
    const Matrix3d C = R * Wp(i) * R.transpose() + Mount(j);
    double r[3];
    Whiten<double>(C, e, r);
    return Vector3d(r[0], r[1], r[2]).norm();
  }
};

// Residual of kWeighted: whitened e_i under cov(e_i) = R Σa Rᵀ + Σb, so the
// cost is Σ Mahalanobis². (The log-det term of the exact likelihood, which
// depends on R only through the covariance shape, is left out as usual.)
struct WeightedResidual {
  WeightedResidual(const Vector3d& a, const Vector3d& b, const Matrix3d& Sa,
                   const Matrix3d& Sb)
      : a(a), b(b), Sa(Sa), Sb(Sb) {}
  template <typename T>
  bool operator()(const T* const q_xyzw, const T* const t, T* r) const {
    const Eigen::Map<const Eigen::Quaternion<T>> q(q_xyzw);
    const Eigen::Matrix<T, 3, 3> R = q.toRotationMatrix();
    const Eigen::Matrix<T, 3, 1> e =
        R * a.cast<T>() + Eigen::Map<const Eigen::Matrix<T, 3, 1>>(t) -
        b.cast<T>();
    const Eigen::Matrix<T, 3, 3> C =
        R * Sa.cast<T>() * R.transpose() + Sb.cast<T>();
    Whiten<T>(C, e, r);
    return true;
  }
  Vector3d a, b;
  Matrix3d Sa, Sb;
};

struct WeightedFit {
  Rigid fit;
  WeightedDetails details;
};

absl::StatusOr<WeightedFit> FitWeighted(const PointList& a, const PointList& b,
                                        const CovarianceModel& cov,
                                        const std::vector<int>& idx,
                                        const Rigid& start,
                                        int max_iterations) {
  Eigen::Quaterniond q0(start.R);
  q0.normalize();
  double q[4] = {q0.x(), q0.y(), q0.z(), q0.w()};
  double t[3] = {start.t.x(), start.t.y(), start.t.z()};
  ceres::Problem problem;
  for (int i : idx) {
    problem.AddResidualBlock(
        new ceres::AutoDiffCostFunction<WeightedResidual, 3, 4, 3>(
            new WeightedResidual(a[i], b[i], cov.Wp(i), cov.Mount(i))),
        nullptr, q, t);
  }
  problem.SetManifold(q, new ceres::EigenQuaternionManifold);
  ceres::Solver::Options opts;
  opts.linear_solver_type = ceres::DENSE_QR;
  opts.max_num_iterations = max_iterations;
  // Residuals are whitened (O(1)), t is O(1 m): these stop well below
  // micrometres without chasing rounding noise.
  opts.function_tolerance = 1e-12;
  opts.gradient_tolerance = 1e-12;
  opts.parameter_tolerance = 1e-12;
  opts.logging_type = ceres::SILENT;
  opts.minimizer_progress_to_stdout = false;
  opts.num_threads = 1;
  ceres::Solver::Summary summary;
  ceres::Solve(opts, &problem, &summary);
  WeightedFit out;
  // At the optimum the model can predict no decrease (rounding) and Ceres
  // counts invalid steps until it gives up with FAILURE; the parameters are
  // then the last accepted, best point.
  const bool stalled_at_optimum =
      summary.termination_type == ceres::FAILURE &&
      std::isfinite(summary.final_cost) &&
      summary.final_cost <= summary.initial_cost &&
      summary.message.find("invalid steps") != std::string::npos;
  if (!summary.IsSolutionUsable() && !stalled_at_optimum) {
    return absl::FailedPreconditionError(
        absl::StrCat("kWeighted: the solver failed: ", summary.message));
  }
  out.fit.R = Eigen::Quaterniond(q[3], q[0], q[1], q[2])
                  .normalized()
                  .toRotationMatrix();
  out.fit.t = Vector3d(t[0], t[1], t[2]);
  if (!out.fit.R.allFinite() || !out.fit.t.allFinite()) {
    return absl::FailedPreconditionError(
        "kWeighted: the solver returned a non-finite pose");
  }
  out.details.initial_chi2 = 2.0 * summary.initial_cost;
  out.details.final_chi2 = 2.0 * summary.final_cost;
  out.details.iterations = static_cast<int>(summary.iterations.size());
  out.details.mahalanobis.assign(a.size(), 0.0);
  for (size_t i = 0; i < a.size(); ++i) {
    const Vector3d e = out.fit.R * a[i] + out.fit.t - b[i];
    out.details.mahalanobis[i] = cov.Distance(out.fit.R, e, i, i);
  }
  return out;
}

MatchingErrors ComputeErrors(const Matrix3d& R, const Vector3d& t,
                             const PointList& wp, const PointList& mount,
                             const std::vector<bool>& outlier) {
  MatchingErrors m;
  const size_t n = wp.size();
  m.error_m.resize(n);
  m.paper_error_m.resize(n);
  double sum2 = 0, inlier_sum2 = 0;
  int inliers = 0;
  for (size_t i = 0; i < n; ++i) {
    const Vector3d e = R * wp[i] + t - mount[i];
    m.error_m[i] = e;
    m.paper_error_m[i] = -R.transpose() * e;  // eq. 45, see the header
    sum2 += e.squaredNorm();
    m.max_error_m = std::max(m.max_error_m, e.norm());
    m.max_abs_axis_error_m = m.max_abs_axis_error_m.cwiseMax(e.cwiseAbs());
    m.max_abs_axis_paper_error_m =
        m.max_abs_axis_paper_error_m.cwiseMax(m.paper_error_m[i].cwiseAbs());
    if (!outlier[i]) {
      inlier_sum2 += e.squaredNorm();
      ++inliers;
    }
  }
  m.rms_3d_m = std::sqrt(sum2 / n);
  m.inlier_rms_3d_m = inliers > 0 ? std::sqrt(inlier_sum2 / inliers) : 0.0;
  return m;
}

RegistrationResult Finish(RegistrationMethod method, const Rigid& fit,
                          const PointList& wp, const PointList& mount,
                          const std::vector<bool>& outlier) {
  RegistrationResult r;
  static_cast<MatchingErrors&>(r) =
      ComputeErrors(fit.R, fit.t, wp, mount, outlier);
  r.method = method;
  r.R_wp_to_mount = fit.R;
  r.t_wp_to_mount_m = fit.t;
  r.motion_world = geometry::MakeTransform(fit.R, fit.t);
  r.R_paper = fit.R.transpose();
  r.centroid_workpiece_m = Centroid(wp);
  r.centroid_mount_m = Centroid(mount);
  r.T_paper_m = r.centroid_mount_m - r.centroid_workpiece_m;
  for (size_t i = 0; i < outlier.size(); ++i) {
    if (outlier[i]) r.outlier_indices.push_back(static_cast<int>(i));
  }
  return r;
}

// ---------------------------------------------------------------------------
// kPaperAxisAngle (eq. 24-34).

absl::StatusOr<RegistrationResult> RegisterPaper(
    const PointList& wp, const PointList& mount,
    const RegistrationOptions& options) {
  const size_t n = wp.size();
  const Vector3d o1 = Centroid(wp);     // O_s1, eq. 24
  const Vector3d o2 = Centroid(mount);  // O_s2
  // Eq. 25, in the paper's orientation: p_i (mount) is rotated onto q_i
  // (workpiece), so the rotation found is R_paper (Table 2).
  PointList p(n), q(n);
  Eigen::MatrixXd N(n, 3);  // eq. 29: rows p_i q_i = q_i − p_i (eq. 27)
  double extent = 0;
  for (size_t i = 0; i < n; ++i) {
    p[i] = mount[i] - o2;
    q[i] = wp[i] - o1;
    N.row(i) = (q[i] - p[i]).transpose();
    extent = std::max({extent, p[i].norm(), q[i].norm()});
  }
  Eigen::JacobiSVD<Eigen::MatrixXd> svd(N, Eigen::ComputeFullV);
  PaperAxisAngleDetails d;
  d.displacement_singular_values_m = svd.singularValues().head<3>();
  d.pair_angle_rad.assign(n, 0.0);
  d.pair_lever_m.assign(n, 0.0);
  d.pair_used.assign(n, false);
  const Vector3d& sv = d.displacement_singular_values_m;
  std::vector<std::string> warnings;
  Matrix3d R_paper = Matrix3d::Identity();
  if (sv(0) <= 1e-12 * extent) {
    // The centred sets coincide: a pure translation, θ = 0.
  } else {
    if (sv(1) <= kPaperAxisUndeterminedRatio * sv(0)) {
      return absl::FailedPreconditionError(absl::StrFormat(
          "kPaperAxisAngle: the displacement vectors q_i - p_i (eq. 27) are "
          "all parallel (singular values of N: %.3g, %.3g, %.3g m), so eq. 30 "
          "leaves the rotation axis undetermined. This happens when the holes "
          "are coplanar and the rotation axis lies in their plane; use kSvd",
          sv(0), sv(1), sv(2)));
    }
    if (sv(1) < options.paper_axis_warning_ratio * sv(0)) {
      warnings.push_back(absl::StrFormat(
          "kPaperAxisAngle: the displacement vectors span little more than "
          "one direction (singular values of N: %.3g, %.3g, %.3g m; ratio "
          "%.3g < %.3g), so the rotation axis of eq. 30 is poorly determined "
          "(typical for a flat hole pattern rotated about an in-plane axis); "
          "kSvd is more accurate here",
          sv(0), sv(1), sv(2), sv(1) / sv(0),
          options.paper_axis_warning_ratio));
    }
    // Eq. 30: v is the right singular vector of the smallest singular value.
    d.axis = svd.matrixV().col(2).normalized();
    double max_lever = 0;
    for (size_t i = 0; i < n; ++i) {
      const PairAngle pa = PaperPairAngle(p[i], q[i], d.axis);
      d.pair_angle_rad[i] = pa.angle_rad;
      d.pair_lever_m[i] = pa.lever_m;
      max_lever = std::max(max_lever, pa.lever_m);
    }
    std::vector<double> angles, levers;
    std::vector<int> skipped;
    for (size_t i = 0; i < n; ++i) {
      if (max_lever > 0 &&
          d.pair_lever_m[i] > options.paper_min_lever_ratio * max_lever) {
        d.pair_used[i] = true;
        angles.push_back(d.pair_angle_rad[i]);
        levers.push_back(d.pair_lever_m[i]);
      } else {
        d.pair_angle_rad[i] = 0;
        skipped.push_back(static_cast<int>(i));
      }
    }
    if (angles.empty()) {
      return absl::FailedPreconditionError(
          "kPaperAxisAngle: every pair's displacement is parallel to the "
          "axis (eq. 31 divides by |p_i q_i x v| = 0); use kSvd");
    }
    if (!skipped.empty()) {
      warnings.push_back(absl::StrCat(
          "kPaperAxisAngle: pairs ", absl::StrJoin(skipped, ", "),
          " skipped: they lie (almost) on the rotation axis, so eq. 31-32 "
          "give them no usable angle"));
    }
    switch (options.paper_angle_combination) {
      case PaperAngleCombination::kMean:
        d.angle_rad =
            std::accumulate(angles.begin(), angles.end(), 0.0) / angles.size();
        break;
      case PaperAngleCombination::kLeverWeightedMean: {
        double sw = 0, s = 0;
        for (size_t k = 0; k < angles.size(); ++k) {
          sw += levers[k];
          s += levers[k] * angles[k];
        }
        d.angle_rad = s / sw;
        break;
      }
      case PaperAngleCombination::kMedian: {
        std::vector<double> a = angles;
        std::sort(a.begin(), a.end());
        const size_t m = a.size();
        d.angle_rad = m % 2 == 1 ? a[m / 2] : 0.5 * (a[m / 2 - 1] + a[m / 2]);
        break;
      }
    }
    // Eq. 33 (quaternion W) and eq. 34 (its rotation matrix).
    const double h = 0.5 * d.angle_rad;
    const Eigen::Quaterniond W(std::cos(h), d.axis.x() * std::sin(h),
                               d.axis.y() * std::sin(h),
                               d.axis.z() * std::sin(h));
    R_paper = W.toRotationMatrix();
  }
  // Our direction: R_wp_to_mount = R_paperᵀ; the centroids meet (eq. 26).
  Rigid fit;
  fit.R = R_paper.transpose();
  fit.t = o2 - fit.R * o1;
  RegistrationResult r = Finish(RegistrationMethod::kPaperAxisAngle, fit, wp,
                                mount, std::vector<bool>(n, false));
  r.warnings = std::move(warnings);
  r.paper = std::move(d);
  return r;
}

// ---------------------------------------------------------------------------
// kRobust: least trimmed squares over 3-hole subsets (h of n holes scored),
// C-steps, then reweighting by a hard threshold until the inlier set is
// stable; the final fit uses the inliers only.

struct Robust {
  const PointList& wp;
  const PointList& mount;
  const RegistrationOptions& options;
  CovarianceModel cov;

  double Measure(const Rigid& f, int i, int j) const {
    const Vector3d e = f.R * wp[i] + f.t - mount[j];
    return cov.enabled() ? cov.Distance(f.R, e, i, j) : e.norm();
  }
  std::vector<double> MeasureAll(const Rigid& f) const {
    std::vector<double> m(wp.size());
    for (size_t i = 0; i < wp.size(); ++i) m[i] = Measure(f, i, i);
    return m;
  }
  // Scores to threshold. Without covariances a hole in the fit is scored by
  // its leave-one-out residual (against the fit of the other inliers), so
  // that inliers and outliers — both then judged against fits they are not
  // part of — share one distribution; with few holes a fitted residual is
  // much smaller than a predicted one. Mahalanobis scores use the fit itself.
  // Up to kExactLeaveOneOut holes in the fit each is refitted without it;
  // beyond, the refit is linearised (O(n) instead of O(n^2)): for the
  // Gauss-Newton step of e_i = R a_i + t - b_i in (dtheta, dt), J_i =
  // [-[R a_i]x, I] and H = sum over the fit of J^T J, the left-out
  // residual is (I - J_i H^-1 J_i^T)^-1 e_i (exact for a linear model; a
  // hole whose removal leaves the rest degenerate keeps its fitted one).
  std::vector<double> Scores(const Rigid& f,
                             const std::vector<int>& in_fit) const {
    std::vector<double> m = MeasureAll(f);
    if (cov.enabled() || in_fit.size() < 4) return m;
    if (in_fit.size() > kExactLeaveOneOut) {
      using Matrix36 = Eigen::Matrix<double, 3, 6>;
      auto jacobian = [&](int i) {
        Matrix36 J;
        J << -geometry::Skew(f.R * wp[i]), Matrix3d::Identity();
        return J;
      };
      Eigen::Matrix<double, 6, 6> H = Eigen::Matrix<double, 6, 6>::Zero();
      for (int i : in_fit) H += jacobian(i).transpose() * jacobian(i);
      const Eigen::LDLT<Eigen::Matrix<double, 6, 6>> H_ldlt(H);
      for (int i : in_fit) {
        const Matrix36 J = jacobian(i);
        const Matrix3d keep =
            Matrix3d::Identity() - J * H_ldlt.solve(J.transpose());
        const Eigen::SelfAdjointEigenSolver<Matrix3d> eig(
            0.5 * (keep + keep.transpose()));
        if (!(eig.eigenvalues()(0) > 1e-6)) continue;
        m[i] = keep.ldlt().solve(f.R * wp[i] + f.t - mount[i]).norm();
      }
      return m;
    }
    for (size_t k = 0; k < in_fit.size(); ++k) {
      std::vector<int> others = in_fit;
      others.erase(others.begin() + k);
      if (SpreadOf(wp, others).ratio < kMinimalSubsetSpreadRatio ||
          SpreadOf(mount, others).ratio < kMinimalSubsetSpreadRatio) {
        continue;
      }
      m[in_fit[k]] = Measure(FitSvd(wp, mount, MaskWeights(wp.size(), others)),
                             in_fit[k], in_fit[k]);
    }
    return m;
  }
  // The median runs over the holes of the current fit only, so that the
  // outliers' own residuals do not inflate the scale that judges them.
  double Threshold(const std::vector<double>& m,
                   const std::vector<int>& in_fit) const {
    if (cov.enabled()) return options.outlier_mahalanobis_threshold;
    std::vector<double> s;
    for (int i : in_fit) s.push_back(m[i]);
    std::nth_element(s.begin(), s.begin() + s.size() / 2, s.end());
    return std::max(options.outlier_threshold_factor * s[s.size() / 2],
                    options.min_outlier_threshold_m);
  }
  std::string Describe(double v) const {
    return cov.enabled() ? absl::StrFormat("Mahalanobis %.2f", v) : Mm(v);
  }
  std::string DescribeThreshold(double v) const {
    if (cov.enabled()) return Describe(v);
    return absl::StrFormat("%s = max(%g x median leave-one-out residual, %s)",
                           Mm(v), options.outlier_threshold_factor,
                           Mm(options.min_outlier_threshold_m));
  }
  absl::StatusOr<Rigid> Fit(const std::vector<int>& idx) const {
    const Rigid svd = FitSvd(wp, mount, MaskWeights(wp.size(), idx));
    if (!cov.enabled()) return svd;
    absl::StatusOr<WeightedFit> w =
        FitWeighted(wp, mount, cov, idx, svd, options.max_iterations);
    if (!w.ok()) return w.status();
    return w->fit;
  }
};

std::vector<std::array<int, 3>> Subsets(int n, int max_subsets,
                                        std::uint32_t seed) {
  std::vector<std::array<int, 3>> out;
  const double count = static_cast<double>(n) * (n - 1) * (n - 2) / 6.0;
  if (count <= max_subsets) {
    for (int i = 0; i < n; ++i)
      for (int j = i + 1; j < n; ++j)
        for (int k = j + 1; k < n; ++k) out.push_back({i, j, k});
    return out;
  }
  std::mt19937 rng(seed);
  std::uniform_int_distribution<int> pick(0, n - 1);
  while (static_cast<int>(out.size()) < max_subsets) {
    const int i = pick(rng), j = pick(rng), k = pick(rng);
    if (i != j && j != k && i != k) out.push_back({i, j, k});
  }
  return out;
}

absl::StatusOr<RegistrationResult> RegisterRobust(
    const PointList& wp, const PointList& mount,
    const RegistrationOptions& options) {
  const int n = static_cast<int>(wp.size());
  if (n < 5) {
    return absl::InvalidArgumentError(absl::StrCat(
        "kRobust needs at least 5 holes to tell an outlier from the rest, got ",
        n));
  }
  Robust rb{wp,
            mount,
            options,
            {&options.workpiece_covariances, &options.mount_covariances}};
  const int h = (n + 4) / 2;  // LTS coverage (n + p + 1)/2 with p = 3

  // 1. Best minimal subset by the h-th smallest squared residual.
  double best_score = std::numeric_limits<double>::infinity();
  Rigid best;
  int tried = 0;
  for (const auto& s : Subsets(n, options.max_subsets, options.seed)) {
    if (++tried % 64 == 0) {
      if (absl::Status st = Interrupted(options); !st.ok()) return st;
    }
    const std::vector<int> idx(s.begin(), s.end());
    if (SpreadOf(wp, idx).ratio < kMinimalSubsetSpreadRatio ||
        SpreadOf(mount, idx).ratio < kMinimalSubsetSpreadRatio) {
      continue;
    }
    const Rigid f = FitSvd(wp, mount, MaskWeights(n, idx));
    std::vector<double> m = rb.MeasureAll(f);
    std::nth_element(m.begin(), m.begin() + (h - 1), m.end());
    if (m[h - 1] < best_score) {
      best_score = m[h - 1];
      best = f;
    }
  }
  if (!std::isfinite(best_score)) {
    return absl::FailedPreconditionError(
        "kRobust: no 3-hole subset forms a usable triangle in both sets");
  }

  // 2. C-steps: refit on the h best-fitting holes until that set repeats.
  std::vector<int> hset;
  for (int it = 0; it < 20; ++it) {
    const std::vector<double> m = rb.MeasureAll(best);
    std::vector<int> order = AllIndices(n);
    std::sort(order.begin(), order.end(),
              [&](int a, int b) { return m[a] < m[b]; });
    order.resize(h);
    std::sort(order.begin(), order.end());
    if (order == hset) break;
    hset = order;
    best = FitSvd(wp, mount, MaskWeights(n, hset));
  }

  // 3. Reweighting: inliers under the threshold, refit, repeat.
  Rigid fit = best;
  std::vector<double> m = rb.Scores(fit, hset);
  std::vector<int> inliers;
  double threshold = 0;
  for (int it = 0; it < 10; ++it) {
    if (absl::Status st = Interrupted(options); !st.ok()) return st;
    threshold = rb.Threshold(m, inliers.empty() ? hset : inliers);
    std::vector<int> next;
    for (int i = 0; i < n; ++i) {
      if (m[i] <= threshold) next.push_back(i);
    }
    if (next.size() < 3) {
      return absl::FailedPreconditionError(absl::StrFormat(
          "kRobust: only %d of %d holes agree on one rigid motion within %s; "
          "a fit needs at least 3: the threshold is too tight for the "
          "probing noise, or the holes do not correspond",
          next.size(), n, rb.Describe(threshold)));
    }
    if (next == inliers) break;
    inliers = next;
    if (inliers.size() < 3 ||
        SpreadOf(wp, inliers).ratio < options.min_spread_ratio ||
        SpreadOf(mount, inliers).ratio < options.min_spread_ratio) {
      return absl::FailedPreconditionError(absl::StrFormat(
          "kRobust: only %d holes (%s) agree on one rigid motion within %s; "
          "too few or collinear to register: re-probe",
          inliers.size(), absl::StrJoin(inliers, ", "),
          rb.Describe(threshold)));
    }
    absl::StatusOr<Rigid> f = rb.Fit(inliers);
    if (!f.ok()) return f.status();
    fit = *f;
    m = rb.Scores(fit, inliers);
  }

  // 4. Explain the outliers: swapped pairs first, the rest mis-probed.
  std::vector<bool> outlier(n, true);
  for (int i : inliers) outlier[i] = false;
  std::vector<int> out_idx;
  for (int i = 0; i < n; ++i) {
    if (outlier[i]) out_idx.push_back(i);
  }
  struct Swap {
    int i, j;
    double mij, mji;
  };
  std::vector<Swap> swaps;
  const size_t swap_search = std::min(out_idx.size(), kMaxSwapSearch);
  for (size_t a = 0; a < swap_search; ++a) {
    for (size_t b = a + 1; b < swap_search; ++b) {
      const int i = out_idx[a], j = out_idx[b];
      const double mij = rb.Measure(fit, i, j), mji = rb.Measure(fit, j, i);
      if (mij <= threshold && mji <= threshold)
        swaps.push_back({i, j, mij, mji});
    }
  }
  std::sort(swaps.begin(), swaps.end(), [](const Swap& x, const Swap& y) {
    return std::max(x.mij, x.mji) < std::max(y.mij, y.mji);
  });
  std::vector<int> partner(n, -1);
  for (const Swap& s : swaps) {
    if (partner[s.i] >= 0 || partner[s.j] >= 0) continue;
    partner[s.i] = s.j;
    partner[s.j] = s.i;
  }
  RegistrationResult r =
      Finish(RegistrationMethod::kRobust, fit, wp, mount, outlier);
  if (out_idx.size() > kMaxSwapSearch) {
    r.warnings.push_back(absl::StrFormat(
        "%d outliers: only the first %d were searched for swapped pairs",
        out_idx.size(), kMaxSwapSearch));
  }
  const std::string basis =
      absl::StrFormat("the fit of the %d consistent holes, threshold %s",
                      inliers.size(), rb.DescribeThreshold(threshold));
  for (int i : out_idx) {
    OutlierReport o;
    o.index = i;
    o.residual_m = r.error_m[i];
    if (partner[i] >= 0) {
      const int j = partner[i];
      o.kind = OutlierReport::Kind::kSwappedPair;
      o.partner = j;
      o.reason = absl::StrFormat(
          "holes %d and %d: correspondences look swapped: exchanging their "
          "mount holes brings their residuals from %s and %s to %s and %s "
          "(against %s); fix the hole order",
          i, j, rb.Describe(rb.Measure(fit, i, i)),
          rb.Describe(rb.Measure(fit, j, j)),
          rb.Describe(rb.Measure(fit, i, j)),
          rb.Describe(rb.Measure(fit, j, i)), basis);
    } else {
      o.kind = OutlierReport::Kind::kMisprobed;
      o.reason = absl::StrFormat(
          "hole %d: residual %s %s%s against %s: mis-probed on the workpiece "
          "or on the mount (or a wrong correspondence); re-probe it",
          i, Mm(o.residual_m.norm()), VecMm(o.residual_m),
          rb.cov.enabled() ? absl::StrCat(", ", rb.Describe(m[i])) : "", basis);
    }
    r.outliers.push_back(std::move(o));
  }
  return r;
}

}  // namespace

std::string_view RegistrationMethodName(RegistrationMethod method) {
  switch (method) {
    case RegistrationMethod::kPaperAxisAngle:
      return "paper_axis_angle";
    case RegistrationMethod::kSvd:
      return "svd";
    case RegistrationMethod::kWeighted:
      return "weighted";
    case RegistrationMethod::kRobust:
      return "robust";
  }
  return "unknown";
}

PairAngle PaperPairAngle(const Vector3d& p, const Vector3d& q,
                         const Vector3d& v) {
  PairAngle out;
  const double vn = v.norm();
  if (!(vn > 0)) return out;
  const Vector3d u = v / vn;
  const Vector3d pq = q - p;  // eq. 27
  const Vector3d c = pq.cross(u);
  out.lever_m = c.norm();
  if (!(out.lever_m > 0)) return out;
  // Eq. 31: signed distance from the axis to the chord midpoint, measured
  // along pq × v (positive when the rotation about +v is positive).
  const double d = (0.5 * (p + q)).dot(c) / out.lever_m;
  // Eq. 32, θ = 2 atan(|pq| / 2d), taken through atan2 so d = 0 gives π.
  double theta = 2.0 * std::atan2(pq.norm(), 2.0 * d);
  if (theta > kPi) theta -= 2.0 * kPi;
  out.angle_rad = theta;
  return out;
}

absl::StatusOr<MatchingErrors> EvaluateMotion(const Isometry3d& motion_world,
                                              const PointList& wp,
                                              const PointList& mount) {
  if (absl::Status s = geometry::CheckTransform(motion_world, "motion_world");
      !s.ok()) {
    return s;
  }
  if (absl::Status s = CheckPoints(wp, mount); !s.ok()) return s;
  return ComputeErrors(motion_world.linear(), motion_world.translation(), wp,
                       mount, std::vector<bool>(wp.size(), false));
}

absl::StatusOr<std::vector<Vector3d>> PaperMatchingErrors(
    const Matrix3d& R_paper, const PointList& p_s1, const PointList& p_s2) {
  if (absl::Status s = geometry::CheckRotation(R_paper, "R_paper", 1e-3);
      !s.ok()) {
    return s;
  }
  if (absl::Status s = CheckPoints(p_s1, p_s2); !s.ok()) return s;
  const Vector3d o1 = Centroid(p_s1), o2 = Centroid(p_s2);
  std::vector<Vector3d> dp(p_s1.size());
  for (size_t i = 0; i < p_s1.size(); ++i) {
    dp[i] = R_paper * (p_s2[i] - o2) - (p_s1[i] - o1);  // eq. 45, T cancels
  }
  return dp;
}

namespace {
absl::StatusOr<RegistrationResult> RegisterPointSetsUnchecked(
    const PointList& wp, const PointList& mount,
    const RegistrationOptions& options);
}  // namespace

absl::Status CheckRegistrationResult(const RegistrationResult& r) {
  bool finite = r.R_wp_to_mount.allFinite() && r.t_wp_to_mount_m.allFinite() &&
                std::isfinite(r.rms_3d_m) && std::isfinite(r.inlier_rms_3d_m) &&
                std::isfinite(r.max_error_m);
  for (const Vector3d& e : r.error_m) finite = finite && e.allFinite();
  if (!finite || !geometry::CheckRotation(r.R_wp_to_mount, "R", 1e-6).ok()) {
    return absl::FailedPreconditionError(absl::StrFormat(
        "%s: the motion or its errors are not finite (degenerate hole sets)",
        RegistrationMethodName(r.method)));
  }
  const size_t inliers = r.error_m.size() - r.outlier_indices.size();
  if (inliers < 3) {
    return absl::FailedPreconditionError(absl::StrFormat(
        "%s: %d of %d holes are inliers, a fit needs at least 3",
        RegistrationMethodName(r.method), inliers, r.error_m.size()));
  }
  return absl::OkStatus();
}

absl::StatusOr<RegistrationResult> RegisterPointSets(
    const PointList& wp, const PointList& mount,
    const RegistrationOptions& options) {
  absl::StatusOr<RegistrationResult> r =
      RegisterPointSetsUnchecked(wp, mount, options);
  if (!r.ok()) return r.status();
  if (absl::Status s = CheckRegistrationResult(*r); !s.ok()) return s;
  return r;
}

namespace {

absl::StatusOr<RegistrationResult> RegisterPointSetsUnchecked(
    const PointList& wp, const PointList& mount,
    const RegistrationOptions& options) {
  if (absl::Status s = CheckOptions(options); !s.ok()) return s;
  if (absl::Status s = CheckPoints(wp, mount); !s.ok()) return s;
  const std::vector<int> all = AllIndices(wp.size());
  if (absl::Status s =
          CheckSpread(wp, all, "workpiece", options.min_spread_ratio);
      !s.ok()) {
    return s;
  }
  if (absl::Status s =
          CheckSpread(mount, all, "mount", options.min_spread_ratio);
      !s.ok()) {
    return s;
  }
  const bool uses_cov = options.method == RegistrationMethod::kWeighted ||
                        options.method == RegistrationMethod::kRobust;
  if (uses_cov) {
    if (absl::Status s = CheckCovariances(options.workpiece_covariances,
                                          wp.size(), "workpiece");
        !s.ok()) {
      return s;
    }
    if (absl::Status s =
            CheckCovariances(options.mount_covariances, wp.size(), "mount");
        !s.ok()) {
      return s;
    }
  }
  const std::vector<bool> none(wp.size(), false);
  switch (options.method) {
    case RegistrationMethod::kPaperAxisAngle:
      return RegisterPaper(wp, mount, options);
    case RegistrationMethod::kSvd:
      return Finish(RegistrationMethod::kSvd,
                    FitSvd(wp, mount, std::vector<double>(wp.size(), 1.0)), wp,
                    mount, none);
    case RegistrationMethod::kWeighted: {
      const CovarianceModel cov{&options.workpiece_covariances,
                                &options.mount_covariances};
      if (!cov.enabled()) {
        return absl::InvalidArgumentError(
            "kWeighted needs per-hole covariances: set workpiece_covariances "
            "and/or mount_covariances (or use kSvd)");
      }
      const Rigid start =
          FitSvd(wp, mount, std::vector<double>(wp.size(), 1.0));
      absl::StatusOr<WeightedFit> w =
          FitWeighted(wp, mount, cov, all, start, options.max_iterations);
      if (!w.ok()) return w.status();
      RegistrationResult r =
          Finish(RegistrationMethod::kWeighted, w->fit, wp, mount, none);
      r.weighted = std::move(w->details);
      return r;
    }
    case RegistrationMethod::kRobust:
      return RegisterRobust(wp, mount, options);
  }
  return absl::InvalidArgumentError("unknown registration method");
}

}  // namespace
}  // namespace visforce::registration
