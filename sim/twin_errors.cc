#include "sim/twin_errors.h"

#include <algorithm>
#include <cmath>
#include <random>
#include <utility>

#include "libs/geometry/proto_conversions.h"
#include "sim/devices/seeding.h"
#include "sim/scenario_loader.h"

namespace visforce::sim {
namespace {

constexpr double kTwoPi = 2 * kinematics::kPi;
// Sinusoids per tracker bias axis when the scenario leaves it 0.
constexpr uint32_t kDefaultBiasComponents = 4;

// Any vector orthonormal pair across `axis` (unit).
std::pair<Eigen::Vector3d, Eigen::Vector3d> Across(const Eigen::Vector3d& axis) {
  const Eigen::Vector3d seed = std::abs(axis.x()) < 0.9
                                   ? Eigen::Vector3d::UnitX()
                                   : Eigen::Vector3d::UnitY();
  const Eigen::Vector3d a = axis.cross(seed).normalized();
  return {a, axis.cross(a)};
}

Eigen::Vector3d RandomUnit(std::mt19937& rng) {
  std::normal_distribution<double> n(0.0, 1.0);
  Eigen::Vector3d v;
  do {
    v = Eigen::Vector3d(n(rng), n(rng), n(rng));
  } while (v.norm() < 1e-9);
  return v.normalized();
}

}  // namespace

RobotTruth::RobotTruth() : RobotTruth(*kinematics::Kr210Kinematics::Create()) {}

RobotTruth::RobotTruth(kinematics::Kr210Kinematics kin)
    : kin_(std::move(kin)) {}

absl::StatusOr<RobotTruth> RobotTruth::Draw(const RobotAccuracy& a,
                                            uint64_t seed) {
  if (auto s = ValidateRobotAccuracy(a); !s.ok()) return s;
  std::mt19937 rng =
      devices::MakeDeviceRng(seed, devices::kRobotTruthStream);
  std::normal_distribution<double> n(0.0, 1.0);
  kinematics::Kr210Parameters p;
  for (double* length : {&p.d1_m, &p.a1_m, &p.a2_m, &p.a3_m, &p.d4_m, &p.d6_m}) {
    *length += a.link_length_stddev_m() * n(rng);
  }
  absl::StatusOr<kinematics::Kr210Kinematics> kin =
      kinematics::Kr210Kinematics::Create(p);
  if (!kin.ok()) return kin.status();
  RobotTruth truth(*std::move(kin));
  for (double& z : truth.zero_offset_rad_) {
    z = a.joint_zero_stddev_rad() * n(rng);
  }
  if (a.repeatability_stddev_rad() > 0) {
    // Three sinusoids of equal amplitude per axis: the variance of each is
    // a^2 / 2, so a = sd sqrt(2 / 3).
    const double amplitude = a.repeatability_stddev_rad() * std::sqrt(2.0 / 3);
    std::uniform_real_distribution<double> wavelength(
        a.repeatability_min_travel_rad(), a.repeatability_max_travel_rad());
    std::uniform_real_distribution<double> phase(0, kTwoPi);
    for (auto& axis : truth.drift_) {
      for (Wave& w : axis) {
        w.amplitude_rad = amplitude;
        w.per_travel = kTwoPi / wavelength(rng);
        w.phase_rad = phase(rng);
      }
    }
  }
  return truth;
}

geometry::Joints RobotTruth::RepeatabilityAt(const geometry::Joints& travel_rad) const {
  geometry::Joints d{};
  for (int i = 0; i < 6; ++i) {
    for (const Wave& w : drift_[i]) {
      d[i] += w.amplitude_rad * std::sin(w.per_travel * travel_rad[i] +
                                         w.phase_rad);
    }
  }
  return d;
}

geometry::Joints RobotTruth::GeometricJoints(const geometry::Joints& q,
                                       const geometry::Joints& travel_rad) const {
  const geometry::Joints d = RepeatabilityAt(travel_rad);
  geometry::Joints g;
  for (int i = 0; i < 6; ++i) g[i] = q[i] + zero_offset_rad_[i] + d[i];
  return g;
}

Eigen::Isometry3d RobotTruth::X_base_flange(
    const geometry::Joints& q, const geometry::Joints& travel_rad) const {
  // FK fails only for non-finite joints, which the callers rule out.
  absl::StatusOr<Eigen::Isometry3d> X =
      kin_.Forward(GeometricJoints(q, travel_rad));
  return X.ok() ? *X : Eigen::Isometry3d::Identity();
}

absl::StatusOr<geometry::Joints> RobotTruth::EncoderJointsFor(
    const Eigen::Isometry3d& X_base_tool,
    const Eigen::Isometry3d& X_flange_tool, const geometry::Joints& near,
    const geometry::Joints& travel_rad) const {
  kinematics::IkOptions options;
  options.X_flange_tool = X_flange_tool;
  absl::StatusOr<geometry::Joints> g = kin_.InverseNearest(
      X_base_tool, GeometricJoints(near, travel_rad), options);
  if (!g.ok()) return g.status();
  const geometry::Joints d = RepeatabilityAt(travel_rad);
  geometry::Joints q;
  for (int i = 0; i < 6; ++i) q[i] = (*g)[i] - zero_offset_rad_[i] - d[i];
  return q;
}

absl::StatusOr<TrackerBias> TrackerBias::Draw(
    const TrackerBiasField& field, const Eigen::Vector3d& depth_axis_world,
    uint64_t seed) {
  TrackerModel model;
  *model.mutable_bias() = field;
  if (auto s = ValidateTrackerErrors(model); !s.ok()) return s;
  TrackerBias bias;
  if (field.depth_rms_m() == 0 && field.lateral_rms_m() == 0) return bias;
  if (!(depth_axis_world.norm() > 1e-9)) {
    return absl::InvalidArgumentError("tracker.depth_axis_world is zero");
  }
  const Eigen::Vector3d depth = depth_axis_world.normalized();
  const auto [lateral1, lateral2] = Across(depth);
  const uint32_t k =
      field.components() > 0 ? field.components() : kDefaultBiasComponents;
  std::mt19937 rng =
      devices::MakeDeviceRng(seed, devices::kTrackerBiasStream);
  std::uniform_real_distribution<double> wavelength(field.min_wavelength_m(),
                                                    field.max_wavelength_m());
  std::uniform_real_distribution<double> phase(0, kTwoPi);
  std::bernoulli_distribution sign(0.5);
  for (const auto& [axis, rms] :
       {std::pair{depth, field.depth_rms_m()},
        std::pair{lateral1, field.lateral_rms_m()},
        std::pair{lateral2, field.lateral_rms_m()}}) {
    // A sinusoid's variance over space is a^2 / 2.
    const double amplitude = rms * std::sqrt(2.0 / k);
    for (uint32_t i = 0; i < k; ++i) {
      Wave w;
      w.k_world = RandomUnit(rng) * (kTwoPi / wavelength(rng));
      w.phase_rad = phase(rng);
      w.amplitude_world = (sign(rng) ? amplitude : -amplitude) * axis;
      bias.waves_.push_back(w);
    }
  }
  return bias;
}

Eigen::Vector3d TrackerBias::At(const Eigen::Vector3d& p_world) const {
  Eigen::Vector3d b = Eigen::Vector3d::Zero();
  for (const Wave& w : waves_) {
    b += w.amplitude_world * std::sin(w.k_world.dot(p_world) + w.phase_rad);
  }
  return b;
}

absl::StatusOr<Eigen::Isometry3d> DrawGraspOffset(const GraspError& g,
                                                  uint64_t seed) {
  if (auto s = ValidateGraspError(g); !s.ok()) return s;
  std::mt19937 rng = devices::MakeDeviceRng(seed, devices::kGraspStream);
  std::normal_distribution<double> n(0.0, 1.0);
  Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
  X.translation() = Eigen::Vector3d(g.lateral_stddev_m() * n(rng),
                                    g.lateral_stddev_m() * n(rng),
                                    g.axial_stddev_m() * n(rng));
  Eigen::Vector3d rotation(n(rng), n(rng), n(rng));
  rotation *= g.angle_stddev_rad();
  if (g.max_angle_rad() > 0 && rotation.norm() > g.max_angle_rad()) {
    rotation *= g.max_angle_rad() / rotation.norm();
  }
  if (rotation.norm() > 0) {
    X.linear() =
        Eigen::AngleAxisd(rotation.norm(), rotation.normalized()).matrix();
  }
  return X;
}

absl::StatusOr<TwinErrors> DrawTwinErrors(const Scenario& scenario) {
  TwinErrors e;
  absl::StatusOr<RobotTruth> robot =
      RobotTruth::Draw(scenario.robot().accuracy(), scenario.seed());
  if (!robot.ok()) return robot.status();
  e.robot = *std::move(robot);
  absl::StatusOr<Eigen::Isometry3d> grasp =
      DrawGraspOffset(scenario.workpiece().grasp(), scenario.seed());
  if (!grasp.ok()) return grasp.status();
  e.grasp_offset = *grasp;
  Eigen::Isometry3d X_tool_workpiece = Eigen::Isometry3d::Identity();
  if (scenario.workpiece().has_x_tool_workpiece()) {
    absl::StatusOr<Eigen::Isometry3d> X =
        geometry::FromProto(scenario.workpiece().x_tool_workpiece(),
                            "workpiece.X_tool_workpiece", "tool", "workpiece");
    if (!X.ok()) return X.status();
    X_tool_workpiece = *X;
  }
  e.X_tool_workpiece = X_tool_workpiece * e.grasp_offset;
  absl::StatusOr<Eigen::Vector3d> depth = geometry::FromProto(
      scenario.tracker().depth_axis_world(), "tracker.depth_axis_world");
  if (!depth.ok()) return depth.status();
  absl::StatusOr<TrackerBias> bias =
      TrackerBias::Draw(scenario.tracker().bias(), *depth, scenario.seed());
  if (!bias.ok()) return bias.status();
  e.tracker_bias = *std::move(bias);
  return e;
}

}  // namespace visforce::sim
