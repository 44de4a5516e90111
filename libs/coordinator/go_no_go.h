// Go/no-go before any contact: the pin-tip error predicted at contact from
// the registration residuals and the hand-eye covariance, against the pin
// capture radius (paper §5: Ø7 mm holes, 3.5 mm allowed deviation; only the
// error across the insertion axis decides whether a pin is caught).
//
// For each pin hole i (mount hole position p_i in world, registration
// matching error e_i in world from RegisterPointSets, eq. 45):
//
//   lateral projector   P    = I - a a^T, a = insertion axis in world
//   hand-eye covariance Sigma_i = J_b S_b J_b^T + R_wt J_t S_t J_t^T R_wt^T
//     with J_b = [I  -[p_i - t_world_base]x]         (S_b: X_world_base,
//                                                     perturbed in world)
//          J_t = [I  -[p_tool_i - t_tool_eebody]x]   (S_t: X_tool_eebody,
//                                                     perturbed in tool)
//          p_tool_i = the pin tip in "tool" at the target, R_wt = R_world_tool
//          at the target; S = 6x6 [translation m; rotation rad].
//   predicted error     d_i  = sqrt(|P e_i|^2 + k^2 lambda_max(P Sigma_i P))
//
// (root-sum-square: the registration misfit and the hand-eye error are
// independent; the hand-eye term at k sigma along its worst lateral axis).
//
// Go if registration rms <= max_registration_rms_m and
// max_i d_i <= capture_radius_m - margin_m. The hand-eye term is first
// order and conservative: the visually guided approach closes the loop on
// ee_body and removes part of it.
#ifndef VISFORCE_LIBS_COORDINATOR_GO_NO_GO_H_
#define VISFORCE_LIBS_COORDINATOR_GO_NO_GO_H_

#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "absl/status/statusor.h"

namespace visforce::coordinator {

using Matrix6d = Eigen::Matrix<double, 6, 6>;

struct GoNoGoLimits {
  double capture_radius_m = 0.0035;  // paper: Ø7 mm pin holes
  double margin_m = 0.001;
  double max_registration_rms_m = 0.0015;
  double k_sigma = 3;
};

struct PinInput {
  std::string hole;
  Eigen::Vector3d p_world_pin = Eigen::Vector3d::Zero();  // mount hole
  Eigen::Vector3d e_world = Eigen::Vector3d::Zero();      // matching error
};

struct GoNoGoInput {
  std::vector<PinInput> pins;
  double registration_rms_m = 0;
  Eigen::Isometry3d X_world_base = Eigen::Isometry3d::Identity();
  Matrix6d covariance_world_base = Matrix6d::Zero();
  Eigen::Isometry3d X_tool_eebody = Eigen::Isometry3d::Identity();
  Matrix6d covariance_tool_eebody = Matrix6d::Zero();
  // Tool in base at the target (pin contact).
  Eigen::Isometry3d X_base_tool_target = Eigen::Isometry3d::Identity();
  Eigen::Vector3d insertion_axis_tool = Eigen::Vector3d::UnitZ();
};

struct PinPrediction {
  std::string hole;
  double registration_lateral_m = 0;  // |P e_i|
  double hand_eye_sigma_m = 0;        // sqrt(lambda_max(P Sigma_i P))
  double predicted_m = 0;             // d_i
};

struct GoNoGoResult {
  bool go = false;
  std::vector<PinPrediction> pins;
  double max_predicted_m = 0;
  double allowed_m = 0;  // capture_radius_m - margin_m
  double registration_rms_m = 0;
  double max_registration_rms_m = 0;
  // One line with the numbers: why go, or why not.
  std::string reason;
};

// InvalidArgument for no pins, non-finite inputs, a zero insertion axis,
// limits that are not positive (or a margin not below the radius), or a
// covariance that is not symmetric positive semi-definite.
absl::StatusOr<GoNoGoResult> EvaluateGoNoGo(const GoNoGoInput& input,
                                           const GoNoGoLimits& limits);

}  // namespace visforce::coordinator

#endif  // VISFORCE_LIBS_COORDINATOR_GO_NO_GO_H_
