#include "libs/metrology/point_measurement.h"

#include <algorithm>

#include <Eigen/LU>
#include <cmath>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "libs/geometry/rotation.h"

namespace visforce::metrology {
namespace {

constexpr double kMm = 1e-3;

PointMeasurementOptions WithFrame(PointMeasurementOptions options,
                                  bool in_body) {
  options.dwell.in_body = in_body;
  return options;
}

}  // namespace

Eigen::Matrix3d PivotTipCovariance(
    const std::vector<Eigen::Isometry3d>& X_world_probebody,
    const Eigen::Vector3d& p_probebody_tip,
    const Eigen::Vector3d& p_world_pivot, double variance_factor) {
  const int n = static_cast<int>(X_world_probebody.size());
  if (n < 3) return Eigen::Matrix3d::Zero();
  Eigen::Matrix3d S = Eigen::Matrix3d::Zero();
  Eigen::Matrix<double, 6, 6> N = Eigen::Matrix<double, 6, 6>::Zero();
  for (const Eigen::Isometry3d& X : X_world_probebody) {
    const Eigen::Vector3d e = X * p_probebody_tip - p_world_pivot;
    S += e * e.transpose();
    Eigen::Matrix<double, 3, 6> A;
    A << X.linear(), -Eigen::Matrix3d::Identity();
    N += A.transpose() * A;
  }
  S *= std::max(1.0, variance_factor) / (n - 2);
  Eigen::Matrix<double, 6, 6> B = Eigen::Matrix<double, 6, 6>::Zero();
  for (const Eigen::Isometry3d& X : X_world_probebody) {
    Eigen::Matrix<double, 3, 6> A;
    A << X.linear(), -Eigen::Matrix3d::Identity();
    B += A.transpose() * S * A;
  }
  const Eigen::FullPivLU<Eigen::Matrix<double, 6, 6>> lu(N);
  if (!lu.isInvertible()) return Eigen::Matrix3d::Zero();
  const Eigen::Matrix<double, 6, 6> N_inv = lu.inverse();
  const Eigen::Matrix<double, 6, 6> cov = N_inv * B * N_inv;
  return cov.topLeftCorner<3, 3>();
}

PointMeasurement::PointMeasurement(const ProbeTipModel& tip,
                                   const std::string& reference_body,
                                   const PointMeasurementOptions& options,
                                   std::optional<Eigen::Vector3d> previous)
    : tip_(tip),
      has_body_(!reference_body.empty()),
      options_(WithFrame(options, !reference_body.empty())),
      frames_(tip.probe_body, tip.p_probebody_tip, reference_body,
              options.lost_timeout_s),
      dwell_(options_.dwell) {
  if (previous.has_value() && options_.min_travel_m > 0) {
    dwell_.RequireTravelFrom(*previous, options_.min_travel_m);
  }
}

absl::StatusOr<bool> PointMeasurement::Add(const BodyPose& pose) {
  if (dwell_.settled()) return true;
  if (!start_s_.has_value()) start_s_ = pose.time_s;
  last_time_s_ = pose.time_s;
  absl::StatusOr<FrameEvent> event = frames_.Add(pose);
  if (!event.ok()) return event.status();
  if (event->kind == FrameEvent::kInvalid) dwell_.Restart();
  if (event->kind == FrameEvent::kTip) {
    if (dwell_.Add(event->tip)) return true;
    // The probe is at the point (it has left the previous one): from now
    // on, losing it is an error.
    if (dwell_.first_time_s().has_value()) frames_.Arm();
  }
  const double waited = pose.time_s - *start_s_;
  if (waited > options_.timeout_s) return TimedOut(waited);
  return false;
}

absl::Status PointMeasurement::TimedOut(double waited_s) const {
  const DwellOptions& d = options_.dwell;
  const std::string asked = absl::StrFormat(
      "the tip was not still for %.1f s within %.2f mm in %.1f s", d.dwell_s,
      d.radius_m / kMm, waited_s);
  if (!dwell_.travelled()) {
    return absl::DeadlineExceededError(absl::StrFormat(
        "%s: it never left the previous point (by more than %.0f mm); move "
        "the probe to the next point",
        asked, options_.min_travel_m / kMm));
  }
  if (!dwell_.best().has_value()) {
    return absl::DeadlineExceededError(absl::StrCat(
        asked, ": no unbroken ", absl::StrFormat("%.1f", d.dwell_s),
        " s of tracked frames (", frames_.invalid_frames(),
        " frames without the probe or the body); keep the markers in view"));
  }
  const Stillness& s = *dwell_.best();
  return absl::DeadlineExceededError(absl::StrFormat(
      "%s: the stillest window drifted %.2f mm (allowed %.2f mm + %.2f mm for "
      "the tracker's noise); hold the probe still in the hole",
      asked, s.drift_m / kMm, d.radius_m / kMm, (s.allowance_m - d.radius_m) / kMm));
}

EstimatedPoint PointMeasurement::Estimate(bool in_body) const {
  std::vector<Eigen::Vector3d> points;
  points.reserve(dwell_.window().size());
  Eigen::Matrix3d R_sum = Eigen::Matrix3d::Zero();      // frame <- probe_body
  Eigen::Matrix3d R_body_sum = Eigen::Matrix3d::Zero();  // world <- body
  for (const ProbeTip& tip : dwell_.window()) {
    points.push_back(in_body ? tip.p_body_tip : tip.p_world_tip);
    const Eigen::Matrix3d R_world_probebody = tip.X_world_probebody.linear();
    R_sum += in_body ? Eigen::Matrix3d(tip.X_world_body.linear().transpose() *
                                       R_world_probebody)
                     : R_world_probebody;
    R_body_sum += tip.X_world_body.linear();
  }
  EstimatedPoint out;
  const auto& window = dwell_.window();
  const double dt_s =
      window.size() < 2 ? 0
                        : (window.back().time_s - window.front().time_s) /
                              (window.size() - 1);
  out.noise = EstimatePoint(points, options_.dwell.blocks,
                            options_.noise_correlation, dt_s);
  out.position = out.noise.mean;
  const Eigen::Matrix3d R = geometry::ProjectToSO3(R_sum);
  out.covariance = out.noise.covariance +
                   R * tip_.covariance_probebody * R.transpose();
  if (in_body) {
    const Eigen::Matrix3d R_world_body = geometry::ProjectToSO3(R_body_sum);
    out.covariance += R_world_body.transpose() *
                      options_.systematic_covariance_world * R_world_body;
  } else {
    out.covariance += options_.systematic_covariance_world;
  }
  return out;
}

MeasuredTip PointMeasurement::Result() const {
  MeasuredTip r;
  if (!dwell_.settled()) return r;
  r.world = Estimate(false);
  if (has_body_) r.body = Estimate(true);
  r.stillness = dwell_.last();
  r.last_frame = dwell_.window().back().frame;
  r.last_time_s = dwell_.window().back().time_s;
  r.elapsed_s = last_time_s_ - start_s_.value_or(last_time_s_);
  return r;
}

}  // namespace visforce::metrology
