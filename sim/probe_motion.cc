#include "sim/probe_motion.h"

#include <Eigen/SVD>
#include <algorithm>
#include <cmath>

namespace visforce::sim {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kSettleSigmas = 5.0;
constexpr double kSettleTauS = 0.2;
constexpr double kDriftSigmas = 0.8;
constexpr double kDriftTauS = 1.5;
constexpr double kTremorSigmas = 0.6;

// Unit normal of the best-fit plane of the markers, body frame.
Eigen::Vector3d MarkerNormal(const std::vector<Eigen::Vector3d>& markers) {
  if (markers.size() < 3) return Eigen::Vector3d::UnitZ();
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const auto& m : markers) mean += m;
  mean /= static_cast<double>(markers.size());
  Eigen::MatrixXd centred(3, markers.size());
  for (size_t i = 0; i < markers.size(); ++i) centred.col(i) = markers[i] - mean;
  Eigen::JacobiSVD<Eigen::MatrixXd> svd(centred, Eigen::ComputeFullU);
  return svd.matrixU().col(2);
}

}  // namespace

Eigen::Isometry3d ProbePose(const Eigen::Vector3d& p_probebody_tip,
                            const Eigen::Vector3d& p_world_tip,
                            const Eigen::Vector3d& shaft_world) {
  Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
  const Eigen::Vector3d shaft_body = -p_probebody_tip;
  if (shaft_body.norm() > 1e-9 && shaft_world.norm() > 1e-9) {
    X.linear() = Eigen::Quaterniond::FromTwoVectors(shaft_body, shaft_world)
                     .toRotationMatrix();
  }
  X.translation() = p_world_tip - X.linear() * p_probebody_tip;
  return X;
}

Eigen::Matrix3d HoldOrientation(
    const std::vector<Eigen::Vector3d>& p_probebody_markers,
    const Eigen::Vector3d& p_probebody_tip,
    const Eigen::Vector3d& hole_axis_world,
    const Eigen::Vector3d& depth_axis_world, std::mt19937& rng,
    const HoldOptions& options) {
  std::uniform_real_distribution<double> unit(0, 1);
  const Eigen::Vector3d axis = hole_axis_world.normalized();
  const Eigen::Vector3d normal_body = MarkerNormal(p_probebody_markers);
  Eigen::Vector3d d = depth_axis_world.normalized();
  if (d.dot(axis) < 0) d = -d;  // the depth line's end on the face's side
  // Lean towards the depth axis until the shaft is as far from it as the
  // marker normal is from the shaft (then a spin squares the tree to it).
  const double alpha = std::acos(std::min(
      1.0, std::abs(normal_body.dot(-p_probebody_tip.normalized()))));
  const double axis_to_depth = std::acos(std::min(1.0, d.dot(axis)));
  Eigen::Vector3d shaft = axis;
  const Eigen::Vector3d toward = axis.cross(d);
  if (toward.norm() > 1e-9 && axis_to_depth > alpha) {
    const double lean = std::min(options.max_lean_rad, axis_to_depth - alpha);
    shaft = Eigen::AngleAxisd(lean, toward.normalized()) * shaft;
  }
  // The hand's own tilt.
  const Eigen::Vector3d e1 = shaft.unitOrthogonal();
  const Eigen::Vector3d e2 = shaft.cross(e1);
  const double azimuth = 2 * kPi * unit(rng);
  const double tilt = options.max_tilt_rad * unit(rng);
  shaft = Eigen::AngleAxisd(tilt, std::cos(azimuth) * e1 +
                                      std::sin(azimuth) * e2) *
          shaft;
  const Eigen::Matrix3d R1 =
      ProbePose(p_probebody_tip, Eigen::Vector3d::Zero(), shaft).linear();
  // Spin about the shaft: the marker normal's part across the shaft onto
  // the depth axis' part across it, with the sign that makes their parts
  // along the shaft add up (markers are seen from both sides of their
  // plane, so |n . d| is what counts).
  const Eigen::Vector3d n = R1 * normal_body;
  const Eigen::Vector3d n_across = n - n.dot(shaft) * shaft;
  Eigen::Vector3d d_across = d - d.dot(shaft) * shaft;
  double spin = 0;
  if (n_across.norm() > 1e-9 && d_across.norm() > 1e-9) {
    if ((n.dot(shaft) < 0) != (d.dot(shaft) < 0)) d_across = -d_across;
    spin = std::atan2(n_across.cross(d_across).dot(shaft),
                      n_across.dot(d_across));
  }
  const double yaw = options.max_yaw_rad * (2 * unit(rng) - 1);
  return Eigen::AngleAxisd(spin + yaw, shaft).toRotationMatrix() * R1;
}

double MarkerFacingAngle(const std::vector<Eigen::Vector3d>& p_probebody_markers,
                         const Eigen::Matrix3d& R_world_probebody,
                         const Eigen::Vector3d& depth_axis_world) {
  const Eigen::Vector3d n = R_world_probebody * MarkerNormal(p_probebody_markers);
  return std::acos(std::min(1.0, std::abs(n.dot(depth_axis_world.normalized()))));
}

HandTremor::HandTremor(double sigma_m, uint32_t seed)
    : sigma_m_(sigma_m), rng_(seed) {
  std::normal_distribution<double> n;
  std::uniform_real_distribution<double> unit(0, 1);
  const Eigen::Vector3d direction =
      Eigen::Vector3d(n(rng_), n(rng_), n(rng_)).normalized();
  settle_ = kSettleSigmas * sigma_m_ * direction;
  for (int axis = 0; axis < 3; ++axis) {
    drift_[axis] = kDriftSigmas * sigma_m_ * n(rng_);
    for (int k = 0; k < 3; ++k) {
      hz_[axis][k] = 8 + 4 * unit(rng_);
      phase_[axis][k] = 2 * kPi * unit(rng_);
    }
  }
}

Eigen::Vector3d HandTremor::At(double t_s) {
  if (sigma_m_ <= 0) return Eigen::Vector3d::Zero();
  if (!t0_s_.has_value()) {
    t0_s_ = t_s;
    last_s_ = t_s;
  }
  // The drift's exact step over dt (any step size, same statistics).
  const double dt = std::max(0.0, t_s - last_s_);
  last_s_ = std::max(last_s_, t_s);
  if (dt > 0) {
    const double a = std::exp(-dt / kDriftTauS);
    std::normal_distribution<double> n;
    for (int axis = 0; axis < 3; ++axis) {
      drift_[axis] = a * drift_[axis] + std::sqrt(1 - a * a) * kDriftSigmas *
                                            sigma_m_ * n(rng_);
    }
  }
  const double t = t_s - *t0_s_;
  // Three sinusoids of amplitude A: variance 3 A^2 / 2 = (0.6 sigma)^2.
  const double amplitude = kTremorSigmas * sigma_m_ * std::sqrt(2.0 / 3.0);
  Eigen::Vector3d tremor = Eigen::Vector3d::Zero();
  for (int axis = 0; axis < 3; ++axis) {
    for (int k = 0; k < 3; ++k) {
      tremor[axis] += amplitude * std::sin(2 * kPi * hz_[axis][k] * t +
                                           phase_[axis][k]);
    }
  }
  return settle_ * std::exp(-t / kSettleTauS) + drift_ + tremor;
}

PivotCone::PivotCone(const Eigen::Vector3d& p_probebody_tip,
                     const Eigen::Vector3d& p_world_pivot,
                     const Eigen::Vector3d& axis_world, double amplitude_rad,
                     double period_s, double t0_s)
    : p_tip_(p_probebody_tip),
      pivot_(p_world_pivot),
      amplitude_rad_(amplitude_rad),
      period_s_(period_s),
      t0_s_(t0_s) {
  const Eigen::Vector3d axis = axis_world.normalized();
  R0_ = ProbePose(p_tip_, pivot_, axis).linear();
  e1_ = axis.unitOrthogonal();
  e2_ = axis.cross(e1_);
}

Eigen::Isometry3d PivotCone::At(double t_s) const {
  const double phi = 2 * kPi * (t_s - t0_s_) / period_s_;
  const Eigen::Vector3d tilt_axis = std::cos(phi) * e1_ + std::sin(phi) * e2_;
  Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
  X.linear() = Eigen::AngleAxisd(amplitude_rad_, tilt_axis).toRotationMatrix() * R0_;
  X.translation() = pivot_ - X.linear() * p_tip_;
  return X;
}

uint32_t HoldSeed(uint64_t scenario_seed, std::string_view hole) {
  uint64_t h = 1469598103934665603ull ^ scenario_seed;
  for (char c : hole) {
    h ^= static_cast<unsigned char>(c);
    h *= 1099511628211ull;
  }
  return static_cast<uint32_t>(h ^ (h >> 32));
}

}  // namespace visforce::sim
