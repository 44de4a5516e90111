#include "sim/probe_motion.h"

#include <gtest/gtest.h>

#include <cmath>
#include <complex>
#include <vector>

namespace visforce::sim {
namespace {

constexpr double kDeg = M_PI / 180;
constexpr double kMm = 1e-3;

// paper_default.textproto's probe and tracker.
const std::vector<Eigen::Vector3d> kMarkers = {
    {0, 0, 0}, {-0.022, 0.045, -0.024}, {0.066, -0.067, 0.062},
    {-0.045, -0.041, -0.036}};
const Eigen::Vector3d kTip(0.004, -0.003, -0.152);
const Eigen::Vector3d kDepth = Eigen::Vector3d(0.6, 0.8, 0);

TEST(ProbePoseTest, TipWhereAskedShaftAlongTheGivenDirection) {
  const Eigen::Vector3d p(1, 2, 3), shaft(0, -1, 1);
  const Eigen::Isometry3d X = ProbePose(kTip, p, shaft);
  EXPECT_TRUE((X * kTip).isApprox(p));
  EXPECT_TRUE((X.linear() * -kTip).normalized().isApprox(shaft.normalized()));
}

TEST(HoldOrientationTest, ShaftOutOfTheHoleMarkersFacingTheCameras) {
  // A hole facing the robot, as the mount's: axis across the depth axis.
  const Eigen::Vector3d hole_axis(-0.8, 0.6, 0.2);
  double facing_hold = 0, facing_plain = 0;
  const int n = 200;
  for (uint32_t seed = 1; seed <= n; ++seed) {
    std::mt19937 rng(seed);
    const Eigen::Matrix3d R =
        HoldOrientation(kMarkers, kTip, hole_axis, kDepth, rng);
    EXPECT_NEAR((R.transpose() * R - Eigen::Matrix3d::Identity()).norm(), 0, 1e-12);
    const Eigen::Vector3d shaft = R * -kTip.normalized();
    const double tilt = std::acos(shaft.dot(hole_axis.normalized()));
    EXPECT_LE(tilt, 40 * kDeg + 1e-9) << seed;  // lean + the hand's tilt
    facing_hold += MarkerFacingAngle(kMarkers, R, kDepth) / n;
    facing_plain +=
        MarkerFacingAngle(kMarkers, ProbePose(kTip, {}, shaft).linear(), kDepth) / n;
  }
  // Turned to the cameras: the tree's plane is 39 deg off the shaft, so a
  // shaft across the depth axis leaned by 30 deg leaves 21 deg, and the
  // hand adds its tilt and yaw. Not wherever the shortest rotation from
  // the hole's axis would leave it.
  EXPECT_LT(facing_hold, 30 * kDeg);
  EXPECT_GT(facing_plain, facing_hold + 10 * kDeg);
  // Seeded: the same seed, the same hold.
  std::mt19937 a(7), b(7);
  EXPECT_TRUE(HoldOrientation(kMarkers, kTip, hole_axis, kDepth, a)
                  .isApprox(HoldOrientation(kMarkers, kTip, hole_axis, kDepth, b)));
  EXPECT_NE(HoldSeed(1, "mount/hole_01"), HoldSeed(1, "mount/hole_02"));
  EXPECT_NE(HoldSeed(1, "mount/hole_01"), HoldSeed(2, "mount/hole_01"));
}

TEST(PivotConeTest, TheTipStaysTheShaftSweepsTheCone) {
  const Eigen::Vector3d pivot(1, -0.5, 0.8), axis(0, 0, 1);
  const PivotCone cone(kTip, pivot, axis, 30 * kDeg, 4.0, 2.0);
  for (double t = 2; t < 6; t += 0.37) {
    const Eigen::Isometry3d X = cone.At(t);
    EXPECT_LT((X * kTip - pivot).norm(), 1e-12);
    const Eigen::Vector3d shaft = X.linear() * -kTip.normalized();
    EXPECT_NEAR(std::acos(shaft.dot(axis)), 30 * kDeg, 1e-9);
  }
  // Half a period apart: opposite sides of the cone.
  EXPECT_NEAR(Eigen::AngleAxisd(cone.At(2).linear().transpose() *
                                cone.At(4).linear())
                  .angle(),
              60 * kDeg, 1e-6);
}

TEST(HandTremorTest, AStillHandDoesNotMove) {
  HandTremor still(0, 3);
  EXPECT_EQ(still.At(0), Eigen::Vector3d::Zero());
  EXPECT_EQ(still.At(5), Eigen::Vector3d::Zero());
}

TEST(HandTremorTest, SettlesThenSwaysWithTheAskedSigma) {
  const double sigma = 0.05 * kMm;
  HandTremor hand(sigma, 11);
  const double rate = 240;
  EXPECT_NEAR(hand.At(10).norm(), 5 * sigma, 2.5 * sigma);  // just put in
  std::vector<Eigen::Vector3d> x;
  for (int i = 1; i < 600 * rate; ++i) x.push_back(hand.At(10 + i / rate));
  EXPECT_LT(x[static_cast<int>(1.0 * rate)].norm(), 4 * sigma);
  // Steady state (after 3 s): sigma per axis.
  Eigen::Vector3d sum = Eigen::Vector3d::Zero(), sq = Eigen::Vector3d::Zero();
  const int from = 3 * rate;
  for (size_t i = from; i < x.size(); ++i) {
    sum += x[i];
    sq += x[i].cwiseAbs2();
  }
  const double m = x.size() - from;
  for (int axis = 0; axis < 3; ++axis) {
    const double var = sq[axis] / m - std::pow(sum[axis] / m, 2);
    EXPECT_NEAR(std::sqrt(var), sigma, 0.15 * sigma) << axis;
  }
  // The tremor is at 8-12 Hz: ten times the power of 20-40 Hz in 10 s.
  const auto power = [&](double lo, double hi) {
    double p = 0;
    for (double f = lo; f <= hi; f += 0.1) {
      std::complex<double> c = 0;
      for (int i = 0; i < 10 * rate; ++i) {
        c += x[from + i].x() * std::polar(1.0, -2 * M_PI * f * i / rate);
      }
      p += std::norm(c);
    }
    return p;
  };
  EXPECT_GT(power(8, 12), 10 * power(20, 40));
}

}  // namespace
}  // namespace visforce::sim
