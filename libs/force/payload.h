// The load on the F/T sensor: identification from static poses and gravity
// compensation (the paper's "gravity compensation" of the 30 kg workpiece).
//
// Model, in the sensor frame s, with g_s the gravity vector expressed in s:
//   F = m g_s + b_F
//   T = c x (m g_s) + b_T
// m payload mass, c its centre of mass, b the sensor bias.
#ifndef VISFORCE_LIBS_FORCE_PAYLOAD_H_
#define VISFORCE_LIBS_FORCE_PAYLOAD_H_

#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "absl/status/statusor.h"
#include "libs/geometry/spatial.h"

namespace visforce::force {

using geometry::Wrench;

struct Payload {
  double mass_kg = 0;
  Eigen::Vector3d p_sensor_com = Eigen::Vector3d::Zero();  // m
  Wrench bias;                                             // in sensor
};

struct StaticSample {
  // Orientation of the sensor in a gravity-aligned frame (z up).
  Eigen::Quaterniond R_gravity_sensor = Eigen::Quaterniond::Identity();
  // Mean raw reading at that pose (bias included), in sensor.
  Wrench F_sensor;
};

struct PayloadFit {
  Payload payload;
  std::vector<double> force_residual_n;   // |F_i - model|
  std::vector<double> torque_residual_nm;  // |T_i - model|
  double force_rms_n = 0;
  double torque_rms_nm = 0;
  // Largest angle between two sample orientations' gravity directions, rad.
  double gravity_spread_rad = 0;
};

// Least squares over the samples: forces give m and b_F, then torques give
// c and b_T. Needs at least 3 samples whose gravity directions (in sensor)
// span more than `min_spread_rad` (default 30 deg); otherwise
// FailedPrecondition saying the measured spread. Non-unit quaternions or
// non-finite values: InvalidArgument naming samples[i].
absl::StatusOr<PayloadFit> IdentifyPayload(
    const std::vector<StaticSample>& samples, double gravity_mps2 = 9.80665,
    double min_spread_rad = 30.0 * M_PI / 180.0);

// Reading minus bias minus payload gravity: the contact wrench, in sensor.
Wrench CompensateGravity(const Wrench& raw_sensor, const Payload& payload,
                         const Eigen::Quaterniond& R_gravity_sensor,
                         double gravity_mps2 = 9.80665);

}  // namespace visforce::force

#endif  // VISFORCE_LIBS_FORCE_PAYLOAD_H_
