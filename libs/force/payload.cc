#include "libs/force/payload.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "libs/geometry/rotation.h"

namespace visforce::force {
namespace {

Eigen::Vector3d GravityInSensor(const Eigen::Quaterniond& R_gravity_sensor,
                                double g) {
  return R_gravity_sensor.conjugate() * Eigen::Vector3d(0, 0, -g);
}

}  // namespace

absl::Status CheckPayload(const Payload& p, absl::string_view field) {
  if (!(std::isfinite(p.mass_kg) && p.mass_kg >= kMinPayloadMassKg &&
        p.mass_kg <= kMaxPayloadMassKg)) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "%s.mass_kg: %g kg is outside [%g, %g] kg (the sensor's rating)", field,
        p.mass_kg, kMinPayloadMassKg, kMaxPayloadMassKg));
  }
  // stableNorm: |(0, 0, 1e308)| is 1e308, not an overflow to inf.
  const double com = p.p_sensor_com.stableNorm();
  if (!p.p_sensor_com.allFinite() || com > kMaxPayloadComM) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "%s.p_sensor_com: %g m from the sensor, more than the %g m within "
        "its reach",
        field, com, kMaxPayloadComM));
  }
  const double f = p.bias.force.stableNorm(), t = p.bias.torque.stableNorm();
  if (!p.bias.force.allFinite() || !p.bias.torque.allFinite() ||
      f > kMaxBiasForceN || t > kMaxBiasTorqueNm) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "%s.bias: |F| %g N, |T| %g N m; the sensor's range is %g N, %g N m",
        field, f, t, kMaxBiasForceN, kMaxBiasTorqueNm));
  }
  return absl::OkStatus();
}

absl::StatusOr<PayloadFit> IdentifyPayload(
    const std::vector<StaticSample>& samples, double gravity_mps2,
    double min_spread_rad) {
  if (!(gravity_mps2 > 0)) {
    return absl::InvalidArgumentError(
        absl::StrCat("gravity_mps2: ", gravity_mps2, " must be positive"));
  }
  const size_t n = samples.size();
  if (n < 3) {
    return absl::InvalidArgumentError(absl::StrCat(
        "samples: ", n, " given, payload identification needs at least 3 "
        "static poses"));
  }
  if (n > kMaxPayloadSamples) {
    return absl::InvalidArgumentError(
        absl::StrCat("samples: ", n, " given, at most ", kMaxPayloadSamples,
                     " are accepted (kMaxPayloadSamples)"));
  }
  std::vector<Eigen::Vector3d> g(n);
  for (size_t i = 0; i < n; ++i) {
    const auto& s = samples[i];
    if (std::abs(s.R_gravity_sensor.norm() - 1) > 1e-6 ||
        !s.R_gravity_sensor.coeffs().allFinite()) {
      return absl::InvalidArgumentError(absl::StrCat(
          "samples[", i, "].R_gravity_sensor: not a unit quaternion"));
    }
    if (!s.F_sensor.force.allFinite() || !s.F_sensor.torque.allFinite()) {
      return absl::InvalidArgumentError(
          absl::StrCat("samples[", i, "].F_sensor: NaN or infinite"));
    }
    g[i] = GravityInSensor(s.R_gravity_sensor.normalized(), gravity_mps2);
  }
  double spread = 0;
  for (size_t i = 0; i < n; ++i) {
    for (size_t j = i + 1; j < n; ++j) {
      const double c = g[i].normalized().dot(g[j].normalized());
      spread = std::max(spread, std::acos(std::clamp(c, -1.0, 1.0)));
    }
  }
  // Two directions fix m and b_F but leave c unobservable along their
  // common normal only if the directions do not span a plane: require a
  // real spread and a well-conditioned torque system below.
  if (spread < min_spread_rad) {
    return absl::FailedPreconditionError(absl::StrFormat(
        "samples: sensor orientations span %.1f deg of gravity direction, "
        "need more than %.1f deg; tilt the tool more between poses",
        spread * 180 / M_PI, min_spread_rad * 180 / M_PI));
  }
  // Forces: [g_i  I] [m; b_F] = F_i.
  Eigen::MatrixXd A(3 * n, 4);
  Eigen::VectorXd b(3 * n);
  for (size_t i = 0; i < n; ++i) {
    A.block<3, 1>(3 * i, 0) = g[i];
    A.block<3, 3>(3 * i, 1) = Eigen::Matrix3d::Identity();
    b.segment<3>(3 * i) = samples[i].F_sensor.force;
  }
  const Eigen::Vector4d x = A.colPivHouseholderQr().solve(b);
  PayloadFit fit;
  fit.payload.mass_kg = x(0);
  fit.payload.bias.force = x.tail<3>();
  if (!(fit.payload.mass_kg > 0)) {
    return absl::FailedPreconditionError(absl::StrFormat(
        "fitted payload mass %.3f kg is not positive; check the sensor's "
        "orientation convention (R_gravity_sensor) and its mounting",
        fit.payload.mass_kg));
  }
  // Torques: T_i = -[m g_i]x c + b_T.
  Eigen::MatrixXd B(3 * n, 6);
  Eigen::VectorXd t(3 * n);
  for (size_t i = 0; i < n; ++i) {
    B.block<3, 3>(3 * i, 0) = -geometry::Skew(fit.payload.mass_kg * g[i]);
    B.block<3, 3>(3 * i, 3) = Eigen::Matrix3d::Identity();
    t.segment<3>(3 * i) = samples[i].F_sensor.torque;
  }
  Eigen::JacobiSVD<Eigen::MatrixXd> svd(B);
  const auto sv = svd.singularValues();
  if (sv(sv.size() - 1) < 1e-6 * sv(0)) {
    return absl::FailedPreconditionError(
        "samples: the centre of mass is not observable from these poses "
        "(gravity directions in one line); tilt about two different axes");
  }
  const Eigen::Matrix<double, 6, 1> y =
      B.colPivHouseholderQr().solve(t);
  fit.payload.p_sensor_com = y.head<3>();
  fit.payload.bias.torque = y.tail<3>();
  fit.gravity_spread_rad = spread;
  double fsq = 0, tsq = 0;
  for (size_t i = 0; i < n; ++i) {
    const Wrench model{fit.payload.mass_kg * g[i] + fit.payload.bias.force,
                       fit.payload.p_sensor_com.cross(fit.payload.mass_kg * g[i]) +
                           fit.payload.bias.torque};
    const double fr = (samples[i].F_sensor.force - model.force).norm();
    const double tr = (samples[i].F_sensor.torque - model.torque).norm();
    fit.force_residual_n.push_back(fr);
    fit.torque_residual_nm.push_back(tr);
    fsq += fr * fr;
    tsq += tr * tr;
  }
  fit.force_rms_n = std::sqrt(fsq / n);
  fit.torque_rms_nm = std::sqrt(tsq / n);
  if (auto s = CheckPayload(fit.payload, "fitted payload"); !s.ok()) {
    return absl::FailedPreconditionError(
        absl::StrCat(s.message(),
                     "; the samples do not describe a payload on this "
                     "sensor (check their units and R_gravity_sensor)"));
  }
  if (!std::isfinite(fit.force_rms_n) || !std::isfinite(fit.torque_rms_nm)) {
    return absl::FailedPreconditionError(
        "fitted payload: non-finite residuals; check the samples' values");
  }
  return fit;
}

Wrench CompensateGravity(const Wrench& raw_sensor, const Payload& payload,
                         const Eigen::Quaterniond& R_gravity_sensor,
                         double gravity_mps2) {
  const Eigen::Vector3d weight =
      payload.mass_kg * GravityInSensor(R_gravity_sensor, gravity_mps2);
  Wrench out;
  out.force = raw_sensor.force - payload.bias.force - weight;
  out.torque = raw_sensor.torque - payload.bias.torque -
               payload.p_sensor_com.cross(weight);
  return out;
}

}  // namespace visforce::force
