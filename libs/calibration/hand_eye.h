// Robot-world hand-eye calibration (paper §3.1, eq. 6-12).
//
// Each sample pairs the robot's X_base_tool (B_i) with the tracker's
// X_world_eebody (D_i); both unknowns are constant:
//   A · B_i · C = D_i,   A = X_world_base,  C = X_tool_eebody      (eq. 7)
//
// Solvers (separate entry points so each can be timed):
//  - SolveHandEyeParkMartin: the paper's relative-motion route. Eliminating A
//    over pairs (i, j) gives B'C = CD' with B' = B_j^-1 B_i, D' = D_j^-1 D_i
//    (eq. 9-12, an AX = XB problem); the rotation is the least-squares fit of
//    the log-rotations (Park & Martin 1994), the translation a linear least
//    squares; A is then the rotation average of D_i C^-1 B_i^-1 (eq. 6).
//  - SolveHandEyeTsaiLenz: same route, rotation by Tsai & Lenz (1989).
//  - SolveHandEyeShah: direct AX = ZB on the samples (B_i C = A^-1 D_i) with
//    the Kronecker-product linear system (Shah 2013), then a linear solve of
//    both translations.
//  - RefineHandEye: maximum likelihood on SE(3) x SE(3) with Ceres over all
//    samples, each residual whitened by its covariance (tracker + robot
//    noise), robust loss to find and drop bad samples, then a plain
//    least-squares fit on the rest and the covariance of the estimate.
//  - SolveHandEye: dispatch on HandEyeOptions::method; kRefined starts from
//    the best closed form (smallest median normalised residual).
#ifndef VISFORCE_LIBS_CALIBRATION_HAND_EYE_H_
#define VISFORCE_LIBS_CALIBRATION_HAND_EYE_H_

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <functional>
#include <optional>
#include <string_view>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace visforce::calibration {

// The most samples SolveHandEye accepts (memory and time are linear in the
// count: ~10 s for the largest request, see bench/solver_limits_bench).
inline constexpr int kMaxHandEyeSamples = 10000;
// |translation| of every input pose must be at most this (m): a cell, not
// the solar system.
inline constexpr double kMaxHandEyeTranslationM = 100.0;

using Matrix6d = Eigen::Matrix<double, 6, 6>;
using Vector6d = Eigen::Matrix<double, 6, 1>;

struct HandEyeSample {
  Eigen::Isometry3d X_base_tool = Eigen::Isometry3d::Identity();     // B_i
  Eigen::Isometry3d X_world_eebody = Eigen::Isometry3d::Identity();  // D_i
  // Covariance (m^2, world frame) of the tracker's ee_body position for this
  // sample; unset = HandEyeNoise::tracker_translation_covariance_world.
  std::optional<Eigen::Matrix3d> tracker_translation_covariance_world;
};

// Measurement noise (1 sigma) of the two sensors.
struct HandEyeNoise {
  // Tracker position noise of ee_body (m^2, world). The tracker is worst
  // along the cameras' depth axis: see TrackerCovarianceFromCameraAxes.
  Eigen::Matrix3d tracker_translation_covariance_world =
      Eigen::Matrix3d::Identity() * (2e-4 * 2e-4);
  // Tracker orientation noise of ee_body (rad, isotropic).
  double tracker_rotation_sigma_rad = 1e-3;
  // Robot pose noise: translation in base (m), rotation in tool (rad).
  double robot_translation_sigma_m = 5e-5;
  double robot_rotation_sigma_rad = 1.7453292519943295e-4;  // 0.01 deg
};

// R_world_camera diag(sigma_x^2, sigma_y^2, sigma_z^2) R_world_camera^T: a
// covariance with independent sigmas (m) along the camera axes (z = depth).
Eigen::Matrix3d TrackerCovarianceFromCameraAxes(
    const Eigen::Matrix3d& R_world_camera, double sigma_x_m, double sigma_y_m,
    double sigma_z_m);

enum class HandEyeMethod {
  kParkMartin,  // relative motions AX = XB, log-rotation least squares
  kTsaiLenz,    // relative motions AX = XB, Tsai-Lenz rotation
  kShah,        // direct AX = ZB, Kronecker product
  kRefined,     // Ceres ML refinement from the best closed form
};
std::string_view HandEyeMethodName(HandEyeMethod method);

enum class RobustLoss { kNone, kHuber, kCauchy };

struct HandEyeOptions {
  HandEyeMethod method = HandEyeMethod::kRefined;
  HandEyeNoise noise;

  // Relative motions (eq. 11) are formed for the pairs (i, i + k). With
  // max_pair_step > 0 the steps are 1 <= k <= max_pair_step (n - 1: all
  // pairs, quadratic in n). With 0 (default) they are num_pair_steps steps
  // spread evenly over [1, n - 1], always including 1 (all steps, so every
  // pair, when n - 1 <= num_pair_steps): at most num_pair_steps * n pairs.
  int max_pair_step = 0;
  int num_pair_steps = 16;
  // Pairs whose robot relative rotation is smaller than this are not used by
  // the AX = XB solvers: their rotation axis is undefined in the noise.
  double min_pair_rotation_rad = 0.03490658503988659;  // 2 deg
  // The relative rotation axes (robot side) must spread at least this much,
  // measured as 2 atan(s2 / s1) of the singular values of the stacked unit
  // axes (for two equally used axes this is the angle between them). Two
  // non-parallel axes are the minimum for a unique solution (eq. 12).
  double min_axis_spread_rad = 0.08726646259971647;  // 5 deg
  // Tolerance on |R^T R - I|_max of every input rotation.
  double rotation_tolerance = 1e-6;

  // Noise scale from the data: the residuals are judged against the noise
  // model multiplied by a factor s estimated from them (a variance component,
  // so that a user who did not characterise the tracker is not refused):
  // s^2 = the mean squared Mahalanobis distance per degree of freedom over
  // the samples within 20x the median squared distance (a screen that keeps
  // a gross error out of it), re-estimated with the robust fit until stable.
  // The a-posteriori factor of the final fit, sqrt(chi2 / (6 n - 12)) over
  // the kept samples, is reported as HandEyeDiagnostics::noise_scale, and
  // the covariances and normalised residuals are scaled by it. false = the
  // model as given (s = 1; noise_scale is still reported).
  bool estimate_noise_scale = true;

  // RefineHandEye: robust loss on the whitened residual; its scale is in
  // units of the Mahalanobis distance (sigmas) of the 6-D sample residual
  // under the rescaled model.
  RobustLoss robust_loss = RobustLoss::kCauchy;
  double robust_loss_scale = 3.0;
  // A sample whose Mahalanobis distance under the rescaled model exceeds
  // this after the robust fit is flagged as an outlier (5 sigma: P(chi2_6 >
  // 25) = 3.4e-4). Flagged samples are left out of the final, plain
  // least-squares fit.
  double outlier_threshold = 5.0;
  // At most this fraction of the samples may be flagged; more means the
  // noise model is too optimistic or the data are inconsistent (error).
  double max_outlier_fraction = 0.3;
  int max_iterations = 100;
  bool compute_covariance = true;

  // Called between solver iterations and stages; a non-OK status (e.g.
  // CANCELLED or DEADLINE_EXCEEDED from the caller's RPC) stops the solve and
  // is returned as is. Unset = never interrupted.
  std::function<absl::Status()> check_interrupt;
};

struct HandEyeSampleResidual {
  // Rotation angle of R_D^T R_(A B C) (rad) and |t_(A B C) - t_D| (m).
  double rotation_rad = 0;
  double translation_m = 0;
  // Mahalanobis distance sqrt(r^T S^-1 r) / noise_scale of the 6-D residual
  // under the noise model (S = tracker + propagated robot covariance)
  // rescaled by HandEyeDiagnostics::noise_scale (when applied).
  double normalized = 0;
  // normalized > outlier_threshold. kRefined with a robust loss: judged at
  // the robust fit, and such samples are left out of the final fit; other
  // methods (and RobustLoss::kNone): informational only.
  bool outlier = false;
};

struct HandEyeDiagnostics {
  int num_samples = 0;
  int num_pairs = 0;       // relative motions formed (eq. 11)
  int num_pairs_used = 0;  // with robot rotation >= min_pair_rotation_rad
  // Smallest / largest robot relative rotation angle among the used pairs.
  double min_pair_rotation_rad = 0;
  double max_pair_rotation_rad = 0;
  // Singular values of the stacked unit rotation axes of the used pairs,
  // divided by sqrt(num_pairs_used) (descending; squares sum to 1).
  Eigen::Vector3d axis_singular_values = Eigen::Vector3d::Zero();
  // 2 atan(s2 / s1), see HandEyeOptions::min_axis_spread_rad.
  double rotation_axis_spread_rad = 0;
  // Largest angle between a used pair's axis and the dominant axis (lines,
  // in [0, pi/2]).
  double max_axis_angle_rad = 0;
  // kRefined only.
  HandEyeMethod initializer = HandEyeMethod::kParkMartin;
  int iterations = 0;
  bool converged = false;
  // Sum of squared Mahalanobis distances (under the model as given) over
  // the fitted samples divided by the degrees of freedom (6 n - 12); ~1 if
  // the noise model is right.
  double reduced_chi_square = 0;
  int degrees_of_freedom = 0;
  // sqrt(reduced_chi_square): the factor by which the data's noise exceeds
  // the model's sigmas. Applied (covariances scaled by its square, residuals
  // normalised by it) when noise_scale_applied.
  double noise_scale = 1;
  bool noise_scale_applied = false;
  // How the model as given compares: reduced_chi_square outside the
  // two-sided 99% interval of chi2_dof / dof is too optimistic (above: the
  // sigmas are too small) or too pessimistic (below).
  enum class NoiseModelFit { kConsistent, kTooOptimistic, kTooPessimistic };
  NoiseModelFit noise_model_fit = NoiseModelFit::kConsistent;
};

struct HandEyeResult {
  HandEyeMethod method = HandEyeMethod::kRefined;
  Eigen::Isometry3d X_world_base = Eigen::Isometry3d::Identity();   // A
  Eigen::Isometry3d X_tool_eebody = Eigen::Isometry3d::Identity();  // C
  std::vector<HandEyeSampleResidual> samples;  // one per input sample
  std::vector<int> outlier_indices;            // samples with outlier set
  // RMS over the samples not flagged as outliers (over all if every sample
  // is flagged).
  double rms_rotation_rad = 0;
  double rms_translation_m = 0;
  // Covariance of each estimate (kRefined with compute_covariance; scaled by
  // noise_scale^2 when applied), order
  // [translation (m); rotation (rad)]: X_true ~ (Exp(dphi) R, t + dt) with dt
  // and dphi in the transform's output frame (world for X_world_base, tool
  // for X_tool_eebody).
  bool has_covariance = false;
  Matrix6d covariance_world_base = Matrix6d::Zero();
  Matrix6d covariance_tool_eebody = Matrix6d::Zero();
  HandEyeDiagnostics diagnostics;
};

// Errors: InvalidArgument for fewer than 3 or more than kMaxHandEyeSamples
// samples, a pose that fails geometry::CheckTransform (non-finite or
// non-orthonormal rotation, non-finite translation, last row not
// [0 0 0 1]), translations beyond kMaxHandEyeTranslationM, bad noise or
// options (each names the sample or field); FailedPrecondition for pure
// translations, (nearly) parallel rotation axes, too many outliers, or a
// result that is not finite (CheckHandEyeResult); whatever check_interrupt
// returned.
absl::StatusOr<HandEyeResult> SolveHandEye(
    const std::vector<HandEyeSample>& samples,
    const HandEyeOptions& options = {});

absl::StatusOr<HandEyeResult> SolveHandEyeParkMartin(
    const std::vector<HandEyeSample>& samples,
    const HandEyeOptions& options = {});
absl::StatusOr<HandEyeResult> SolveHandEyeTsaiLenz(
    const std::vector<HandEyeSample>& samples,
    const HandEyeOptions& options = {});
absl::StatusOr<HandEyeResult> SolveHandEyeShah(
    const std::vector<HandEyeSample>& samples,
    const HandEyeOptions& options = {});
// Refines the given initial estimate (e.g. from a closed form).
absl::StatusOr<HandEyeResult> RefineHandEye(
    const std::vector<HandEyeSample>& samples,
    const Eigen::Isometry3d& X_world_base_initial,
    const Eigen::Isometry3d& X_tool_eebody_initial,
    const HandEyeOptions& options = {});

// The one check of a result before it is returned or stored: finite
// transforms with orthonormal rotations, finite residuals, RMS values and
// covariance; FailedPrecondition saying what is not.
absl::Status CheckHandEyeResult(const HandEyeResult& result);

// The residual of every sample at a given calibration (A, C) under `noise`,
// as the solvers report them (outlier = normalized > outlier_threshold):
// e.g. a stored calibration checked against new samples. InvalidArgument
// naming the sample if its residual covariance is not positive definite.
absl::StatusOr<std::vector<HandEyeSampleResidual>> HandEyeResiduals(
    const std::vector<HandEyeSample>& samples,
    const Eigen::Isometry3d& X_world_base,
    const Eigen::Isometry3d& X_tool_eebody, const HandEyeNoise& noise,
    double outlier_threshold = 5.0);

// 6x6 covariance of the residual [t_(A B_i C) - t_D (world); Log(R_D^T
// R_(A B_i C)) (ee_body)] of one sample under `noise`, linearised at A, C.
Matrix6d HandEyeResidualCovariance(const HandEyeSample& sample,
                                   const Eigen::Isometry3d& X_world_base,
                                   const Eigen::Isometry3d& X_tool_eebody,
                                   const HandEyeNoise& noise);

}  // namespace visforce::calibration

#endif  // VISFORCE_LIBS_CALIBRATION_HAND_EYE_H_
