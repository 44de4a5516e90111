#include "libs/coordinator/go_no_go.h"

#include <algorithm>
#include <cmath>

#include <Eigen/Eigenvalues>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "libs/geometry/rotation.h"

namespace visforce::coordinator {
namespace {

absl::Status CheckCovariance(const Matrix6d& S, const char* field) {
  if (!S.allFinite()) {
    return absl::InvalidArgumentError(absl::StrCat(field, ": not finite"));
  }
  if ((S - S.transpose()).cwiseAbs().maxCoeff() >
      1e-9 * std::max(1.0, S.cwiseAbs().maxCoeff())) {
    return absl::InvalidArgumentError(absl::StrCat(field, ": not symmetric"));
  }
  Eigen::SelfAdjointEigenSolver<Matrix6d> eig(S);
  if (eig.eigenvalues().minCoeff() < -1e-12 * std::max(1.0, S.norm())) {
    return absl::InvalidArgumentError(
        absl::StrCat(field, ": not positive semi-definite"));
  }
  return absl::OkStatus();
}

// d p = J [dt; dphi] for a point at lever `r` from the frame origin.
Eigen::Matrix<double, 3, 6> PointJacobian(const Eigen::Vector3d& r) {
  Eigen::Matrix<double, 3, 6> J;
  J.leftCols<3>().setIdentity();
  J.rightCols<3>() = -geometry::Skew(r);
  return J;
}

double Mm(double m) { return m * 1e3; }

}  // namespace

absl::StatusOr<GoNoGoResult> EvaluateGoNoGo(const GoNoGoInput& input,
                                           const GoNoGoLimits& limits) {
  if (input.pins.empty()) {
    return absl::InvalidArgumentError("pins: none; name the pin holes");
  }
  if (!(limits.capture_radius_m > 0) || !(limits.margin_m >= 0) ||
      !(limits.margin_m < limits.capture_radius_m) ||
      !(limits.max_registration_rms_m > 0) || !(limits.k_sigma > 0)) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "limits: capture radius %g m, margin %g m, max registration rms %g m "
        "and k %g must be positive with the margin below the radius",
        limits.capture_radius_m, limits.margin_m,
        limits.max_registration_rms_m, limits.k_sigma));
  }
  if (!std::isfinite(input.registration_rms_m) ||
      input.registration_rms_m < 0) {
    return absl::InvalidArgumentError(
        "registration_rms_m: not a finite non-negative number");
  }
  if (!input.X_world_base.matrix().allFinite() ||
      !input.X_tool_eebody.matrix().allFinite() ||
      !input.X_base_tool_target.matrix().allFinite()) {
    return absl::InvalidArgumentError("poses: not finite");
  }
  if (!input.insertion_axis_tool.allFinite() ||
      input.insertion_axis_tool.norm() < 1e-9) {
    return absl::InvalidArgumentError(
        "insertion_axis_tool: zero or not finite");
  }
  if (auto s = CheckCovariance(input.covariance_world_base,
                               "X_world_base_covariance");
      !s.ok()) {
    return s;
  }
  if (auto s = CheckCovariance(input.covariance_tool_eebody,
                               "X_tool_eebody_covariance");
      !s.ok()) {
    return s;
  }

  const Eigen::Isometry3d X_world_tool =
      input.X_world_base * input.X_base_tool_target;
  const Eigen::Vector3d a_world =
      (X_world_tool.linear() * input.insertion_axis_tool).normalized();
  const Eigen::Matrix3d P =
      Eigen::Matrix3d::Identity() - a_world * a_world.transpose();
  const Eigen::Matrix3d R_world_tool = X_world_tool.linear();

  GoNoGoResult result;
  result.allowed_m = limits.capture_radius_m - limits.margin_m;
  result.registration_rms_m = input.registration_rms_m;
  result.max_registration_rms_m = limits.max_registration_rms_m;
  const PinPrediction* worst = nullptr;
  for (const PinInput& pin : input.pins) {
    if (!pin.p_world_pin.allFinite() || !pin.e_world.allFinite()) {
      return absl::InvalidArgumentError(
          absl::StrCat("pins: hole \"", pin.hole, "\" is not finite"));
    }
    const auto J_b =
        PointJacobian(pin.p_world_pin - input.X_world_base.translation());
    const Eigen::Vector3d p_tool = X_world_tool.inverse() * pin.p_world_pin;
    const auto J_t =
        PointJacobian(p_tool - input.X_tool_eebody.translation());
    const Eigen::Matrix3d sigma =
        J_b * input.covariance_world_base * J_b.transpose() +
        R_world_tool * J_t * input.covariance_tool_eebody * J_t.transpose() *
            R_world_tool.transpose();
    const Eigen::Matrix3d lateral = P * sigma * P;
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(lateral);
    PinPrediction p;
    p.hole = pin.hole;
    p.registration_lateral_m = (P * pin.e_world).norm();
    p.hand_eye_sigma_m = std::sqrt(std::max(0.0, eig.eigenvalues().maxCoeff()));
    p.predicted_m = std::hypot(p.registration_lateral_m,
                               limits.k_sigma * p.hand_eye_sigma_m);
    result.pins.push_back(p);
  }
  for (const PinPrediction& p : result.pins) {
    if (worst == nullptr || p.predicted_m > worst->predicted_m) worst = &p;
  }
  result.max_predicted_m = worst->predicted_m;
  const std::string figures = absl::StrFormat(
      "predicted pin-tip error %.2f mm at %s (registration %.2f mm (+) %g x "
      "hand-eye sigma %.2f mm) vs allowed %.2f mm (capture radius %.2f mm - "
      "margin %.2f mm); registration rms %.2f mm vs max %.2f mm",
      Mm(worst->predicted_m), worst->hole, Mm(worst->registration_lateral_m),
      limits.k_sigma, Mm(worst->hand_eye_sigma_m), Mm(result.allowed_m),
      Mm(limits.capture_radius_m), Mm(limits.margin_m),
      Mm(input.registration_rms_m), Mm(limits.max_registration_rms_m));
  if (input.registration_rms_m > limits.max_registration_rms_m) {
    result.reason = absl::StrCat(
        "no-go: registration rms exceeds max_registration_rms_m; ", figures);
  } else if (result.max_predicted_m > result.allowed_m) {
    result.reason = absl::StrCat(
        "no-go: the pins would not be caught; ", figures);
  } else {
    result.go = true;
    result.reason = absl::StrCat("go: ", figures);
  }
  return result;
}

}  // namespace visforce::coordinator
