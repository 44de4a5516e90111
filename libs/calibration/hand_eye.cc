#include "libs/calibration/hand_eye.h"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/QR>
#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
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
        "max_pair_step = %d: must be >= 0 (0 = all pairs)", o.max_pair_step));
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
  for (size_t i = 0; i < samples.size(); ++i) {
    const HandEyeSample& s = samples[i];
    if (absl::Status st = geometry::CheckTransform(
            s.X_base_tool, absl::StrFormat("sample %d X_base_tool", i),
            options.rotation_tolerance);
        !st.ok()) {
      return st;
    }
    if (absl::Status st = geometry::CheckTransform(
            s.X_world_eebody, absl::StrFormat("sample %d X_world_eebody", i),
            options.rotation_tolerance);
        !st.ok()) {
      return st;
    }
    if (s.tracker_translation_covariance_world.has_value()) {
      if (absl::Status st = CheckCovariance3(
              *s.tracker_translation_covariance_world,
              absl::StrFormat("sample %d tracker_translation_covariance_world",
                              i));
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
  const int max_step = options.max_pair_step == 0
                           ? n - 1
                           : std::min(options.max_pair_step, n - 1);
  double largest = -1;
  int largest_i = 0, largest_j = 0;
  d.min_pair_rotation_rad = M_PI;
  for (int i = 0; i < n; ++i) {
    for (int k = 1; k <= max_step && i + k < n; ++k) {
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
      return absl::InvalidArgumentError(absl::StrFormat(
          "sample %d: the residual covariance is not positive definite "
          "(smallest eigenvalue %.3g); give positive tracker and robot noise "
          "sigmas",
          i, min_eig));
    }
    out[i] = llt.matrixL().solve(Matrix6d::Identity());
  }
  return out;
}

}  // namespace

absl::StatusOr<std::vector<HandEyeSampleResidual>> HandEyeResiduals(
    const std::vector<HandEyeSample>& samples, const Eigen::Isometry3d& A,
    const Eigen::Isometry3d& C, const HandEyeNoise& noise,
    double outlier_threshold) {
  absl::StatusOr<std::vector<Matrix6d>> W = SqrtInformation(samples, A, C, noise);
  if (!W.ok()) return W.status();
  std::vector<HandEyeSampleResidual> out(samples.size());
  for (size_t i = 0; i < samples.size(); ++i) {
    const Vector6d r = SampleResidual(samples[i], A, C);
    out[i].translation_m = r.head<3>().norm();
    out[i].rotation_rad = r.tail<3>().norm();
    out[i].normalized = ((*W)[i] * r).norm();
    if (!std::isfinite(out[i].normalized)) {
      return absl::InvalidArgumentError(
          absl::StrFormat("sample %d: non-finite residual", i));
    }
    out[i].outlier = out[i].normalized > outlier_threshold;
  }
  return out;
}

namespace {

// Residuals, flags and RMS of `result` at its estimate. `excluded` marks the
// samples left out of the fit; empty = flag by outlier_threshold.
absl::Status FillResiduals(const std::vector<HandEyeSample>& samples,
                           const HandEyeOptions& options,
                           const std::vector<bool>& excluded,
                           HandEyeResult* result) {
  absl::StatusOr<std::vector<HandEyeSampleResidual>> residuals =
      HandEyeResiduals(samples, result->X_world_base, result->X_tool_eebody,
                       options.noise, options.outlier_threshold);
  if (!residuals.ok()) return residuals.status();
  result->samples = *std::move(residuals);
  result->outlier_indices.clear();
  double sum_rot2 = 0, sum_trans2 = 0, chi2 = 0;
  int inliers = 0;
  for (size_t i = 0; i < samples.size(); ++i) {
    HandEyeSampleResidual& out = result->samples[i];
    if (!excluded.empty()) out.outlier = excluded[i];
    if (out.outlier) {
      result->outlier_indices.push_back(static_cast<int>(i));
      continue;
    }
    ++inliers;
    sum_rot2 += out.rotation_rad * out.rotation_rad;
    sum_trans2 += out.translation_m * out.translation_m;
    chi2 += out.normalized * out.normalized;
  }
  if (inliers == 0) {  // Every sample flagged: report the RMS over all.
    for (const HandEyeSampleResidual& s : result->samples) {
      sum_rot2 += s.rotation_rad * s.rotation_rad;
      sum_trans2 += s.translation_m * s.translation_m;
      chi2 += s.normalized * s.normalized;
    }
    inliers = static_cast<int>(samples.size());
  }
  result->rms_rotation_rad = std::sqrt(sum_rot2 / inliers);
  result->rms_translation_m = std::sqrt(sum_trans2 / inliers);
  result->diagnostics.reduced_chi_square = chi2 / std::max(1, 6 * inliers - 12);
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

// One Ceres fit of A and C (in place) over the samples with use[i] set.
absl::StatusOr<FitOutcome> Fit(const std::vector<HandEyeSample>& samples,
                               const std::vector<bool>& use,
                               const std::vector<Matrix6d>& W, RobustLoss loss,
                               const HandEyeOptions& options, double* a,
                               double* c, ceres::Problem* problem) {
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
            new SampleCost(samples[i], W[i])),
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
  ceres::Solver::Summary summary;
  ceres::Solve(so, problem, &summary);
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

  // Stage 1: robust fit over all samples, then flag the outliers.
  if (options.robust_loss != RobustLoss::kNone) {
    absl::StatusOr<std::vector<Matrix6d>> W = SqrtInformation(
        samples, FromParameters(a), FromParameters(c), options.noise);
    if (!W.ok()) return W.status();
    ceres::Problem problem;
    absl::StatusOr<FitOutcome> fit =
        Fit(samples, use, *W, options.robust_loss, options, a, c, &problem);
    if (!fit.ok()) return fit.status();
    iterations += fit->iterations;

    const Eigen::Isometry3d A = FromParameters(a), C = FromParameters(c);
    W = SqrtInformation(samples, A, C, options.noise);
    if (!W.ok()) return W.status();
    int flagged = 0, worst = 0;
    double worst_d = -1;
    for (size_t i = 0; i < n; ++i) {
      const double d = ((*W)[i] * SampleResidual(samples[i], A, C)).norm();
      if (d > worst_d) {
        worst_d = d;
        worst = static_cast<int>(i);
      }
      if (d > options.outlier_threshold) {
        use[i] = false;
        ++flagged;
      }
    }
    if (flagged > options.max_outlier_fraction * n || n - flagged < 3) {
      return absl::FailedPreconditionError(absl::StrFormat(
          "%d of %d samples exceed the outlier threshold of %.1f sigma (worst: "
          "sample %d at %.1f sigma); the noise sigmas are too optimistic or "
          "the robot and tracker data are inconsistent",
          flagged, n, options.outlier_threshold, worst, worst_d));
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
            " outlier sample(s): ", kept_pairs.status().message()));
      }
    }
  }

  // Stage 2: plain maximum likelihood over the kept samples.
  absl::StatusOr<std::vector<Matrix6d>> W = SqrtInformation(
      samples, FromParameters(a), FromParameters(c), options.noise);
  if (!W.ok()) return W.status();
  ceres::Problem problem;
  absl::StatusOr<FitOutcome> fit =
      Fit(samples, use, *W, RobustLoss::kNone, options, a, c, &problem);
  if (!fit.ok()) return fit.status();
  iterations += fit->iterations;

  HandEyeResult result;
  result.method = HandEyeMethod::kRefined;
  result.X_world_base = FromParameters(a);
  result.X_tool_eebody = FromParameters(c);
  result.diagnostics = pairs->diagnostics;
  result.diagnostics.iterations = iterations;
  result.diagnostics.converged = fit->converged;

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
    const double score = Median(d);
    if (!best.has_value() || score < best_score) {
      best = *std::move(r);
      best_score = score;
    }
  }
  if (!best.has_value()) return first_error;
  absl::StatusOr<HandEyeResult> refined =
      RefineHandEye(samples, best->X_world_base, best->X_tool_eebody, options);
  if (!refined.ok()) return refined.status();
  refined->diagnostics.initializer = best->method;
  return refined;
}

}  // namespace visforce::calibration
