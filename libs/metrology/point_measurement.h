// One probed point (MeasurePoint): the pose stream in, the point with its
// uncertainty out, once the tip has been still for the dwell time
// (libs/metrology/dwell.h), in world and, with a reference body, in it.
//
// The point's covariance is the sum of
//  - the tracker's noise on the window mean (EstimatePoint, with the
//    batch-means inflation for correlated noise and the hand's drift);
//  - the tip calibration's uncertainty: R Sigma_tip R^T, R the window's mean
//    orientation of probe_body in the result's frame (an error of the
//    calibrated tip moves every point the same way, so it does not average
//    out);
//  - the tracker's systematic error, a covariance in world given by the
//    caller (a camera calibration's residual field, which no amount of
//    averaging shows; rotated into the body for the body-frame point).
#ifndef VISFORCE_LIBS_METROLOGY_POINT_MEASUREMENT_H_
#define VISFORCE_LIBS_METROLOGY_POINT_MEASUREMENT_H_

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "libs/metrology/dwell.h"
#include "libs/metrology/probe_samples.h"

namespace visforce::metrology {

// The probe tip calibration in use.
struct ProbeTipModel {
  std::string calibration_id;  // e.g. "probe_tip-000003"
  std::string probe_body;
  Eigen::Vector3d p_probebody_tip = Eigen::Vector3d::Zero();  // m
  Eigen::Matrix3d covariance_probebody = Eigen::Matrix3d::Zero();  // m^2
};

// Covariance (m^2, probe_body) of a least-squares pivot tip from the poses
// it was solved from: the sandwich N^-1 (sum A_i^T S A_i) N^-1 with
// A_i = [R_i  -I] and S the covariance of the residuals
// e_i = R_i p_tip + t_i - p_pivot (n - 2 degrees of freedom per axis),
// times `variance_factor` for residuals correlated from frame to frame
// (LongRunVarianceFactor of the tracker's NoiseCorrelation; 1 = white).
// Zero for fewer than 3 poses or a singular system.
Eigen::Matrix3d PivotTipCovariance(
    const std::vector<Eigen::Isometry3d>& X_world_probebody,
    const Eigen::Vector3d& p_probebody_tip,
    const Eigen::Vector3d& p_world_pivot, double variance_factor = 1);

struct PointMeasurementOptions {
  DwellOptions dwell;  // dwell.in_body is set from the reference body
  // Give up (DeadlineExceeded) when the stream's time passes this.
  double timeout_s = 30;
  double lost_timeout_s = 1.0;
  // Before the point, the tip must get this far from `previous` (judged
  // frame); 0 or no previous = no travel needed.
  double min_travel_m = 0;
  Eigen::Matrix3d systematic_covariance_world = Eigen::Matrix3d::Zero();
  // The tracker's frame-to-frame correlation, for the window mean's
  // variance (EstimatePoint).
  NoiseCorrelation noise_correlation;
};

struct EstimatedPoint {
  Eigen::Vector3d position = Eigen::Vector3d::Zero();     // m
  Eigen::Matrix3d covariance = Eigen::Matrix3d::Zero();   // m^2, all terms
  PointEstimate noise;                                    // the window's own
};

struct MeasuredTip {
  EstimatedPoint world;
  std::optional<EstimatedPoint> body;  // with a reference body
  Stillness stillness;
  int64_t last_frame = 0;
  double last_time_s = 0;
  // From the first sample to the point taken, stream seconds.
  double elapsed_s = 0;
};

class PointMeasurement {
 public:
  // `reference_body` empty = world only; `previous` = the last point in
  // the judged frame (world, or the reference body).
  PointMeasurement(const ProbeTipModel& tip, const std::string& reference_body,
                   const PointMeasurementOptions& options,
                   std::optional<Eigen::Vector3d> previous = std::nullopt);

  // True once the point is taken (Result()). Errors: FailedPrecondition
  // when a body is lost (ProbeTipFrames) once the probe has been seen at
  // the point (past the travel from `previous`); DeadlineExceeded when the
  // stream's time passed timeout_s since the first sample (TimedOut()).
  absl::StatusOr<bool> Add(const BodyPose& pose);

  // DeadlineExceeded saying how long, and the stillest window seen:
  // `the tip was not still for 1.0 s within 0.20 mm in 30.0 s: the
  // stillest window drifted 0.85 mm (allowed 0.20 mm + 0.12 mm for the
  // tracker's noise); hold the probe still in the hole` (or that the tip
  // never left the previous point).
  absl::Status TimedOut(double waited_s) const;

  MeasuredTip Result() const;

  int64_t invalid_frames() const { return frames_.invalid_frames(); }

 private:
  EstimatedPoint Estimate(bool in_body) const;

  const ProbeTipModel tip_;
  const bool has_body_;
  PointMeasurementOptions options_;
  ProbeTipFrames frames_;
  DwellDetector dwell_;
  std::optional<double> start_s_;
  double last_time_s_ = 0;
};

}  // namespace visforce::metrology

#endif  // VISFORCE_LIBS_METROLOGY_POINT_MEASUREMENT_H_
