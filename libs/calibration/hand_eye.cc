#include "libs/calibration/hand_eye.h"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/QR>
#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <limits>
#include <string>
#include <utility>

#include "absl/status/status.h"
#include "absl/strings/str_format.h"
#include "ceres/ceres.h"
#include "ceres/rotation.h"
#include "libs/geometry/average.h"
#include "libs/geometry/rotation.h"
#include "libs/geometry/statistics.h"
#include "libs/geometry/transform.h"

namespace visforce::calibration {
namespace {

using geometry::LogSO3;
using geometry::Median;
using geometry::ProjectToSO3;
using geometry::Skew;

constexpr double kRadToDeg = 180.0 / M_PI;
// Relative rotations near pi have an ill-defined axis sign in the log map;
// the AX = XB solvers skip such pairs.
constexpr double kMaxPairRotationRad = 170.0 / kRadToDeg;

// ---------------------------------------------------------------- checks --

// geometry::CheckTransform, and a translation a cell can span.
absl::Status CheckTransformInput(const Eigen::Isometry3d& X,
                                 const std::string& what, double tolerance) {
  if (absl::Status s = geometry::CheckTransform(X, what, tolerance);
      !s.ok()) {
    return s;
  }
  if (X.translation().norm() > kMaxHandEyeTranslationM) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "%s: translation (%g, %g, %g) m is %g m from the origin, beyond the "
        "%g m a cell can span; check the units (metres) and the frame",
        what, X.translation().x(), X.translation().y(), X.translation().z(),
        X.translation().norm(), kMaxHandEyeTranslationM));
  }
  return absl::OkStatus();
}

absl::Status CheckCovariance3(const Eigen::Matrix3d& S,
                              const std::string& what) {
  if (!S.allFinite()) {
    return absl::InvalidArgumentError(
        absl::StrFormat("%s has non-finite entries", what));
  }
  const double scale = std::max(S.cwiseAbs().maxCoeff(), 1e-300);
  if ((S - S.transpose()).cwiseAbs().maxCoeff() > 1e-9 * scale) {
    return absl::InvalidArgumentError(
        absl::StrFormat("%s is not symmetric", what));
  }
  const double min_eig =
      Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(S).eigenvalues()(0);
  if (min_eig < -1e-12 * scale) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "%s is not positive semi-definite (smallest eigenvalue %.3g m^2)", what,
        min_eig));
  }
  return absl::OkStatus();
}

absl::Status CheckNonNegative(double value, const char* name) {
  if (!std::isfinite(value) || value < 0) {
    return absl::InvalidArgumentError(
        absl::StrFormat("%s = %g: must be finite and >= 0", name, value));
  }
  return absl::OkStatus();
}

absl::Status ValidateOptions(const HandEyeOptions& o) {
  const HandEyeNoise& n = o.noise;
  for (auto [value, name] :
       {std::pair{n.tracker_rotation_sigma_rad,
                  "noise.tracker_rotation_sigma_rad"},
        std::pair{n.robot_translation_sigma_m,
                  "noise.robot_translation_sigma_m"},
        std::pair{n.robot_rotation_sigma_rad, "noise.robot_rotation_sigma_rad"},
        std::pair{o.min_pair_rotation_rad, "min_pair_rotation_rad"},
        std::pair{o.min_axis_spread_rad, "min_axis_spread_rad"},
        std::pair{o.rotation_tolerance, "rotation_tolerance"}}) {
    if (absl::Status s = CheckNonNegative(value, name); !s.ok()) return s;
  }
  if (absl::Status s =
          CheckCovariance3(n.tracker_translation_covariance_world,
                           "noise.tracker_translation_covariance_world");
      !s.ok()) {
    return s;
  }
  if (o.max_pair_step < 0) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "max_pair_step = %d: must be >= 0 (0 = num_pair_steps spread steps)",
        o.max_pair_step));
  }
  if (o.num_pair_steps < 2) {
    return absl::InvalidArgumentError(
        absl::StrFormat("num_pair_steps = %d: must be >= 2", o.num_pair_steps));
  }
  if (!(o.robust_loss_scale > 0) || !std::isfinite(o.robust_loss_scale)) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "robust_loss_scale = %g: must be > 0 (sigmas)", o.robust_loss_scale));
  }
  if (!(o.outlier_threshold > 0)) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "outlier_threshold = %g: must be > 0 (sigmas)", o.outlier_threshold));
  }
  if (!(o.max_outlier_fraction >= 0 && o.max_outlier_fraction < 1)) {
    return absl::InvalidArgumentError(
        absl::StrFormat("max_outlier_fraction = %g: must be in [0, 1)",
                        o.max_outlier_fraction));
  }
  if (o.max_iterations <= 0) {
    return absl::InvalidArgumentError(
        absl::StrFormat("max_iterations = %d: must be > 0", o.max_iterations));
  }
  return absl::OkStatus();
}

absl::Status ValidateInputs(const std::vector<HandEyeSample>& samples,
                            const HandEyeOptions& options) {
  if (absl::Status s = ValidateOptions(options); !s.ok()) return s;
  if (samples.size() < 3) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "hand-eye calibration needs at least 3 samples (robot poses with "
        "rotations about two non-parallel axes), got %d",
        samples.size()));
  }
  if (samples.size() > static_cast<size_t>(kMaxHandEyeSamples)) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "samples: %d given, at most %d are accepted (kMaxHandEyeSamples); "
        "40 well-spread poses already determine the calibration",
        samples.size(), kMaxHandEyeSamples));
  }
  for (size_t i = 0; i < samples.size(); ++i) {
    const HandEyeSample& s = samples[i];
    if (absl::Status st = CheckTransformInput(
            s.X_base_tool, absl::StrFormat("samples[%d].X_base_tool", i),
            options.rotation_tolerance);
        !st.ok()) {
      return st;
    }
    if (absl::Status st = CheckTransformInput(
            s.X_world_eebody, absl::StrFormat("samples[%d].X_world_eebody", i),
            options.rotation_tolerance);
        !st.ok()) {
      return st;
    }
    if (s.tracker_translation_covariance_world.has_value()) {
      if (absl::Status st = CheckCovariance3(
              *s.tracker_translation_covariance_world,
              absl::StrFormat(
                  "samples[%d].tracker_translation_covariance_world", i));
          !st.ok()) {
        return st;
      }
    }
  }
  return absl::OkStatus();
}

// --------------------------------------------------------- relative motion --

// One relative motion of eq. 11 for the pair (i, j): B' = B_j^-1 B_i,
// D' = D_j^-1 D_i, so that B' C = C D' (eq. 12).
struct RelativeMotion {
  int i = 0;
  int j = 0;
  Eigen::Isometry3d B = Eigen::Isometry3d::Identity();
  Eigen::Isometry3d D = Eigen::Isometry3d::Identity();
  Eigen::Vector3d alpha = Eigen::Vector3d::Zero();  // Log(R_B')
  Eigen::Vector3d beta = Eigen::Vector3d::Zero();   // Log(R_D')
};

// The pair steps k of HandEyeOptions::max_pair_step / num_pair_steps,
// ascending and distinct.
std::vector<int> PairSteps(int n, const HandEyeOptions& options) {
  std::vector<int> steps;
  if (options.max_pair_step > 0 || n - 1 <= options.num_pair_steps) {
    const int last = options.max_pair_step > 0
                         ? std::min(options.max_pair_step, n - 1)
                         : n - 1;
    for (int k = 1; k <= last; ++k) steps.push_back(k);
    return steps;
  }
  // num_pair_steps >= 2 here (validated), spread over [1, n - 1].
  const int m = options.num_pair_steps;
  for (int q = 0; q < m; ++q) {
    const int k = 1 + static_cast<int>(std::lround(static_cast<double>(q) *
                                                   (n - 2) / (m - 1)));
    if (steps.empty() || k > steps.back()) steps.push_back(k);
  }
  return steps;
}

struct PairAnalysis {
  std::vector<RelativeMotion> used;
  HandEyeDiagnostics diagnostics;
};

// Forms the relative motions and rejects pure translations and parallel
// rotation axes (the two degenerate cases of eq. 12).
absl::StatusOr<PairAnalysis> AnalysePairs(
    const std::vector<HandEyeSample>& samples, const HandEyeOptions& options) {
  PairAnalysis out;
  HandEyeDiagnostics& d = out.diagnostics;
  const int n = static_cast<int>(samples.size());
  d.num_samples = n;
  const std::vector<int> steps = PairSteps(n, options);
  double largest = -1;
  int largest_i = 0, largest_j = 0;
  d.min_pair_rotation_rad = M_PI;
  for (int i = 0; i < n; ++i) {
    for (int k : steps) {
      if (i + k >= n) break;
      const int j = i + k;
      RelativeMotion m;
      m.i = i;
      m.j = j;
      m.B = samples[j].X_base_tool.inverse() * samples[i].X_base_tool;
      m.D = samples[j].X_world_eebody.inverse() * samples[i].X_world_eebody;
      m.alpha = LogSO3(m.B.linear());
      const double angle = m.alpha.norm();
      ++d.num_pairs;
      if (angle > largest) {
        largest = angle;
        largest_i = i;
        largest_j = j;
      }
      if (angle < options.min_pair_rotation_rad ||
          angle > kMaxPairRotationRad) {
        continue;
      }
      m.beta = LogSO3(m.D.linear());
      d.min_pair_rotation_rad = std::min(d.min_pair_rotation_rad, angle);
      d.max_pair_rotation_rad = std::max(d.max_pair_rotation_rad, angle);
      out.used.push_back(m);
    }
  }
  d.num_pairs_used = static_cast<int>(out.used.size());
  if (out.used.empty()) {
    d.min_pair_rotation_rad = 0;
    return absl::FailedPreconditionError(absl::StrFormat(
        "pure translations: the largest robot rotation between two samples is "
        "%.3f deg (samples %d and %d), below min_pair_rotation_rad = %.3f deg, "
        "so the hand-eye rotation is undetermined; rotate the tool about at "
        "least two non-parallel axes (e.g. +-15 deg about tool x and y)",
        std::max(largest, 0.0) * kRadToDeg, largest_i, largest_j,
        options.min_pair_rotation_rad * kRadToDeg));
  }

  // Spread of the (sign-free) unit rotation axes of the robot's relative
  // motions: eigen-decomposition of sum u u^T.
  Eigen::Matrix3d S = Eigen::Matrix3d::Zero();
  for (const RelativeMotion& m : out.used) {
    const Eigen::Vector3d u = m.alpha.normalized();
    S += u * u.transpose();
  }
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(S);
  const double count = static_cast<double>(out.used.size());
  for (int k = 0; k < 3; ++k) {
    d.axis_singular_values(k) =
        std::sqrt(std::max(eig.eigenvalues()(2 - k), 0.0) / count);
  }
  d.rotation_axis_spread_rad =
      2.0 * std::atan2(d.axis_singular_values(1), d.axis_singular_values(0));
  Eigen::Vector3d dominant = eig.eigenvectors().col(2);
  // Sign-free axis: report it with its largest component positive.
  Eigen::Index largest_component;
  dominant.cwiseAbs().maxCoeff(&largest_component);
  if (dominant(largest_component) < 0) dominant = -dominant;
  for (const RelativeMotion& m : out.used) {
    const double c =
        std::min(1.0, std::abs(m.alpha.normalized().dot(dominant)));
    d.max_axis_angle_rad = std::max(d.max_axis_angle_rad, std::acos(c));
  }
  if (d.rotation_axis_spread_rad < options.min_axis_spread_rad) {
    return absl::FailedPreconditionError(absl::StrFormat(
        "parallel rotation axes: the robot's relative rotations are all about "
        "(nearly) one axis, (%.3f, %.3f, %.3f) in the tool frame (axis spread "
        "%.2f deg < min_axis_spread_rad = %.2f deg over %d pairs), so the "
        "hand-eye transform is not unique (eq. 12); rotate the tool about a "
        "second, non-parallel axis",
        dominant.x() + 0.0, dominant.y() + 0.0, dominant.z() + 0.0,
        d.rotation_axis_spread_rad * kRadToDeg,
        options.min_axis_spread_rad * kRadToDeg, d.num_pairs_used));
  }
  return out;
}

// ----------------------------------------------------------- residuals --

// [t_(A B C) - t_D (world); Log(R_D^T R_(A B C)) (ee_body)].
Vector6d SampleResidual(const HandEyeSample& s, const Eigen::Isometry3d& A,
                        const Eigen::Isometry3d& C) {
  const Eigen::Isometry3d P = A * s.X_base_tool * C;
  Vector6d r;
  r.head<3>() = P.translation() - s.X_world_eebody.translation();
  r.tail<3>() = LogSO3(s.X_world_eebody.linear().transpose() * P.linear());
  return r;
}

// Square-root information L^-1 (S = L L^T) of every sample's residual.
absl::StatusOr<std::vector<Matrix6d>> SqrtInformation(
    const std::vector<HandEyeSample>& samples, const Eigen::Isometry3d& A,
    const Eigen::Isometry3d& C, const HandEyeNoise& noise) {
  std::vector<Matrix6d> out(samples.size());
  for (size_t i = 0; i < samples.size(); ++i) {
    const Matrix6d S = HandEyeResidualCovariance(samples[i], A, C, noise);
    Eigen::LLT<Matrix6d> llt(S);
    const double min_eig =
        Eigen::SelfAdjointEigenSolver<Matrix6d>(S).eigenvalues()(0);
    if (llt.info() != Eigen::Success || !(min_eig > 1e-30)) {
      // Without a covariance of its own every sample has the model's: the
      // model is at fault, not sample 0.
      if (!samples[i].tracker_translation_covariance_world.has_value()) {
        return absl::InvalidArgumentError(absl::StrFormat(
            "noise: the residual covariance is not positive definite "
            "(smallest eigenvalue %.3g at samples[%d]); give positive tracker "
            "and robot noise sigmas",
            min_eig, i));
      }
      return absl::InvalidArgumentError(absl::StrFormat(
          "samples[%d]: the residual covariance (its "
          "tracker_translation_covariance_world plus the model's rotation and "
          "robot noise) is not positive definite (smallest eigenvalue %.3g); "
          "give a positive definite covariance or positive noise sigmas",
          i, min_eig));
    }
    out[i] = llt.matrixL().solve(Matrix6d::Identity());
  }
  return out;
}

// Degrees of freedom of a fit of A and C (12 parameters) to m of n samples:
// the samples' share of 6 n - 12.
double SampleDof(int m, int n) {
  return std::max(6.0 * m * (1.0 - 2.0 / n), 1.0);
}

// HandEyeOptions::estimate_noise_scale: s from the unscaled Mahalanobis
// distances d_i: the mean of d_i^2 per degree of freedom over the samples
// with d_i^2 <= 20 x the low median of d^2 (the low one so that half the
// samples gone bad still cannot widen the screen).
constexpr double kNoiseScaleScreen = 20.0;
double RobustNoiseScale(const std::vector<double>& d) {
  std::vector<double> d2;
  d2.reserve(d.size());
  for (double v : d) d2.push_back(v * v);
  std::vector<double> sorted = d2;
  const auto low_median = sorted.begin() + (sorted.size() - 1) / 2;
  std::nth_element(sorted.begin(), low_median, sorted.end());
  const double screen = kNoiseScaleScreen * *low_median;
  double sum = 0;
  int m = 0;
  for (double v : d2) {
    if (v <= screen) {
      sum += v;
      ++m;
    }
  }
  const double s = std::sqrt(sum / SampleDof(m, static_cast<int>(d.size())));
  return s > 0 && std::isfinite(s) ? s : 1.0;
}

// chi2_dof / dof at the standard normal quantile z (Wilson-Hilferty).
double ReducedChi2Quantile(double dof, double z) {
  const double a = 2.0 / (9.0 * dof);
  const double c = 1.0 - a + z * std::sqrt(a);
  return c * c * c;
}

absl::Status Interrupted(const HandEyeOptions& options) {
  return options.check_interrupt ? options.check_interrupt() : absl::OkStatus();
}

}  // namespace

absl::StatusOr<std::vector<HandEyeSampleResidual>> HandEyeResiduals(
    const std::vector<HandEyeSample>& samples, const Eigen::Isometry3d& A,
    const Eigen::Isometry3d& C, const HandEyeNoise& noise,
    double outlier_threshold) {
  absl::StatusOr<std::vector<Matrix6d>> W =
      SqrtInformation(samples, A, C, noise);
  if (!W.ok()) return W.status();
  std::vector<HandEyeSampleResidual> out(samples.size());
  for (size_t i = 0; i < samples.size(); ++i) {
    const Vector6d r = SampleResidual(samples[i], A, C);
    out[i].translation_m = r.head<3>().norm();
    out[i].rotation_rad = r.tail<3>().norm();
    out[i].normalized = ((*W)[i] * r).norm();
    if (!std::isfinite(out[i].normalized)) {
      return absl::InvalidArgumentError(
          absl::StrFormat("samples[%d]: non-finite residual", i));
    }
    out[i].outlier = out[i].normalized > outlier_threshold;
  }
  return out;
}

namespace {

// Residuals, flags, RMS and noise scale of `result` at its estimate.
// `excluded` marks the samples left out of the fit; empty = flag by
// outlier_threshold under the model rescaled by the robust noise scale.
absl::Status FillResiduals(const std::vector<HandEyeSample>& samples,
                           const HandEyeOptions& options,
                           const std::vector<bool>& excluded,
                           HandEyeResult* result) {
  absl::StatusOr<std::vector<HandEyeSampleResidual>> residuals =
      HandEyeResiduals(samples, result->X_world_base, result->X_tool_eebody,
                       options.noise, std::numeric_limits<double>::infinity());
  if (!residuals.ok()) return residuals.status();
  result->samples = *std::move(residuals);
  result->outlier_indices.clear();
  const int n = static_cast<int>(samples.size());
  std::vector<bool> flagged = excluded;
  if (flagged.empty()) {
    std::vector<double> d;
    for (const HandEyeSampleResidual& r : result->samples) {
      d.push_back(r.normalized);
    }
    const double s = options.estimate_noise_scale ? RobustNoiseScale(d) : 1.0;
    flagged.resize(n);
    for (int i = 0; i < n; ++i) {
      flagged[i] = d[i] > options.outlier_threshold * s;
    }
  }
  int inliers = 0;
  for (int i = 0; i < n; ++i) inliers += flagged[i] ? 0 : 1;
  // Every sample flagged: the RMS and chi2 run over all.
  const bool all = inliers == 0;
  if (all) inliers = n;
  double sum_rot2 = 0, sum_trans2 = 0, chi2 = 0;
  for (int i = 0; i < n; ++i) {
    HandEyeSampleResidual& out = result->samples[i];
    out.outlier = flagged[i];
    if (out.outlier) result->outlier_indices.push_back(i);
    if (out.outlier && !all) continue;
    sum_rot2 += out.rotation_rad * out.rotation_rad;
    sum_trans2 += out.translation_m * out.translation_m;
    chi2 += out.normalized * out.normalized;
  }
  result->rms_rotation_rad = std::sqrt(sum_rot2 / inliers);
  result->rms_translation_m = std::sqrt(sum_trans2 / inliers);
  HandEyeDiagnostics& diag = result->diagnostics;
  diag.degrees_of_freedom = std::max(1, 6 * inliers - 12);
  diag.reduced_chi_square = chi2 / diag.degrees_of_freedom;
  diag.noise_scale = std::sqrt(diag.reduced_chi_square);
  const double dof = diag.degrees_of_freedom;
  constexpr double kZ99 = 2.5758293035489;  // two-sided 99%
  diag.noise_model_fit =
      diag.reduced_chi_square > ReducedChi2Quantile(dof, kZ99)
          ? HandEyeDiagnostics::NoiseModelFit::kTooOptimistic
      : diag.reduced_chi_square < ReducedChi2Quantile(dof, -kZ99)
          ? HandEyeDiagnostics::NoiseModelFit::kTooPessimistic
          : HandEyeDiagnostics::NoiseModelFit::kConsistent;
  diag.noise_scale_applied =
      options.estimate_noise_scale && diag.noise_scale > 0;
  if (diag.noise_scale_applied) {
    for (HandEyeSampleResidual& out : result->samples) {
      out.normalized /= diag.noise_scale;
    }
    if (result->has_covariance) {
      const double v = diag.reduced_chi_square;
      result->covariance_world_base *= v;
      result->covariance_tool_eebody *= v;
    }
  }
  return absl::OkStatus();
}

// ------------------------------------------------------- closed forms --

// (R_B' - I) t_C = R_C t_D' - t_B' over the used pairs (from eq. 12).
Eigen::Vector3d RelativeTranslation(const std::vector<RelativeMotion>& pairs,
                                    const Eigen::Matrix3d& R_C) {
  Eigen::Matrix3d N = Eigen::Matrix3d::Zero();
  Eigen::Vector3d b = Eigen::Vector3d::Zero();
  for (const RelativeMotion& m : pairs) {
    const Eigen::Matrix3d M = m.B.linear() - Eigen::Matrix3d::Identity();
    N += M.transpose() * M;
    b += M.transpose() * (R_C * m.D.translation() - m.B.translation());
  }
  return N.ldlt().solve(b);
}

// A from eq. 6: the average of A_i = D_i C^-1 B_i^-1.
absl::StatusOr<Eigen::Isometry3d> WorldBaseFromSamples(
    const std::vector<HandEyeSample>& samples, const Eigen::Isometry3d& C) {
  geometry::TransformList A_i;
  A_i.reserve(samples.size());
  const Eigen::Isometry3d C_inv = C.inverse();
  for (const HandEyeSample& s : samples) {
    Eigen::Isometry3d A = s.X_world_eebody * C_inv * s.X_base_tool.inverse();
    A.linear() = ProjectToSO3(A.linear());
    A_i.push_back(A);
  }
  return geometry::AverageTransforms(A_i);
}

Eigen::Isometry3d MakeIsometry(const Eigen::Matrix3d& R,
                               const Eigen::Vector3d& t) {
  Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
  X.linear() = R;
  X.translation() = t;
  return X;
}

absl::StatusOr<HandEyeResult> FinishClosedForm(
    HandEyeMethod method, const Eigen::Isometry3d& A,
    const Eigen::Isometry3d& C, const std::vector<HandEyeSample>& samples,
    const HandEyeOptions& options, const HandEyeDiagnostics& diagnostics) {
  if (!A.matrix().allFinite() || !C.matrix().allFinite()) {
    return absl::FailedPreconditionError(absl::StrFormat(
        "%s: the closed-form solution is not finite (degenerate motions)",
        HandEyeMethodName(method)));
  }
  HandEyeResult result;
  result.method = method;
  result.X_world_base = A;
  result.X_tool_eebody = C;
  result.diagnostics = diagnostics;
  if (absl::Status s = FillResiduals(samples, options, {}, &result); !s.ok()) {
    return s;
  }
  if (absl::Status s = CheckHandEyeResult(result); !s.ok()) return s;
  return result;
}

enum class RelativeRotationSolver { kParkMartin, kTsaiLenz };

absl::StatusOr<HandEyeResult> SolveRelativeMotion(
    const std::vector<HandEyeSample>& samples, const HandEyeOptions& options,
    RelativeRotationSolver solver) {
  if (absl::Status s = ValidateInputs(samples, options); !s.ok()) return s;
  absl::StatusOr<PairAnalysis> pairs = AnalysePairs(samples, options);
  if (!pairs.ok()) return pairs.status();

  Eigen::Matrix3d R_C;
  HandEyeMethod method;
  if (solver == RelativeRotationSolver::kParkMartin) {
    method = HandEyeMethod::kParkMartin;
    // alpha_k = R_C beta_k: orthogonal Procrustes on the log-rotations
    // (Park & Martin's (M^T M)^-1/2 M^T, with the det = +1 guard).
    Eigen::Matrix3d M = Eigen::Matrix3d::Zero();
    for (const RelativeMotion& m : pairs->used) {
      M += m.alpha * m.beta.transpose();
    }
    Eigen::JacobiSVD<Eigen::Matrix3d> svd(
        M, Eigen::ComputeFullU | Eigen::ComputeFullV);
    const Eigen::Matrix3d UVt = svd.matrixU() * svd.matrixV().transpose();
    const Eigen::Vector3d d(1, 1, UVt.determinant() < 0 ? -1 : 1);
    R_C = svd.matrixU() * d.asDiagonal() * svd.matrixV().transpose();
  } else {
    method = HandEyeMethod::kTsaiLenz;
    // Tsai-Lenz: with P = 2 sin(theta/2) n for both motions and the Gibbs
    // vector g = tan(theta_C/2) n_C, a = R_C b gives Skew(a + b) g = b - a.
    auto modified_rodrigues = [](const Eigen::Vector3d& v) -> Eigen::Vector3d {
      const double angle = v.norm();
      return angle > 0 ? Eigen::Vector3d(2 * std::sin(angle / 2) * v / angle)
                       : Eigen::Vector3d::Zero();
    };
    Eigen::Matrix3d N = Eigen::Matrix3d::Zero();
    Eigen::Vector3d rhs = Eigen::Vector3d::Zero();
    for (const RelativeMotion& m : pairs->used) {
      const Eigen::Vector3d a = modified_rodrigues(m.alpha);
      const Eigen::Vector3d b = modified_rodrigues(m.beta);
      const Eigen::Matrix3d K = Skew(a + b);
      N += K.transpose() * K;
      rhs += K.transpose() * (b - a);
    }
    const Eigen::Vector3d g = N.ldlt().solve(rhs);
    const double gn = g.norm();
    R_C = gn > 0 ? geometry::ExpSO3(2 * std::atan(gn) * g / gn)
                 : Eigen::Matrix3d::Identity();
  }
  const Eigen::Isometry3d C =
      MakeIsometry(R_C, RelativeTranslation(pairs->used, R_C));
  absl::StatusOr<Eigen::Isometry3d> A = WorldBaseFromSamples(samples, C);
  if (!A.ok()) return A.status();
  return FinishClosedForm(method, *A, C, samples, options, pairs->diagnostics);
}

// kron(I3, R) and kron(R, I3).
Eigen::Matrix<double, 9, 9> KronIdentityLeft(const Eigen::Matrix3d& R) {
  Eigen::Matrix<double, 9, 9> K = Eigen::Matrix<double, 9, 9>::Zero();
  for (int b = 0; b < 3; ++b) K.block<3, 3>(3 * b, 3 * b) = R;
  return K;
}
Eigen::Matrix<double, 9, 9> KronIdentityRight(const Eigen::Matrix3d& R) {
  Eigen::Matrix<double, 9, 9> K = Eigen::Matrix<double, 9, 9>::Zero();
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) {
      K.block<3, 3>(3 * r, 3 * c) = R(r, c) * Eigen::Matrix3d::Identity();
    }
  }
  return K;
}

// ------------------------------------------------------------ refinement --

using Se3Manifold = ceres::ProductManifold<ceres::EigenQuaternionManifold,
                                           ceres::EuclideanManifold<3>>;

// Whitened residual of one sample. Parameter blocks: [qx qy qz qw tx ty tz]
// for A = X_world_base and C = X_tool_eebody.
class SampleCost {
 public:
  SampleCost(const HandEyeSample& s, const Matrix6d& sqrt_information)
      : q_B_(Eigen::Quaterniond(s.X_base_tool.linear()).normalized()),
        t_B_(s.X_base_tool.translation()),
        q_D_inv_(Eigen::Quaterniond(s.X_world_eebody.linear())
                     .normalized()
                     .conjugate()),
        t_D_(s.X_world_eebody.translation()),
        W_(sqrt_information) {}

  template <typename T>
  bool operator()(const T* a, const T* c, T* residual) const {
    Eigen::Map<const Eigen::Quaternion<T>> q_A(a);
    Eigen::Map<const Eigen::Matrix<T, 3, 1>> t_A(a + 4);
    Eigen::Map<const Eigen::Quaternion<T>> q_C(c);
    Eigen::Map<const Eigen::Matrix<T, 3, 1>> t_C(c + 4);
    const Eigen::Quaternion<T> q_B = q_B_.cast<T>();
    const Eigen::Matrix<T, 3, 1> t_pred =
        q_A * (q_B * t_C + t_B_.cast<T>()) + t_A;
    const Eigen::Quaternion<T> q_err = q_D_inv_.cast<T>() * q_A * q_B * q_C;
    const T q_wxyz[4] = {q_err.w(), q_err.x(), q_err.y(), q_err.z()};
    Eigen::Matrix<T, 6, 1> r;
    r.template head<3>() = t_pred - t_D_.cast<T>();
    T phi[3];
    ceres::QuaternionToAngleAxis(q_wxyz, phi);
    r(3) = phi[0];
    r(4) = phi[1];
    r(5) = phi[2];
    Eigen::Map<Eigen::Matrix<T, 6, 1>> out(residual);
    out = W_.cast<T>() * r;
    return true;
  }

 private:
  Eigen::Quaterniond q_B_;
  Eigen::Vector3d t_B_;
  Eigen::Quaterniond q_D_inv_;
  Eigen::Vector3d t_D_;
  Matrix6d W_;
};

void ToParameters(const Eigen::Isometry3d& X, double* p) {
  const Eigen::Quaterniond q = Eigen::Quaterniond(X.linear()).normalized();
  p[0] = q.x();
  p[1] = q.y();
  p[2] = q.z();
  p[3] = q.w();
  p[4] = X.translation().x();
  p[5] = X.translation().y();
  p[6] = X.translation().z();
}

Eigen::Isometry3d FromParameters(const double* p) {
  const Eigen::Quaterniond q =
      Eigen::Quaterniond(p[3], p[0], p[1], p[2]).normalized();
  return MakeIsometry(q.toRotationMatrix(), Eigen::Vector3d(p[4], p[5], p[6]));
}

struct FitOutcome {
  int iterations = 0;
  bool converged = false;
};

// Asks HandEyeOptions::check_interrupt after every Ceres iteration.
class InterruptCallback : public ceres::IterationCallback {
 public:
  explicit InterruptCallback(const HandEyeOptions& options)
      : options_(options) {}
  ceres::CallbackReturnType operator()(const ceres::IterationSummary&) final {
    status_ = Interrupted(options_);
    return status_.ok() ? ceres::SOLVER_CONTINUE : ceres::SOLVER_ABORT;
  }
  const absl::Status& status() const { return status_; }

 private:
  const HandEyeOptions& options_;
  absl::Status status_;
};

// One Ceres fit of A and C (in place) over the samples with use[i] set,
// residuals whitened by W[i] / scale.
absl::StatusOr<FitOutcome> Fit(const std::vector<HandEyeSample>& samples,
                               const std::vector<bool>& use,
                               const std::vector<Matrix6d>& W, double scale,
                               RobustLoss loss, const HandEyeOptions& options,
                               double* a, double* c, ceres::Problem* problem) {
  problem->AddParameterBlock(a, 7, new Se3Manifold());
  problem->AddParameterBlock(c, 7, new Se3Manifold());
  for (size_t i = 0; i < samples.size(); ++i) {
    if (!use[i]) continue;
    ceres::LossFunction* loss_function = nullptr;
    if (loss == RobustLoss::kHuber) {
      loss_function = new ceres::HuberLoss(options.robust_loss_scale);
    } else if (loss == RobustLoss::kCauchy) {
      loss_function = new ceres::CauchyLoss(options.robust_loss_scale);
    }
    problem->AddResidualBlock(
        new ceres::AutoDiffCostFunction<SampleCost, 6, 7, 7>(
            new SampleCost(samples[i], W[i] / scale)),
        loss_function, a, c);
  }
  ceres::Solver::Options so;
  so.linear_solver_type = ceres::DENSE_QR;
  so.max_num_iterations = options.max_iterations;
  so.num_threads = 1;
  so.logging_type = ceres::SILENT;
  so.minimizer_progress_to_stdout = false;
  so.function_tolerance = 1e-12;
  so.gradient_tolerance = 1e-12;
  so.parameter_tolerance = 1e-12;
  InterruptCallback interrupt(options);
  if (options.check_interrupt) so.callbacks.push_back(&interrupt);
  ceres::Solver::Summary summary;
  ceres::Solve(so, problem, &summary);
  if (!interrupt.status().ok()) return interrupt.status();
  if (!summary.IsSolutionUsable()) {
    return absl::FailedPreconditionError(
        absl::StrCat("hand-eye refinement failed: ", summary.message));
  }
  FitOutcome out;
  out.iterations = static_cast<int>(summary.iterations.size());
  out.converged = summary.termination_type == ceres::CONVERGENCE;
  return out;
}

// Tangent [dq (3, half rotation vector, left); dt (3)] -> [dt; dphi].
Matrix6d TangentToOutput(const double* cov_row_major) {
  const Eigen::Map<const Eigen::Matrix<double, 6, 6, Eigen::RowMajor>> T(
      cov_row_major);
  Matrix6d P = Matrix6d::Zero();
  P.block<3, 3>(0, 3).setIdentity();
  P.block<3, 3>(3, 0) = 2.0 * Eigen::Matrix3d::Identity();
  return P * T * P.transpose();
}

}  // namespace

// ------------------------------------------------------------------ public --

Eigen::Matrix3d TrackerCovarianceFromCameraAxes(
    const Eigen::Matrix3d& R_world_camera, double sigma_x_m, double sigma_y_m,
    double sigma_z_m) {
  const Eigen::Vector3d var(sigma_x_m * sigma_x_m, sigma_y_m * sigma_y_m,
                            sigma_z_m * sigma_z_m);
  return R_world_camera * var.asDiagonal() * R_world_camera.transpose();
}

std::string_view HandEyeMethodName(HandEyeMethod method) {
  switch (method) {
    case HandEyeMethod::kParkMartin:
      return "park_martin";
    case HandEyeMethod::kTsaiLenz:
      return "tsai_lenz";
    case HandEyeMethod::kShah:
      return "shah";
    case HandEyeMethod::kRefined:
      return "refined";
  }
  return "unknown";
}

Matrix6d HandEyeResidualCovariance(const HandEyeSample& sample,
                                   const Eigen::Isometry3d& X_world_base,
                                   const Eigen::Isometry3d& X_tool_eebody,
                                   const HandEyeNoise& noise) {
  const Eigen::Matrix3d& R_A = X_world_base.linear();
  const Eigen::Matrix3d& R_B = sample.X_base_tool.linear();
  const Eigen::Matrix3d& R_C = X_tool_eebody.linear();
  Matrix6d S = Matrix6d::Zero();
  // Tracker: D = (R_D Exp(n_r), t_D + n_t).
  S.block<3, 3>(0, 0) = sample.tracker_translation_covariance_world.value_or(
      noise.tracker_translation_covariance_world);
  S.block<3, 3>(3, 3) = noise.tracker_rotation_sigma_rad *
                        noise.tracker_rotation_sigma_rad *
                        Eigen::Matrix3d::Identity();
  // Robot: B = (R_B Exp(m_r), t_B + m_t), m_r in tool, m_t in base. To first
  // order the residual moves by R_A m_t - R_A R_B [t_C]x m_r (translation)
  // and R_C^T m_r (rotation).
  Matrix6d J = Matrix6d::Zero();
  J.block<3, 3>(0, 0) = R_A;
  J.block<3, 3>(0, 3) = -R_A * R_B * Skew(X_tool_eebody.translation());
  J.block<3, 3>(3, 3) = R_C.transpose();
  Vector6d var;
  const double vt =
      noise.robot_translation_sigma_m * noise.robot_translation_sigma_m;
  const double vr =
      noise.robot_rotation_sigma_rad * noise.robot_rotation_sigma_rad;
  var << vt, vt, vt, vr, vr, vr;
  S += J * var.asDiagonal() * J.transpose();
  return 0.5 * (S + S.transpose());
}

absl::StatusOr<HandEyeResult> SolveHandEyeParkMartin(
    const std::vector<HandEyeSample>& samples, const HandEyeOptions& options) {
  return SolveRelativeMotion(samples, options,
                             RelativeRotationSolver::kParkMartin);
}

absl::StatusOr<HandEyeResult> SolveHandEyeTsaiLenz(
    const std::vector<HandEyeSample>& samples, const HandEyeOptions& options) {
  return SolveRelativeMotion(samples, options,
                             RelativeRotationSolver::kTsaiLenz);
}

absl::StatusOr<HandEyeResult> SolveHandEyeShah(
    const std::vector<HandEyeSample>& samples, const HandEyeOptions& options) {
  if (absl::Status s = ValidateInputs(samples, options); !s.ok()) return s;
  // The pair analysis only guards against the degenerate motions here.
  absl::StatusOr<PairAnalysis> pairs = AnalysePairs(samples, options);
  if (!pairs.ok()) return pairs.status();

  // B_i C = Z D_i with Z = A^-1 = X_base_world (AX = ZB). Rotation:
  // (I (x) R_B) vec(R_C) - (R_D^T (x) I) vec(R_Z) = 0, stacked over samples;
  // the null vector of the 18-column system (smallest eigenvector of K^T K).
  Eigen::Matrix<double, 18, 18> N = Eigen::Matrix<double, 18, 18>::Zero();
  for (const HandEyeSample& s : samples) {
    Eigen::Matrix<double, 9, 18> K;
    K.leftCols<9>() = KronIdentityLeft(s.X_base_tool.linear());
    K.rightCols<9>() =
        -KronIdentityRight(s.X_world_eebody.linear().transpose());
    N += K.transpose() * K;
  }
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, 18, 18>> eig(N);
  const Eigen::Matrix<double, 18, 1> w = eig.eigenvectors().col(0);
  const Eigen::Matrix3d C_raw = Eigen::Map<const Eigen::Matrix3d>(w.data());
  const Eigen::Matrix3d Z_raw = Eigen::Map<const Eigen::Matrix3d>(w.data() + 9);
  const double det = C_raw.determinant();
  if (!std::isfinite(det) || std::abs(det) < 1e-12) {
    return absl::FailedPreconditionError(absl::StrFormat(
        "shah: the rotation null space is degenerate (det = %.3g); rotate the "
        "tool about at least two non-parallel axes",
        det));
  }
  const double scale = std::cbrt(det);  // Fixes the sign and the norm.
  const Eigen::Matrix3d R_C = ProjectToSO3(C_raw / scale);
  const Eigen::Matrix3d R_A = ProjectToSO3(Z_raw / scale).transpose();

  // Translation in the tracker frame: t_D = R_A R_B t_C + t_A + R_A t_B,
  // i.e. [R_A R_B, I] [t_C; t_A] = t_D - R_A t_B, stacked and solved by QR.
  const int n = static_cast<int>(samples.size());
  Eigen::MatrixXd M(3 * n, 6);
  Eigen::VectorXd rhs(3 * n);
  for (int i = 0; i < n; ++i) {
    const HandEyeSample& s = samples[i];
    M.block<3, 3>(3 * i, 0) = R_A * s.X_base_tool.linear();
    M.block<3, 3>(3 * i, 3).setIdentity();
    rhs.segment<3>(3 * i) =
        s.X_world_eebody.translation() - R_A * s.X_base_tool.translation();
  }
  const Eigen::Matrix<double, 6, 1> t = M.colPivHouseholderQr().solve(rhs);
  return FinishClosedForm(HandEyeMethod::kShah, MakeIsometry(R_A, t.tail<3>()),
                          MakeIsometry(R_C, t.head<3>()), samples, options,
                          pairs->diagnostics);
}

absl::StatusOr<HandEyeResult> RefineHandEye(
    const std::vector<HandEyeSample>& samples,
    const Eigen::Isometry3d& X_world_base_initial,
    const Eigen::Isometry3d& X_tool_eebody_initial,
    const HandEyeOptions& options) {
  if (absl::Status s = ValidateInputs(samples, options); !s.ok()) return s;
  if (absl::Status s = geometry::CheckTransform(X_world_base_initial,
                                                "initial X_world_base");
      !s.ok()) {
    return s;
  }
  if (absl::Status s = geometry::CheckTransform(X_tool_eebody_initial,
                                                "initial X_tool_eebody");
      !s.ok()) {
    return s;
  }
  absl::StatusOr<PairAnalysis> pairs = AnalysePairs(samples, options);
  if (!pairs.ok()) return pairs.status();

  const size_t n = samples.size();
  double a[7], c[7];
  ToParameters(X_world_base_initial, a);
  ToParameters(X_tool_eebody_initial, c);
  int iterations = 0;
  std::vector<bool> use(n, true);

  // Stage 1: robust fit over all samples under the model rescaled by the
  // noise scale s, s re-estimated from the fit until it settles, then flag
  // the outliers against the rescaled model.
  if (options.robust_loss != RobustLoss::kNone) {
    constexpr int kMaxScaleRounds = 6;
    double scale = 1.0;
    std::vector<double> d(n);
    Eigen::Isometry3d A, C;
    for (int round = 0; round < kMaxScaleRounds; ++round) {
      absl::StatusOr<std::vector<Matrix6d>> W = SqrtInformation(
          samples, FromParameters(a), FromParameters(c), options.noise);
      if (!W.ok()) return W.status();
      ceres::Problem problem;
      absl::StatusOr<FitOutcome> fit =
          Fit(samples, use, *W, scale, options.robust_loss, options, a, c,
              &problem);
      if (!fit.ok()) return fit.status();
      iterations += fit->iterations;

      A = FromParameters(a);
      C = FromParameters(c);
      W = SqrtInformation(samples, A, C, options.noise);
      if (!W.ok()) return W.status();
      for (size_t i = 0; i < n; ++i) {
        d[i] = ((*W)[i] * SampleResidual(samples[i], A, C)).norm();
      }
      if (!options.estimate_noise_scale) break;
      const double next = RobustNoiseScale(d);
      const bool settled = std::abs(next / scale - 1.0) < 0.02;
      scale = next;
      if (settled) break;
    }
    int flagged = 0, worst = 0;
    double worst_d = -1;
    for (size_t i = 0; i < n; ++i) {
      const double di = d[i] / scale;
      if (!(di <= worst_d)) {
        worst_d = di;
        worst = static_cast<int>(i);
      }
      if (!(di <= options.outlier_threshold)) {
        use[i] = false;
        ++flagged;
      }
    }
    if (flagged > options.max_outlier_fraction * n || n - flagged < 3) {
      return absl::FailedPreconditionError(absl::StrFormat(
          "%d of %d samples exceed the outlier threshold of %.1f sigma of the "
          "noise model rescaled by the data's noise scale (x%.3g) (worst: "
          "samples[%d] at %.1f sigma); at most %.0f%% may, and at least 3 "
          "must remain: the robot and tracker data are inconsistent (wrong "
          "body, a moving base, mixed-up pose pairs)",
          flagged, n, options.outlier_threshold, scale, worst, worst_d,
          options.max_outlier_fraction * 100));
    }
    if (flagged > 0) {
      // The remaining samples must still determine the solution.
      std::vector<HandEyeSample> kept;
      for (size_t i = 0; i < n; ++i) {
        if (use[i]) kept.push_back(samples[i]);
      }
      absl::StatusOr<PairAnalysis> kept_pairs = AnalysePairs(kept, options);
      if (!kept_pairs.ok()) {
        return absl::FailedPreconditionError(absl::StrCat(
            "after dropping ", flagged,
            " outlier sample(s) (sample numbers below count the kept ones): ",
            kept_pairs.status().message()));
      }
    }
  }

  // Stage 2: plain maximum likelihood over the kept samples.
  absl::StatusOr<std::vector<Matrix6d>> W = SqrtInformation(
      samples, FromParameters(a), FromParameters(c), options.noise);
  if (!W.ok()) return W.status();
  ceres::Problem problem;
  absl::StatusOr<FitOutcome> fit =
      Fit(samples, use, *W, 1.0, RobustLoss::kNone, options, a, c, &problem);
  if (!fit.ok()) return fit.status();
  iterations += fit->iterations;

  HandEyeResult result;
  result.method = HandEyeMethod::kRefined;
  result.X_world_base = FromParameters(a);
  result.X_tool_eebody = FromParameters(c);
  result.diagnostics = pairs->diagnostics;
  result.diagnostics.iterations = iterations;
  result.diagnostics.converged = fit->converged;

  if (absl::Status s = Interrupted(options); !s.ok()) return s;
  if (options.compute_covariance) {
    ceres::Covariance::Options co;
    co.algorithm_type = ceres::DENSE_SVD;
    co.num_threads = 1;
    ceres::Covariance covariance(co);
    const std::vector<std::pair<const double*, const double*>> blocks = {
        {a, a}, {c, c}};
    if (covariance.Compute(blocks, &problem)) {
      double cov_a[36], cov_c[36];
      if (covariance.GetCovarianceBlockInTangentSpace(a, a, cov_a) &&
          covariance.GetCovarianceBlockInTangentSpace(c, c, cov_c)) {
        result.covariance_world_base = TangentToOutput(cov_a);
        result.covariance_tool_eebody = TangentToOutput(cov_c);
        result.has_covariance = result.covariance_world_base.allFinite() &&
                                result.covariance_tool_eebody.allFinite();
      }
    }
  }

  // Without a robust stage nothing was excluded: flag by threshold only.
  std::vector<bool> excluded;
  if (options.robust_loss != RobustLoss::kNone) {
    excluded.resize(n);
    for (size_t i = 0; i < n; ++i) excluded[i] = !use[i];
  }
  if (absl::Status s = FillResiduals(samples, options, excluded, &result);
      !s.ok()) {
    return s;
  }
  if (absl::Status s = CheckHandEyeResult(result); !s.ok()) return s;
  return result;
}

absl::StatusOr<HandEyeResult> SolveHandEye(
    const std::vector<HandEyeSample>& samples, const HandEyeOptions& options) {
  switch (options.method) {
    case HandEyeMethod::kParkMartin:
      return SolveHandEyeParkMartin(samples, options);
    case HandEyeMethod::kTsaiLenz:
      return SolveHandEyeTsaiLenz(samples, options);
    case HandEyeMethod::kShah:
      return SolveHandEyeShah(samples, options);
    case HandEyeMethod::kRefined:
      break;
  }
  // Start from the closed form that explains the data best (median
  // normalised residual, robust to a bad sample).
  absl::Status first_error;
  std::optional<HandEyeResult> best;
  double best_score = 0;
  for (auto solve :
       {&SolveHandEyeParkMartin, &SolveHandEyeTsaiLenz, &SolveHandEyeShah}) {
    absl::StatusOr<HandEyeResult> r = solve(samples, options);
    if (!r.ok()) {
      if (first_error.ok()) first_error = r.status();
      continue;
    }
    std::vector<double> d;
    for (const HandEyeSampleResidual& s : r->samples) d.push_back(s.normalized);
    const double score = geometry::Median(d);
    if (!best.has_value() || score < best_score) {
      best = *std::move(r);
      best_score = score;
    }
  }
  if (!best.has_value()) return first_error;
  if (absl::Status s = Interrupted(options); !s.ok()) return s;
  absl::StatusOr<HandEyeResult> refined =
      RefineHandEye(samples, best->X_world_base, best->X_tool_eebody, options);
  if (!refined.ok()) return refined.status();
  refined->diagnostics.initializer = best->method;
  return refined;
}

absl::Status CheckHandEyeResult(const HandEyeResult& r) {
  for (const auto& [X, name] : {std::pair{&r.X_world_base, "X_world_base"},
                                std::pair{&r.X_tool_eebody, "X_tool_eebody"}}) {
    if (!X->matrix().allFinite() ||
        !geometry::CheckRotation(X->linear(), name, 1e-6).ok()) {
      return absl::FailedPreconditionError(absl::StrFormat(
          "hand-eye %s: the solution is not a finite rigid transform "
          "(degenerate or inconsistent samples)",
          name));
    }
  }
  bool finite = std::isfinite(r.rms_rotation_rad) &&
                std::isfinite(r.rms_translation_m) &&
                std::isfinite(r.diagnostics.reduced_chi_square) &&
                std::isfinite(r.diagnostics.noise_scale);
  for (const HandEyeSampleResidual& s : r.samples) {
    finite = finite && std::isfinite(s.rotation_rad) &&
             std::isfinite(s.translation_m) && std::isfinite(s.normalized);
  }
  if (r.has_covariance) {
    finite = finite && r.covariance_world_base.allFinite() &&
             r.covariance_tool_eebody.allFinite();
  }
  if (!finite) {
    return absl::FailedPreconditionError(
        "hand-eye: the residuals, RMS or covariance of the solution are not "
        "finite; check the samples' units and scale");
  }
  return absl::OkStatus();
}

}  // namespace visforce::calibration
