// The operator's hand with the probe, as the twin plays it (CellSimService
// PlaceProbe / PivotProbe, and tests that drive the tracker model directly).
// Pure and seeded: the same seed gives the same hand.
//
// Holding the probe in a hole. The shaft (tip to body origin) stands out of
// the hole's face and the operator turns the marker tree to the cameras:
// the shaft leans from the hole's axis towards the tracker's depth axis as
// far as the tree's plane (the best-fit plane of the markers) needs to be
// square to it, at most max_lean_rad, and turns about itself to the same
// end; then the hand's own tilt (up to max_tilt_rad in a random direction)
// and yaw about the shaft (up to max_yaw_rad) are added.
//
// Hand tremor at the tip, per world axis, with a spectrum of three parts
// (sigma = tremor_m, the steady-state standard deviation per axis):
//  - settling: the ball finding its seat, an offset of 5 sigma in a random
//    direction decaying with 0.2 s;
//  - drift: an Ornstein-Uhlenbeck process of 0.8 sigma with a 1.5 s time
//    constant (the arm's slow sway);
//  - tremor: physiological tremor, three sinusoids of random phase between
//    8 and 12 Hz of 0.6 sigma together.
// sigma 0 is a perfectly still hand.
#ifndef VISFORCE_SIM_PROBE_MOTION_H_
#define VISFORCE_SIM_PROBE_MOTION_H_

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <array>
#include <cstdint>
#include <optional>
#include <random>
#include <string_view>
#include <vector>

namespace visforce::sim {

// The probe body pose with the tip at p_world_tip and the shaft (tip ->
// body origin) along shaft_world, by the shortest rotation from the body's
// own shaft direction.
Eigen::Isometry3d ProbePose(const Eigen::Vector3d& p_probebody_tip,
                            const Eigen::Vector3d& p_world_tip,
                            const Eigen::Vector3d& shaft_world);

struct HoldOptions {
  double max_lean_rad = 0.5235987755982988;   // 30 deg
  double max_tilt_rad = 0.17453292519943295;  // 10 deg
  double max_yaw_rad = 0.2617993877991494;    // 15 deg
};

// R_world_probebody for holding the probe in a hole whose axis (out of the
// face) is `hole_axis_world`; see the header comment.
Eigen::Matrix3d HoldOrientation(
    const std::vector<Eigen::Vector3d>& p_probebody_markers,
    const Eigen::Vector3d& p_probebody_tip,
    const Eigen::Vector3d& hole_axis_world,
    const Eigen::Vector3d& depth_axis_world, std::mt19937& rng,
    const HoldOptions& options = {});

// Angle between the marker tree's plane normal and the depth axis, radians
// in [0, pi/2] (0 = the markers face the cameras squarely).
double MarkerFacingAngle(const std::vector<Eigen::Vector3d>& p_probebody_markers,
                         const Eigen::Matrix3d& R_world_probebody,
                         const Eigen::Vector3d& depth_axis_world);

class HandTremor {
 public:
  HandTremor(double sigma_m, uint32_t seed);
  // The tip's offset at simulated time t_s (non-decreasing; the first call
  // is the moment the probe was put in).
  Eigen::Vector3d At(double t_s);

 private:
  double sigma_m_;
  std::mt19937 rng_;
  std::optional<double> t0_s_;
  double last_s_ = 0;
  Eigen::Vector3d settle_ = Eigen::Vector3d::Zero();
  Eigen::Vector3d drift_ = Eigen::Vector3d::Zero();
  // Per axis, per component: frequency (Hz), phase (rad).
  std::array<std::array<double, 3>, 3> hz_{}, phase_{};
};

// Pivoting about the tip (PivotProbe): the shaft sweeps a cone of
// half-angle amplitude_rad about axis_world once every period_s from
// t0_s, the tip resting at p_world_pivot; at the cone's centre the body is
// the shortest rotation of its shaft onto the axis (ProbePose).
class PivotCone {
 public:
  PivotCone(const Eigen::Vector3d& p_probebody_tip,
            const Eigen::Vector3d& p_world_pivot,
            const Eigen::Vector3d& axis_world, double amplitude_rad,
            double period_s, double t0_s);
  Eigen::Isometry3d At(double t_s) const;

 private:
  Eigen::Vector3d p_tip_, pivot_, e1_, e2_;
  Eigen::Matrix3d R0_;
  double amplitude_rad_, period_s_, t0_s_;
};

// A seed per hole name and scenario seed (FNV-1a of the name), so each hole
// is held its own way, the same way every time.
uint32_t HoldSeed(uint64_t scenario_seed, std::string_view hole);

}  // namespace visforce::sim

#endif  // VISFORCE_SIM_PROBE_MOTION_H_
