#include "sim/scenario_loader.h"

#include <Eigen/SVD>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <map>
#include <set>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/strip.h"
#include "libs/geometry/proto_conversions.h"
#include "libs/kinematics/kr210.h"
#include "libs/service_kit/config.h"
#include "libs/service_kit/request_limits.h"

namespace visforce::sim {
namespace {

using absl::StrCat;
using absl::StrFormat;

absl::Status Bad(absl::string_view field, absl::string_view why) {
  return absl::InvalidArgumentError(StrCat(field, ": ", why));
}

// Comparisons are written so that NaN fails them.
absl::Status Positive(double v, absl::string_view field) {
  if (v > 0 && std::isfinite(v)) return absl::OkStatus();
  return Bad(field, StrFormat("must be > 0 (got %g)", v));
}

absl::Status NonNegative(double v, absl::string_view field) {
  if (v >= 0 && std::isfinite(v)) return absl::OkStatus();
  return Bad(field, StrFormat("must be >= 0 (got %g)", v));
}

absl::Status InRange(double v, double lo, double hi, absl::string_view field,
                     absl::string_view unit) {
  if (v >= lo && v <= hi) return absl::OkStatus();
  return Bad(field,
             StrFormat("must be in [%g, %g] %s (got %g)", lo, hi, unit, v));
}

absl::Status PositiveVector(const v1::Vector3& v, absl::string_view field) {
  if (auto s = Positive(v.x(), StrCat(field, ".x")); !s.ok()) return s;
  if (auto s = Positive(v.y(), StrCat(field, ".y")); !s.ok()) return s;
  return Positive(v.z(), StrCat(field, ".z"));
}

absl::StatusOr<Eigen::Isometry3d> RequiredPose(const v1::Pose& pose,
                                               bool has_pose,
                                               absl::string_view field,
                                               absl::string_view parent,
                                               absl::string_view child) {
  if (!has_pose) {
    return Bad(field,
               StrCat("not set (the pose of ", child, " in ", parent, ")"));
  }
  return geometry::FromProto(pose, field, parent, child);
}

absl::StatusOr<Eigen::Isometry3d> OptionalPose(const v1::Pose& pose,
                                               bool has_pose,
                                               absl::string_view field,
                                               absl::string_view parent,
                                               absl::string_view child) {
  if (!has_pose) return Eigen::Isometry3d::Identity();
  return geometry::FromProto(pose, field, parent, child);
}

absl::Status ValidateMarkers(const MarkerLayout& layout,
                             absl::string_view field) {
  const int n = layout.markers_size();
  if (n < 3) {
    return Bad(StrCat(field, ".markers"),
               StrFormat("needs at least 3 markers (got %d)", n));
  }
  if (auto s = Positive(layout.marker_diameter_m(),
                        StrCat(field, ".marker_diameter_m"));
      !s.ok()) {
    return s;
  }
  std::vector<Eigen::Vector3d> p;
  for (int i = 0; i < n; ++i) {
    auto v = geometry::FromProto(layout.markers(i),
                                 StrCat(field, ".markers[", i, "]"));
    if (!v.ok()) return v.status();
    p.push_back(*v);
  }
  struct PairDistance {
    int i, j;
    double d;
  };
  std::vector<PairDistance> pairs;
  for (int i = 0; i < n; ++i) {
    for (int j = i + 1; j < n; ++j) {
      const double d = (p[i] - p[j]).norm();
      if (d < layout.marker_diameter_m()) {
        return Bad(StrCat(field, ".markers"),
                   StrFormat("markers %d and %d are %.1f mm apart, less than "
                             "the ball diameter %.1f mm",
                             i, j, d * 1e3, layout.marker_diameter_m() * 1e3));
      }
      pairs.push_back({i, j, d});
    }
  }
  for (size_t a = 0; a < pairs.size(); ++a) {
    for (size_t b = a + 1; b < pairs.size(); ++b) {
      const double diff = std::abs(pairs[a].d - pairs[b].d);
      if (diff < kMinMarkerDistanceDifferenceM) {
        return Bad(
            StrCat(field, ".markers"),
            StrFormat("the distances of markers %d-%d (%.1f mm) and %d-%d "
                      "(%.1f mm) differ by %.1f mm, less than %.1f mm: the "
                      "tracker could not tell them apart",
                      pairs[a].i, pairs[a].j, pairs[a].d * 1e3, pairs[b].i,
                      pairs[b].j, pairs[b].d * 1e3, diff * 1e3,
                      kMinMarkerDistanceDifferenceM * 1e3));
      }
    }
  }
  // Collinear layouts leave the rotation about their line undefined.
  const PairDistance* far = &pairs[0];
  for (const auto& pd : pairs) {
    if (pd.d > far->d) far = &pd;
  }
  const Eigen::Vector3d u = (p[far->j] - p[far->i]).normalized();
  double off_line = 0;
  for (int k = 0; k < n; ++k) {
    const Eigen::Vector3d r = p[k] - p[far->i];
    off_line = std::max(off_line, (r - r.dot(u) * u).norm());
  }
  if (off_line < kMinMarkerLineDistanceM) {
    return Bad(StrCat(field, ".markers"),
               StrFormat("all markers lie within %.1f mm of one line (need "
                         "one at least %.0f mm off it)",
                         off_line * 1e3, kMinMarkerLineDistanceM * 1e3));
  }
  return absl::OkStatus();
}

// Holes of one side (workpiece or mount): named, unique, on a face of size
// `face` (x, y), diameter > 0.
absl::Status ValidateHoles(
    const google::protobuf::RepeatedPtrField<Hole>& holes,
    const v1::Vector3& face, absl::string_view field) {
  std::set<std::string> names;
  for (int i = 0; i < holes.size(); ++i) {
    const Hole& h = holes.Get(i);
    const std::string f = StrCat(field, "[", i, "]");
    if (h.name().empty()) return Bad(StrCat(f, ".name"), "is empty");
    const std::string fn = StrCat(f, " (", h.name(), ")");
    if (!names.insert(h.name()).second) {
      return Bad(StrCat(fn, ".name"), "is used by an earlier hole");
    }
    if (auto s = Positive(h.diameter_m(), StrCat(fn, ".diameter_m")); !s.ok()) {
      return s;
    }
    auto p = geometry::FromProto(h.position(), StrCat(fn, ".position"));
    if (!p.ok()) return p.status();
    if (std::abs(p->z()) > 1e-6) {
      return Bad(StrCat(fn, ".position.z"),
                 StrFormat("holes lie on the face (z = 0), got %g m", p->z()));
    }
    const double r = h.diameter_m() / 2;
    if (std::abs(p->x()) + r > face.x() / 2 ||
        std::abs(p->y()) + r > face.y() / 2) {
      return Bad(StrCat(fn, ".position"),
                 StrFormat("the hole (%.1f, %.1f) mm, diameter %.1f mm, is "
                           "not inside the %.0f x %.0f mm face",
                           p->x() * 1e3, p->y() * 1e3, h.diameter_m() * 1e3,
                           face.x() * 1e3, face.y() * 1e3));
    }
  }
  return absl::OkStatus();
}

absl::Status ValidateWorkpiece(const Workpiece& w) {
  if (auto s = Positive(w.mass_kg(), "workpiece.mass_kg"); !s.ok()) return s;
  if (auto s = PositiveVector(w.size_m(), "workpiece.size_m"); !s.ok()) {
    return s;
  }
  if (auto s =
          geometry::FromProto(w.p_workpiece_com(), "workpiece.p_workpiece_com");
      !s.ok()) {
    return s.status();
  }
  if (w.holes().empty()) return Bad("workpiece.holes", "no holes");
  if (auto s = ValidateHoles(w.holes(), w.size_m(), "workpiece.holes");
      !s.ok()) {
    return s;
  }
  if (auto s = OptionalPose(w.x_tool_workpiece(), w.has_x_tool_workpiece(),
                            "workpiece.X_tool_workpiece", "tool", "workpiece");
      !s.ok()) {
    return s.status();
  }
  return ValidateGraspError(w.grasp());
}

absl::Status ValidateMount(const Mount& m, const Workpiece& w) {
  if (auto s = RequiredPose(m.x_world_mount(), m.has_x_world_mount(),
                            "mount.X_world_mount", "world", "mount");
      !s.ok()) {
    return s.status();
  }
  if (auto s = PositiveVector(m.size_m(), "mount.size_m"); !s.ok()) return s;
  if (auto s = ValidateHoles(m.holes(), m.size_m(), "mount.holes"); !s.ok()) {
    return s;
  }
  // Pairing by name, both ways.
  std::map<std::string, const Hole*> wp_holes, mount_holes;
  for (const Hole& h : w.holes()) wp_holes[h.name()] = &h;
  for (const Hole& h : m.holes()) mount_holes[h.name()] = &h;
  for (const Hole& h : w.holes()) {
    if (!mount_holes.count(h.name())) {
      return Bad("workpiece.holes",
                 StrCat("hole \"", h.name(),
                        "\" has no mount hole of that name (holes pair up by "
                        "name)"));
    }
  }
  for (const Hole& h : m.holes()) {
    if (!wp_holes.count(h.name())) {
      return Bad("mount.holes",
                 StrCat("hole \"", h.name(),
                        "\" has no workpiece hole of that name (holes pair up "
                        "by name)"));
    }
  }
  std::set<std::string> pinned;
  for (int i = 0; i < m.pins_size(); ++i) {
    const Pin& pin = m.pins(i);
    const std::string f = StrCat("mount.pins[", i, "]");
    if (pin.hole().empty()) return Bad(StrCat(f, ".hole"), "is empty");
    auto it = mount_holes.find(pin.hole());
    if (it == mount_holes.end()) {
      return Bad(StrCat(f, ".hole"),
                 StrCat("\"", pin.hole(), "\" is not a mount hole"));
    }
    if (!pinned.insert(pin.hole()).second) {
      return Bad(StrCat(f, ".hole"),
                 StrCat("\"", pin.hole(), "\" already carries a pin"));
    }
    if (auto s = Positive(pin.diameter_m(), StrCat(f, ".diameter_m"));
        !s.ok()) {
      return s;
    }
    const double wp_d = wp_holes[pin.hole()]->diameter_m();
    if (pin.diameter_m() > wp_d) {
      return Bad(StrCat(f, ".diameter_m"),
                 StrFormat("the pin (%.2f mm) is wider than workpiece hole "
                           "%s (%.2f mm)",
                           pin.diameter_m() * 1e3, pin.hole(), wp_d * 1e3));
    }
    if (auto s = Positive(pin.shank_length_m(), StrCat(f, ".shank_length_m"));
        !s.ok()) {
      return s;
    }
    if (auto s =
            NonNegative(pin.lead_in_length_m(), StrCat(f, ".lead_in_length_m"));
        !s.ok()) {
      return s;
    }
    if (!(pin.tip_diameter_m() >= 0 &&
          pin.tip_diameter_m() < pin.diameter_m())) {
      return Bad(StrCat(f, ".tip_diameter_m"),
                 StrFormat("must be in [0, diameter %g) m (got %g)",
                           pin.diameter_m(), pin.tip_diameter_m()));
    }
  }
  return absl::OkStatus();
}

absl::Status ValidateTracker(const TrackerModel& t) {
  auto axis =
      geometry::FromProto(t.depth_axis_world(), "tracker.depth_axis_world");
  if (!axis.ok()) return axis.status();
  if (std::abs(axis->norm() - 1) > 1e-6) {
    return Bad("tracker.depth_axis_world",
               StrFormat("must be a unit vector (norm %g)", axis->norm()));
  }
  if (auto s = NonNegative(t.depth_stddev_m(), "tracker.depth_stddev_m");
      !s.ok()) {
    return s;
  }
  if (auto s = NonNegative(t.lateral_stddev_m(), "tracker.lateral_stddev_m");
      !s.ok()) {
    return s;
  }
  if (auto s =
          InRange(t.frame_rate_hz(), 120, 360, "tracker.frame_rate_hz", "Hz");
      !s.ok()) {
    return s;
  }
  if (auto s = NonNegative(t.latency_s(), "tracker.latency_s"); !s.ok()) {
    return s;
  }
  return ValidateTrackerErrors(t);
}

absl::Status ValidateSensor(const SensorModel& s) {
  if (auto st = OptionalPose(s.x_flange_sensor(), s.has_x_flange_sensor(),
                             "sensor.X_flange_sensor", "flange", "sensor");
      !st.ok()) {
    return st.status();
  }
  if (auto st = geometry::FromProto(s.bias(), "sensor.bias", "sensor");
      !st.ok()) {
    return st.status();
  }
  if (auto st = NonNegative(s.force_stddev_n(), "sensor.force_stddev_n");
      !st.ok()) {
    return st;
  }
  if (auto st = NonNegative(s.torque_stddev_nm(), "sensor.torque_stddev_nm");
      !st.ok()) {
    return st;
  }
  if (!(s.rate_hz() >= 1000 && std::isfinite(s.rate_hz()))) {
    return Bad("sensor.rate_hz",
               StrFormat("must be >= 1000 Hz (got %g)", s.rate_hz()));
  }
  if (auto st = Positive(s.counts_per_force(), "sensor.counts_per_force");
      !st.ok()) {
    return st;
  }
  return Positive(s.counts_per_torque(), "sensor.counts_per_torque");
}

absl::Status ValidateRobot(const RobotModel& r) {
  auto q = geometry::FromProto(r.initial_joints(), "robot.initial_joints");
  if (!q.ok()) return q.status();
  auto kin = kinematics::Kr210Kinematics::Create();
  if (!kin.ok()) return kin.status();
  if (auto s = kin->CheckJointLimits(*q); !s.ok()) {
    return Bad("robot.initial_joints", s.message());
  }
  if (auto s = NonNegative(r.joint_stddev_rad(), "robot.joint_stddev_rad");
      !s.ok()) {
    return s;
  }
  if (auto s =
          NonNegative(r.servo_time_constant_s(), "robot.servo_time_constant_s");
      !s.ok()) {
    return s;
  }
  if (!(r.rsi_cycle_s() > 0 && r.rsi_cycle_s() <= 0.1)) {
    return Bad("robot.rsi_cycle_s",
               StrFormat("must be in (0, 0.1] s (got %g)", r.rsi_cycle_s()));
  }
  if (r.max_late_replies() < 1) {
    return Bad("robot.max_late_replies", "must be >= 1");
  }
  if (auto s = OptionalPose(r.x_flange_tool(), r.has_x_flange_tool(),
                            "robot.X_flange_tool", "flange", "tool");
      !s.ok()) {
    return s.status();
  }
  return ValidateRobotAccuracy(r.accuracy());
}

absl::Status PrefixError(const absl::Status& s, absl::string_view name) {
  if (s.ok()) return s;
  return absl::Status(s.code(), StrCat(name, ": ", s.message()));
}

}  // namespace

absl::Status ValidateRobotAccuracy(const RobotAccuracy& a) {
  for (const auto& [v, field] :
       {std::pair{a.link_length_stddev_m(), "link_length_stddev_m"},
        std::pair{a.joint_zero_stddev_rad(), "joint_zero_stddev_rad"},
        std::pair{a.repeatability_stddev_rad(), "repeatability_stddev_rad"},
        std::pair{a.repeatability_min_travel_rad(),
                  "repeatability_min_travel_rad"},
        std::pair{a.repeatability_max_travel_rad(),
                  "repeatability_max_travel_rad"}}) {
    if (auto s = NonNegative(v, StrCat("robot.accuracy.", field)); !s.ok()) {
      return s;
    }
  }
  // A millimetre-class robot: larger offsets are a typo (e.g. degrees
  // given as radians), and would also move the robot off its joint limits.
  if (a.link_length_stddev_m() > 0.01) {
    return Bad("robot.accuracy.link_length_stddev_m",
               StrFormat("must be <= 0.01 m (got %g; a KR210's are "
                         "tenths of a millimetre)",
                         a.link_length_stddev_m()));
  }
  for (const auto& [v, field] :
       {std::pair{a.joint_zero_stddev_rad(), "joint_zero_stddev_rad"},
        std::pair{a.repeatability_stddev_rad(), "repeatability_stddev_rad"}}) {
    if (v > 0.01) {
      return Bad(StrCat("robot.accuracy.", field),
                 StrFormat("must be <= 0.01 rad (got %g; a KR210's are "
                           "hundredths of a degree)",
                           v));
    }
  }
  if (a.repeatability_stddev_rad() > 0 &&
      !(a.repeatability_min_travel_rad() > 0 &&
        a.repeatability_max_travel_rad() >= a.repeatability_min_travel_rad())) {
    return Bad("robot.accuracy.repeatability_min_travel_rad",
               StrFormat("with a repeatability, need 0 < min travel <= max "
                         "travel (got %g, %g rad)",
                         a.repeatability_min_travel_rad(),
                         a.repeatability_max_travel_rad()));
  }
  return absl::OkStatus();
}

absl::Status ValidateGraspError(const GraspError& g) {
  for (const auto& [v, field] :
       {std::pair{g.lateral_stddev_m(), "lateral_stddev_m"},
        std::pair{g.axial_stddev_m(), "axial_stddev_m"},
        std::pair{g.angle_stddev_rad(), "angle_stddev_rad"},
        std::pair{g.max_angle_rad(), "max_angle_rad"}}) {
    if (auto s = NonNegative(v, StrCat("workpiece.grasp.", field)); !s.ok()) {
      return s;
    }
  }
  if (g.lateral_stddev_m() > 0.02 || g.axial_stddev_m() > 0.02) {
    return Bad("workpiece.grasp",
               StrFormat("translation stddevs must be <= 0.02 m (got %g, "
                         "%g; a grasp is off by millimetres)",
                         g.lateral_stddev_m(), g.axial_stddev_m()));
  }
  if (g.angle_stddev_rad() > 0.1 || g.max_angle_rad() > 0.1) {
    return Bad("workpiece.grasp",
               StrFormat("angles must be <= 0.1 rad (got %g, %g; a grasp "
                         "is off by about a degree)",
                         g.angle_stddev_rad(), g.max_angle_rad()));
  }
  return absl::OkStatus();
}

absl::Status ValidateTrackerErrors(const TrackerModel& t) {
  const TrackerBiasField& b = t.bias();
  for (const auto& [v, field] :
       {std::pair{b.depth_rms_m(), "depth_rms_m"},
        std::pair{b.lateral_rms_m(), "lateral_rms_m"},
        std::pair{b.min_wavelength_m(), "min_wavelength_m"},
        std::pair{b.max_wavelength_m(), "max_wavelength_m"}}) {
    if (auto s = NonNegative(v, StrCat("tracker.bias.", field)); !s.ok()) {
      return s;
    }
  }
  if (b.depth_rms_m() > 0.01 || b.lateral_rms_m() > 0.01) {
    return Bad("tracker.bias",
               StrFormat("rms must be <= 0.01 m (got %g, %g; a calibrated "
                         "tracker is off by tenths of a millimetre)",
                         b.depth_rms_m(), b.lateral_rms_m()));
  }
  if (b.components() > kMaxTrackerBiasComponents) {
    return Bad("tracker.bias.components",
               StrFormat("must be in [0, %d] (got %d)", kMaxTrackerBiasComponents,
                         b.components()));
  }
  if ((b.depth_rms_m() > 0 || b.lateral_rms_m() > 0) &&
      !(b.min_wavelength_m() > 0 &&
        b.max_wavelength_m() >= b.min_wavelength_m())) {
    return Bad("tracker.bias.min_wavelength_m",
               StrFormat("with a bias, need 0 < min wavelength <= max "
                         "wavelength (got %g, %g m)",
                         b.min_wavelength_m(), b.max_wavelength_m()));
  }
  if (!(t.correlated_fraction() >= 0 && t.correlated_fraction() < 1)) {
    return Bad("tracker.correlated_fraction",
               StrFormat("must be in [0, 1) (got %g)", t.correlated_fraction()));
  }
  if (auto s = NonNegative(t.correlation_time_s(), "tracker.correlation_time_s");
      !s.ok()) {
    return s;
  }
  if (t.correlated_fraction() > 0 && !(t.correlation_time_s() > 0)) {
    return Bad("tracker.correlation_time_s",
               "must be > 0 when correlated_fraction is (e.g. 0.2 s)");
  }
  return absl::OkStatus();
}

absl::Status ValidateScenario(const Scenario& sc) {
  if (auto s = RequiredPose(sc.x_world_base(), sc.has_x_world_base(),
                            "X_world_base", "world", "base");
      !s.ok()) {
    return s.status();
  }
  if (auto s = RequiredPose(sc.x_tool_eebody(), sc.has_x_tool_eebody(),
                            "X_tool_eebody", "tool", "ee_body");
      !s.ok()) {
    return s.status();
  }
  if (auto s = ValidateMarkers(sc.ee_body_markers(), "ee_body_markers");
      !s.ok()) {
    return s;
  }
  if (auto s = ValidateMarkers(sc.probe().markers(), "probe.markers");
      !s.ok()) {
    return s;
  }
  if (auto s = geometry::FromProto(sc.probe().p_probebody_tip(),
                                   "probe.p_probebody_tip");
      !s.ok()) {
    return s.status();
  }
  if (auto s = Positive(sc.probe().ball_diameter_m(), "probe.ball_diameter_m");
      !s.ok()) {
    return s;
  }
  if (auto s = ValidateWorkpiece(sc.workpiece()); !s.ok()) return s;
  if (auto s = ValidateMount(sc.mount(), sc.workpiece()); !s.ok()) return s;
  auto seated = ComputeSeatedPose(sc);
  if (!seated.ok()) return seated.status();
  if (seated->max_residual_m > kHolePairingToleranceM) {
    size_t worst = 0;
    for (size_t i = 0; i < seated->residual_m.size(); ++i) {
      if (seated->residual_m[i] > seated->residual_m[worst]) worst = i;
    }
    return Bad(
        "mount.holes",
        StrFormat("the workpiece and mount hole layouts do not match: "
                  "seated face to face, hole %s is %.2f mm off its "
                  "mount hole (tolerance %.1f mm)",
                  seated->hole_names[worst], seated->residual_m[worst] * 1e3,
                  kHolePairingToleranceM * 1e3));
  }
  if (auto s = ValidateTracker(sc.tracker()); !s.ok()) return s;
  if (auto s = ValidateSensor(sc.sensor()); !s.ok()) return s;
  if (auto s = ValidateRobot(sc.robot()); !s.ok()) return s;
  if (!(sc.physics_step_s() > 0 && sc.physics_step_s() <= 0.001)) {
    return Bad("physics_step_s", StrFormat("must be in (0, 0.001] s (got %g)",
                                           sc.physics_step_s()));
  }
  if (sc.has_gravity_world()) {
    if (auto s = geometry::FromProto(sc.gravity_world(), "gravity_world");
        !s.ok()) {
      return s.status();
    }
  }
  return absl::OkStatus();
}

absl::StatusOr<Scenario> ParseScenarioText(absl::string_view text,
                                           absl::string_view name, bool json) {
  Scenario scenario;
  if (absl::Status s =
          service_kit::ParseOptionsText(text, name, json, &scenario);
      !s.ok()) {
    return s;
  }
  if (auto s = ValidateScenario(scenario); !s.ok()) return PrefixError(s, name);
  return scenario;
}

absl::StatusOr<Scenario> LoadScenarioFile(const std::string& path) {
  Scenario scenario;
  if (absl::Status s =
          service_kit::LoadOptionsFile(path, &scenario, "scenario");
      !s.ok()) {
    return s;
  }
  if (auto s = ValidateScenario(scenario); !s.ok()) return PrefixError(s, path);
  return scenario;
}

absl::StatusOr<Scenario> LoadScenarioFromDirectory(const std::string& dir,
                                                   const std::string& path,
                                                   size_t max_bytes) {
  namespace fs = std::filesystem;
  std::error_code error;
  const fs::path root = fs::canonical(dir, error);
  if (error) {
    return absl::FailedPreconditionError(
        StrCat("the scenarios directory \"", dir,
               "\" (scenarios_dir) is not there: ", error.message()));
  }
  const std::string shown = StrCat("\"", service_kit::Echo(path), "\"");
  auto outside = [&] {
    return absl::InvalidArgumentError(
        StrCat("path: ", shown, " is outside the scenarios directory ",
               root.string(), "; give the name of a file in it"));
  };
  auto inside = [&](const fs::path& p) {
    const fs::path rel = p.lexically_relative(root);
    return !rel.empty() && *rel.begin() != ".." && rel != ".";
  };
  // Lexically first, so nothing outside is even looked at; then with the
  // symlinks resolved.
  const fs::path wanted =
      (fs::path(path).is_absolute() ? fs::path(path) : root / path)
          .lexically_normal();
  if (path.empty() || !inside(wanted)) return outside();
  const fs::path real = fs::canonical(wanted, error);
  if (error) {
    return absl::NotFoundError(StrCat("path: ", shown,
                                      ": no such scenario in ",
                                      root.string()));
  }
  if (!inside(real)) return outside();
  const fs::file_status status = fs::status(real, error);
  if (error || !fs::is_regular_file(status)) {
    return absl::InvalidArgumentError(
        StrCat("path: ", shown, " is not a regular file"));
  }
  const uintmax_t size = fs::file_size(real, error);
  if (error || size > max_bytes) {
    return absl::InvalidArgumentError(StrCat("path: ", shown, " is ", size,
                                             " bytes; a scenario is at most ",
                                             max_bytes));
  }
  std::ifstream in(real, std::ios::binary);
  std::stringstream text;
  text << in.rdbuf();
  if (!in) {
    return absl::FailedPreconditionError(
        StrCat("path: ", shown, ": cannot read it"));
  }
  const bool json = absl::EndsWith(real.string(), ".json");
  Scenario scenario;
  const std::string name = StrCat("path ", shown);
  if (absl::Status s = service_kit::ParseOptionsText(text.str(), name, json,
                                                     &scenario);
      !s.ok()) {
    // The parser's reason quotes the text ("no field named \"root\""):
    // keep only where.
    absl::string_view where = s.message();
    absl::ConsumePrefix(&where, name);
    absl::ConsumePrefix(&where, ":");
    const size_t reason = where.find(": ");
    const bool has_position =
        !json && reason != absl::string_view::npos &&
        where.substr(0, reason).find_first_not_of("0123456789:") ==
            absl::string_view::npos;
    return absl::InvalidArgumentError(StrCat(
        "path: ", shown, " is not a scenario ",
        json ? "(proto JSON)" : "text proto",
        has_position ? StrCat(" (error at line:column ",
                              where.substr(0, reason), ")")
                     : "",
        "; its content is not shown"));
  }
  if (auto s = ValidateScenario(scenario); !s.ok()) return PrefixError(s, name);
  return scenario;
}

Eigen::Vector3d GravityWorld(const Scenario& scenario) {
  if (!scenario.has_gravity_world()) {
    return Eigen::Vector3d(0, 0, -kStandardGravity);
  }
  const auto& g = scenario.gravity_world();
  return Eigen::Vector3d(g.x(), g.y(), g.z());
}

absl::StatusOr<ScenarioFrames> GetFrames(const Scenario& sc) {
  ScenarioFrames f;
  auto a = RequiredPose(sc.x_world_base(), sc.has_x_world_base(),
                        "X_world_base", "world", "base");
  if (!a.ok()) return a.status();
  f.X_world_base = *a;
  auto b = RequiredPose(sc.x_tool_eebody(), sc.has_x_tool_eebody(),
                        "X_tool_eebody", "tool", "ee_body");
  if (!b.ok()) return b.status();
  f.X_tool_eebody = *b;
  auto c = OptionalPose(sc.workpiece().x_tool_workpiece(),
                        sc.workpiece().has_x_tool_workpiece(),
                        "workpiece.X_tool_workpiece", "tool", "workpiece");
  if (!c.ok()) return c.status();
  f.X_tool_workpiece = *c;
  auto d =
      RequiredPose(sc.mount().x_world_mount(), sc.mount().has_x_world_mount(),
                   "mount.X_world_mount", "world", "mount");
  if (!d.ok()) return d.status();
  f.X_world_mount = *d;
  auto e = OptionalPose(sc.sensor().x_flange_sensor(),
                        sc.sensor().has_x_flange_sensor(),
                        "sensor.X_flange_sensor", "flange", "sensor");
  if (!e.ok()) return e.status();
  f.X_flange_sensor = *e;
  auto g =
      OptionalPose(sc.robot().x_flange_tool(), sc.robot().has_x_flange_tool(),
                   "robot.X_flange_tool", "flange", "tool");
  if (!g.ok()) return g.status();
  f.X_flange_tool = *g;
  return f;
}

absl::StatusOr<SeatedPose> ComputeSeatedPose(const Scenario& sc) {
  std::map<std::string, Eigen::Vector3d> mount;
  for (const Hole& h : sc.mount().holes()) {
    mount[h.name()] =
        Eigen::Vector3d(h.position().x(), h.position().y(), h.position().z());
  }
  SeatedPose out;
  // Each hole contributes its centre and a point along its face normal into
  // the material, so the fit is face to face even though all holes lie in
  // one plane (a plane's points alone would also fit a mirrored pose).
  constexpr double kNormalLeverM = 0.05;
  std::vector<Eigen::Vector3d> P, Q;
  for (const Hole& h : sc.workpiece().holes()) {
    auto it = mount.find(h.name());
    if (it == mount.end()) {
      return Bad("workpiece.holes",
                 StrCat("hole \"", h.name(), "\" has no mount hole"));
    }
    const Eigen::Vector3d p(h.position().x(), h.position().y(),
                            h.position().z());
    out.hole_names.push_back(h.name());
    P.push_back(p);
    Q.push_back(it->second);
    // Workpiece material is at z < 0; seated, it lies on the mount's z > 0
    // side.
    P.push_back(p - kNormalLeverM * Eigen::Vector3d::UnitZ());
    Q.push_back(it->second + kNormalLeverM * Eigen::Vector3d::UnitZ());
  }
  if (out.hole_names.size() < 2) {
    return Bad("workpiece.holes",
               "need at least 2 holes to seat the workpiece");
  }
  Eigen::Vector3d pc = Eigen::Vector3d::Zero(), qc = Eigen::Vector3d::Zero();
  for (size_t i = 0; i < P.size(); ++i) {
    pc += P[i];
    qc += Q[i];
  }
  pc /= P.size();
  qc /= Q.size();
  Eigen::Matrix3d H = Eigen::Matrix3d::Zero();
  for (size_t i = 0; i < P.size(); ++i) {
    H += (P[i] - pc) * (Q[i] - qc).transpose();
  }
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(
      H, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d D = Eigen::Matrix3d::Identity();
  D(2, 2) =
      (svd.matrixV() * svd.matrixU().transpose()).determinant() < 0 ? -1 : 1;
  const Eigen::Matrix3d R = svd.matrixV() * D * svd.matrixU().transpose();
  out.X_mount_workpiece = Eigen::Isometry3d::Identity();
  out.X_mount_workpiece.linear() = R;
  out.X_mount_workpiece.translation() = qc - R * pc;
  for (size_t k = 0; k < out.hole_names.size(); ++k) {
    const double r = (out.X_mount_workpiece * P[2 * k] - Q[2 * k]).norm();
    out.residual_m.push_back(r);
    out.max_residual_m = std::max(out.max_residual_m, r);
  }
  return out;
}

absl::StatusOr<Eigen::Isometry3d> SeatedToolInBase(const Scenario& sc) {
  auto frames = GetFrames(sc);
  if (!frames.ok()) return frames.status();
  auto seated = ComputeSeatedPose(sc);
  if (!seated.ok()) return seated.status();
  return frames->X_world_base.inverse() * frames->X_world_mount *
         seated->X_mount_workpiece * frames->X_tool_workpiece.inverse();
}

}  // namespace visforce::sim
