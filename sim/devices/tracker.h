// The optical tracker (OptiTrack Motive), as a pure model: one frame per
// Measure() call, at the caller's pace (the wire emulator calls it at
// frame_rate_hz).
//
// Per body ("ee_body", NatNet id 1, and "probe_body", id 2):
//   true markers   p_world_i = X_world(body) * p_body_i  (CellTruth)
//   measured       p_world_i + b(p_world_i) + n_i, per marker, seeded:
//                  b the calibration's bias field (tracker.bias,
//                  sim/twin_errors.h TrackerBias: smooth in space, constant
//                  in time), n_i ~ N(0, Σ) each frame with
//                  Σ = σ_d² d dᵀ + σ_l² (I − d dᵀ), d the camera depth axis
//                  (the paper's cameras stand on one side: depth is worst);
//                  n_i = w_i + c_i, w_i white with (1 − f) Σ and c_i an AR(1)
//                  per marker with f Σ, c ← ρ c + √(1 − ρ²) N(0, f Σ),
//                  ρ = exp(−1 / (frame_rate_hz · correlation_time_s)),
//                  f = tracker.correlated_fraction (0: all white)
//   hidden         markers listed in an active occlusion interval, or the
//                  whole body while SetBodyHidden(body, true); a body whose
//                  truth is NotFound is hidden too
//   pose           least-squares rigid fit (SVD, libs/registration) of the
//                  layout's visible markers to their measurements; a body
//                  with fewer than 3 visible markers is untracked
//                  (tracking_valid false, pose identity, error 0)
//   error          mean distance of the measured visible markers from the
//                  fitted model (Motive's "mean marker error")
// Frame numbers count Measure() calls from 1; mid_exposure_s is the truth's
// time_s(), transmit_s = mid_exposure_s + latency_s.
//
// Everything here is in our `world` frame (Z up). Motive's Y-up streaming
// is the wire's business: natnet::EncodeFrameOfData maps world -> Motive
// with the CodecOptions up_axis (kYUp unless tracker.z_up), and a
// NatNetClient with the same up_axis maps it back, so the service sees this
// frame's values.
#ifndef VISFORCE_SIM_DEVICES_TRACKER_H_
#define VISFORCE_SIM_DEVICES_TRACKER_H_

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <random>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "sim/cell_truth.h"
#include "sim/scenario.pb.h"
#include "sim/twin_errors.h"

namespace visforce::sim::devices {

inline constexpr int32_t kEeBodyId = 1;
inline constexpr int32_t kProbeBodyId = 2;

// Markers of `body` hidden during [start_s, end_s) of simulated time.
struct Occlusion {
  std::string body;          // "ee_body" or "probe_body"
  std::vector<int> markers;  // indices into the layout; empty = all
  double start_s = 0;
  double end_s = 0;
};

struct TrackedBody {
  std::string name;
  int32_t id = 0;
  bool tracking_valid = false;
  Eigen::Isometry3d X_world_body = Eigen::Isometry3d::Identity();  // fitted
  double mean_marker_error_m = 0;
  int visible_markers = 0;
  // Per layout marker: the measured position (zero when hidden), whether it
  // was seen, and its distance from the fitted model (0 when not fitted).
  std::vector<Eigen::Vector3d> p_world_markers;
  std::vector<bool> marker_visible;
  std::vector<double> marker_residual_m;
};

struct TrackerFrame {
  int32_t frame_number = 0;
  double mid_exposure_s = 0;
  double transmit_s = 0;
  std::vector<TrackedBody> bodies;  // ee_body, probe_body
};

struct BodyModel {
  std::string name;
  int32_t id = 0;
  std::vector<Eigen::Vector3d> p_body_markers;
  double marker_diameter_m = 0;
};

class Tracker {
 public:
  // Checks: depth axis non-zero (normalized), stddevs >= 0, frame_rate_hz
  // in [30, 1000], latency_s >= 0 (all finite); each layout has >= 3 finite
  // markers that are not collinear.
  static absl::StatusOr<Tracker> Create(const TrackerModel& model,
                                        const MarkerLayout& ee_body_markers,
                                        const MarkerLayout& probe_body_markers,
                                        uint64_t seed);
  static absl::StatusOr<Tracker> FromScenario(const Scenario& scenario);

  TrackerFrame Measure(const CellTruth& truth);

  // The per-marker noise draw alone (for tests and for anyone wanting the
  // marker noise without a truth).
  Eigen::Vector3d MarkerNoise();

  // InvalidArgument for an unknown body, a marker index outside the layout
  // or end_s < start_s.
  absl::Status AddOcclusion(const Occlusion& occlusion);
  void ClearOcclusions() { occlusions_.clear(); }
  // An open-ended dropout of a whole body (fault injection).
  absl::Status SetBodyHidden(const std::string& body, bool hidden);

  const std::vector<BodyModel>& bodies() const { return bodies_; }
  const Eigen::Vector3d& depth_axis_world() const { return depth_; }
  double frame_rate_hz() const { return frame_rate_hz_; }
  double latency_s() const { return latency_s_; }
  bool z_up() const { return z_up_; }
  // Σ of one marker's noise in one frame (white + correlated, without the
  // bias), world, m².
  Eigen::Matrix3d MarkerCovariance() const;
  // The bias field (empty without tracker.bias): what a marker measured at
  // p_world is off by, on top of the noise. The twin's truth.
  const TrackerBias& bias() const { return bias_; }
  double correlated_fraction() const { return correlated_fraction_; }
  // Frame-to-frame correlation coefficient of the correlated part.
  double correlation_rho() const { return rho_; }

 private:
  Tracker(const TrackerModel& model, const Eigen::Vector3d& depth,
          std::vector<BodyModel> bodies, TrackerBias bias, uint64_t seed);
  int BodyIndex(const std::string& name) const;
  TrackedBody MeasureBody(int index, double t_s, const CellTruth& truth);

  Eigen::Vector3d depth_;
  Eigen::Vector3d lateral1_, lateral2_;  // orthonormal, ⟂ depth_
  double depth_stddev_m_;
  double lateral_stddev_m_;
  double frame_rate_hz_;
  double latency_s_;
  bool z_up_;
  std::vector<BodyModel> bodies_;
  std::vector<bool> hidden_;
  std::vector<Occlusion> occlusions_;
  int32_t frame_number_ = 0;
  std::mt19937 rng_;
  TrackerBias bias_;
  double correlated_fraction_ = 0;
  double rho_ = 0;
  // The correlated part c_i of every marker, per body, world, m.
  std::vector<std::vector<Eigen::Vector3d>> correlated_;
};

}  // namespace visforce::sim::devices

#endif  // VISFORCE_SIM_DEVICES_TRACKER_H_
