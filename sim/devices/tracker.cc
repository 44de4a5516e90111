#include "sim/devices/tracker.h"

#include <cmath>
#include <utility>

#include "absl/strings/str_cat.h"
#include "libs/geometry/proto_conversions.h"
#include "libs/registration/registration.h"
#include "sim/devices/seeding.h"
#include "sim/scenario_loader.h"

namespace visforce::sim::devices {
namespace {

absl::StatusOr<BodyModel> MakeBody(const MarkerLayout& layout,
                                   const std::string& name, int32_t id) {
  BodyModel body;
  body.name = name;
  body.id = id;
  body.marker_diameter_m = layout.marker_diameter_m();
  for (int i = 0; i < layout.markers_size(); ++i) {
    absl::StatusOr<Eigen::Vector3d> p = geometry::FromProto(
        layout.markers(i), absl::StrCat(name, " markers[", i, "]"));
    if (!p.ok()) return p.status();
    body.p_body_markers.push_back(*p);
  }
  if (body.p_body_markers.size() < 3) {
    return absl::InvalidArgumentError(
        absl::StrCat(name, " has ", body.p_body_markers.size(),
                     " markers; a rigid body needs at least 3"));
  }
  // The layout must fix a pose by itself (not collinear / coincident).
  absl::StatusOr<registration::RegistrationResult> self =
      registration::RegisterPointSets(body.p_body_markers, body.p_body_markers);
  if (!self.ok()) {
    return absl::InvalidArgumentError(absl::StrCat(
        name,
        " marker layout cannot define a pose: ", self.status().message()));
  }
  if (!std::isfinite(body.marker_diameter_m) || body.marker_diameter_m < 0) {
    return absl::InvalidArgumentError(absl::StrCat(
        name, " marker_diameter_m must be >= 0, got ", body.marker_diameter_m));
  }
  return body;
}

}  // namespace

absl::StatusOr<Tracker> Tracker::Create(const TrackerModel& model,
                                        const MarkerLayout& ee_body_markers,
                                        const MarkerLayout& probe_body_markers,
                                        uint64_t seed) {
  absl::StatusOr<Eigen::Vector3d> depth =
      geometry::FromProto(model.depth_axis_world(), "tracker.depth_axis_world");
  if (!depth.ok()) return depth.status();
  if (!(depth->norm() > 1e-9)) {
    return absl::InvalidArgumentError(
        "tracker.depth_axis_world is zero; give the camera depth direction in "
        "world (e.g. 0, 1, 0)");
  }
  for (const auto& [v, field] :
       {std::pair{model.depth_stddev_m(), "depth_stddev_m"},
        std::pair{model.lateral_stddev_m(), "lateral_stddev_m"},
        std::pair{model.latency_s(), "latency_s"}}) {
    if (!std::isfinite(v) || v < 0) {
      return absl::InvalidArgumentError(
          absl::StrCat("tracker.", field, " must be finite and >= 0, got ", v));
    }
  }
  if (!std::isfinite(model.frame_rate_hz()) || model.frame_rate_hz() < 30 ||
      model.frame_rate_hz() > 1000) {
    return absl::InvalidArgumentError(
        absl::StrCat("tracker.frame_rate_hz must be in [30, 1000] (Motive "
                     "streams 120-360 Hz), got ",
                     model.frame_rate_hz()));
  }
  if (absl::Status s = ValidateTrackerErrors(model); !s.ok()) return s;
  absl::StatusOr<TrackerBias> bias =
      TrackerBias::Draw(model.bias(), *depth, seed);
  if (!bias.ok()) return bias.status();
  std::vector<BodyModel> bodies;
  absl::StatusOr<BodyModel> ee =
      MakeBody(ee_body_markers, "ee_body", kEeBodyId);
  if (!ee.ok()) return ee.status();
  bodies.push_back(*std::move(ee));
  absl::StatusOr<BodyModel> probe =
      MakeBody(probe_body_markers, "probe_body", kProbeBodyId);
  if (!probe.ok()) return probe.status();
  bodies.push_back(*std::move(probe));
  return Tracker(model, depth->normalized(), std::move(bodies),
                 *std::move(bias), seed);
}

absl::StatusOr<Tracker> Tracker::FromScenario(const Scenario& scenario) {
  return Create(scenario.tracker(), scenario.ee_body_markers(),
                scenario.probe().markers(), scenario.seed());
}

Tracker::Tracker(const TrackerModel& model, const Eigen::Vector3d& depth,
                 std::vector<BodyModel> bodies, TrackerBias bias,
                 uint64_t seed)
    : depth_(depth),
      depth_stddev_m_(model.depth_stddev_m()),
      lateral_stddev_m_(model.lateral_stddev_m()),
      frame_rate_hz_(model.frame_rate_hz()),
      latency_s_(model.latency_s()),
      z_up_(model.z_up()),
      bodies_(std::move(bodies)),
      hidden_(bodies_.size(), false),
      rng_(MakeDeviceRng(seed, kTrackerStream)),
      bias_(std::move(bias)),
      correlated_fraction_(model.correlated_fraction()) {
  // Any orthonormal pair across the depth axis: the lateral noise is
  // isotropic in that plane.
  const Eigen::Vector3d seed_axis = std::abs(depth_.x()) < 0.9
                                        ? Eigen::Vector3d::UnitX()
                                        : Eigen::Vector3d::UnitY();
  lateral1_ = depth_.cross(seed_axis).normalized();
  lateral2_ = depth_.cross(lateral1_);
  if (correlated_fraction_ > 0) {
    rho_ = std::exp(-1.0 / (frame_rate_hz_ * model.correlation_time_s()));
    // Start stationary: each c_i already has its variance f Σ.
    const double scale = std::sqrt(correlated_fraction_);
    for (const BodyModel& b : bodies_) {
      std::vector<Eigen::Vector3d> c;
      for (size_t i = 0; i < b.p_body_markers.size(); ++i) {
        c.push_back(scale * MarkerNoise());
      }
      correlated_.push_back(std::move(c));
    }
  }
}

Eigen::Matrix3d Tracker::MarkerCovariance() const {
  const Eigen::Matrix3d ddT = depth_ * depth_.transpose();
  return depth_stddev_m_ * depth_stddev_m_ * ddT +
         lateral_stddev_m_ * lateral_stddev_m_ *
             (Eigen::Matrix3d::Identity() - ddT);
}

Eigen::Vector3d Tracker::MarkerNoise() {
  std::normal_distribution<double> n(0.0, 1.0);
  const double a = n(rng_), b = n(rng_), c = n(rng_);
  return depth_stddev_m_ * a * depth_ +
         lateral_stddev_m_ * (b * lateral1_ + c * lateral2_);
}

int Tracker::BodyIndex(const std::string& name) const {
  for (size_t i = 0; i < bodies_.size(); ++i) {
    if (bodies_[i].name == name) return static_cast<int>(i);
  }
  return -1;
}

absl::Status Tracker::AddOcclusion(const Occlusion& o) {
  const int b = BodyIndex(o.body);
  if (b < 0) {
    return absl::InvalidArgumentError(absl::StrCat(
        "occlusion of unknown body \"", o.body, "\" (ee_body or probe_body)"));
  }
  for (int m : o.markers) {
    if (m < 0 || m >= static_cast<int>(bodies_[b].p_body_markers.size())) {
      return absl::InvalidArgumentError(absl::StrCat(
          "occlusion of ", o.body, " marker ", m, ": the layout has ",
          bodies_[b].p_body_markers.size(), " markers"));
    }
  }
  if (!std::isfinite(o.start_s) || !std::isfinite(o.end_s) ||
      o.end_s < o.start_s) {
    return absl::InvalidArgumentError(
        absl::StrCat("occlusion of ", o.body, ": interval [", o.start_s, ", ",
                     o.end_s, ") is empty or not finite"));
  }
  occlusions_.push_back(o);
  return absl::OkStatus();
}

absl::Status Tracker::SetBodyHidden(const std::string& body, bool hidden) {
  const int b = BodyIndex(body);
  if (b < 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("unknown body \"", body, "\" (ee_body or probe_body)"));
  }
  hidden_[b] = hidden;
  return absl::OkStatus();
}

TrackedBody Tracker::MeasureBody(int index, double t_s,
                                 const CellTruth& truth) {
  const BodyModel& model = bodies_[index];
  const size_t n = model.p_body_markers.size();
  TrackedBody out;
  out.name = model.name;
  out.id = model.id;
  out.p_world_markers.assign(n, Eigen::Vector3d::Zero());
  out.marker_visible.assign(n, !hidden_[index]);
  out.marker_residual_m.assign(n, 0.0);
  for (const Occlusion& o : occlusions_) {
    if (o.body != model.name || t_s < o.start_s || t_s >= o.end_s) continue;
    if (o.markers.empty()) {
      out.marker_visible.assign(n, false);
    } else {
      for (int m : o.markers) out.marker_visible[m] = false;
    }
  }
  absl::StatusOr<Eigen::Isometry3d> X_world_body = truth.X_world(model.name);
  if (!X_world_body.ok()) out.marker_visible.assign(n, false);

  registration::PointList p_body, p_measured;
  std::vector<size_t> visible;
  const double white_scale = std::sqrt(1 - correlated_fraction_);
  const double innovation_scale =
      std::sqrt((1 - rho_ * rho_) * correlated_fraction_);
  for (size_t i = 0; i < n; ++i) {
    // Draw the noise of every marker, seen or not, so an occlusion does not
    // shift the noise of later frames.
    Eigen::Vector3d noise = MarkerNoise();
    if (correlated_fraction_ > 0) {
      Eigen::Vector3d& c = correlated_[index][i];
      c = rho_ * c + innovation_scale * MarkerNoise();
      noise = white_scale * noise + c;
    }
    if (!out.marker_visible[i]) continue;
    const Eigen::Vector3d p_true = *X_world_body * model.p_body_markers[i];
    out.p_world_markers[i] =
        p_true + (bias_.empty() ? Eigen::Vector3d::Zero() : bias_.At(p_true)) +
        noise;
    p_body.push_back(model.p_body_markers[i]);
    p_measured.push_back(out.p_world_markers[i]);
    visible.push_back(i);
  }
  out.visible_markers = static_cast<int>(visible.size());
  if (visible.size() < 3) return out;
  absl::StatusOr<registration::RegistrationResult> fit =
      registration::RegisterPointSets(p_body, p_measured);
  if (!fit.ok()) return out;  // e.g. the visible ones are collinear
  out.tracking_valid = true;
  out.X_world_body = fit->motion_world;
  double sum = 0;
  for (size_t k = 0; k < visible.size(); ++k) {
    const double r = (fit->motion_world * p_body[k] - p_measured[k]).norm();
    out.marker_residual_m[visible[k]] = r;
    sum += r;
  }
  out.mean_marker_error_m = sum / static_cast<double>(visible.size());
  return out;
}

TrackerFrame Tracker::Measure(const CellTruth& truth) {
  TrackerFrame frame;
  frame.frame_number = ++frame_number_;
  frame.mid_exposure_s = truth.time_s();
  frame.transmit_s = frame.mid_exposure_s + latency_s_;
  for (size_t b = 0; b < bodies_.size(); ++b) {
    frame.bodies.push_back(
        MeasureBody(static_cast<int>(b), frame.mid_exposure_s, truth));
  }
  return frame;
}

}  // namespace visforce::sim::devices
