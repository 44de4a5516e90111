// A 12-pose hand-eye calibration on the lockstep twin, as the calibration
// service runs it (libs/calibration's pose generator and solver, default
// noise model): the robot reports RIst from its nominal model while the
// physics moves the true one, and the tracker's 0.5 s averages keep its
// bias and correlated noise. With the twin's errors on, the result lands
// where a real cell's does (tenths of a millimetre to a millimetre, a few
// hundredths of a degree); with them off it is several times better, so the
// errors are what limits it.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <vector>

#include "libs/calibration/hand_eye.h"
#include "libs/calibration/pose_generator.h"
#include "libs/geometry/kuka.h"
#include "sim/lockstep.h"
#include "sim/scenario_loader.h"

namespace visforce::sim {
namespace {

Scenario Default() {
  auto s = LoadScenarioFile(VISFORCE_SOURCE_DIR
                            "/sim/scenarios/paper_default.textproto");
  EXPECT_TRUE(s.ok()) << s.status();
  return s.ok() ? *s : Scenario();
}

// The scenario with every error of sim/twin_errors.h and the correlated
// tracker noise off (white noise as before).
Scenario WithoutErrors(Scenario s) {
  s.mutable_robot()->clear_accuracy();
  s.mutable_workpiece()->clear_grasp();
  s.mutable_tracker()->clear_bias();
  s.mutable_tracker()->set_correlated_fraction(0);
  return s;
}

struct Errors {
  double world_base_mm = 0, world_base_deg = 0;
  double tool_eebody_mm = 0, tool_eebody_deg = 0;
};

double Degrees(const Eigen::Matrix3d& R) {
  return Eigen::AngleAxisd(R).angle() / kinematics::kDegToRad;
}

// Moves the twin's robot with absolute axis corrections (AK = target -
// start) and collects the samples the calibration service would.
Errors Calibrate(const Scenario& s) {
  auto made = LockstepCell::Create(s);
  EXPECT_TRUE(made.ok()) << made.status();
  if (!made.ok()) return {};
  LockstepCell& cell = **made;
  const ScenarioFrames f = *GetFrames(s);
  const geometry::Joints start = cell.robot().status().start;
  drivers::rsi::AxisVector ak{};
  cell.SetRsiController([&ak](const drivers::rsi::RobotState& t) {
    drivers::rsi::SensorReply r;
    r.ipoc = t.ipoc;
    r.axis_correction = ak;
    return std::optional<drivers::rsi::SensorReply>(r);
  });
  const auto nominal = *kinematics::Kr210Kinematics::Create();
  kinematics::IkOptions ik;
  ik.X_flange_tool = f.X_flange_tool;
  const Eigen::Isometry3d X_nominal = *nominal.Forward(start, f.X_flange_tool);
  calibration::CalibrationPoseOptions options;
  options.max_poses = 12;
  options.max_view_angle_rad = kinematics::kPi;  // the twin sees every pose
  auto poses = calibration::GenerateCalibrationPoses(
      X_nominal, options, [&](const Eigen::Isometry3d& X) {
        return nominal.CheckReachable(X, ik).ok();
      });
  EXPECT_TRUE(poses.ok()) << poses.status();
  if (!poses.ok()) return {};
  EXPECT_EQ(poses->X_base_tool.size(), 12u);

  std::vector<calibration::HandEyeSample> samples;
  geometry::Joints q = start;
  for (const Eigen::Isometry3d& X : poses->X_base_tool) {
    auto target = nominal.InverseNearest(X, q, ik);
    EXPECT_TRUE(target.ok()) << target.status();
    if (!target.ok()) return {};
    q = *target;
    for (int i = 0; i < 6; ++i) ak[i] = q[i] - start[i];
    cell.StepFor(1.5);  // move and settle
    cell.TakeTrackerFrames();
    cell.StepFor(0.5);  // GetPose's 0.5 s window
    const std::vector<devices::TrackerFrame> frames = cell.TakeTrackerFrames();
    Eigen::Vector3d p = Eigen::Vector3d::Zero();
    Eigen::Vector4d quat = Eigen::Vector4d::Zero();
    Eigen::Quaterniond first;
    int n = 0;
    for (const devices::TrackerFrame& frame : frames) {
      const devices::TrackedBody& b = frame.bodies[0];
      if (!b.tracking_valid) continue;
      Eigen::Quaterniond r(b.X_world_body.linear());
      if (n == 0) first = r;
      if (r.dot(first) < 0) r.coeffs() *= -1;
      p += b.X_world_body.translation();
      quat += r.coeffs();
      ++n;
    }
    EXPECT_GT(n, 100);
    calibration::HandEyeSample sample;
    sample.X_world_eebody.translation() = p / n;
    sample.X_world_eebody.linear() =
        Eigen::Quaterniond(quat / n).normalized().toRotationMatrix();
    const auto& rist = *cell.TakeTelegrams().back().actual_pose;
    sample.X_base_tool = geometry::TransformFromKuka(
        {rist.x, rist.y, rist.z, rist.a, rist.b, rist.c});
    samples.push_back(sample);
  }
  auto result = calibration::SolveHandEye(samples);
  EXPECT_TRUE(result.ok()) << result.status();
  if (!result.ok()) return {};
  Errors e;
  e.world_base_mm =
      (result->X_world_base.translation() - f.X_world_base.translation())
          .norm() *
      1e3;
  e.world_base_deg = Degrees(result->X_world_base.linear().transpose() *
                             f.X_world_base.linear());
  e.tool_eebody_mm =
      (result->X_tool_eebody.translation() - f.X_tool_eebody.translation())
          .norm() *
      1e3;
  e.tool_eebody_deg = Degrees(result->X_tool_eebody.linear().transpose() *
                              f.X_tool_eebody.linear());
  std::printf(
      "hand-eye from %zu poses: X_world_base off by %.3f mm / %.4f deg, "
      "X_tool_eebody by %.3f mm / %.4f deg (rms residual %.3f mm, %d "
      "outliers)\n",
      samples.size(), e.world_base_mm, e.world_base_deg, e.tool_eebody_mm,
      e.tool_eebody_deg, result->rms_translation_m * 1e3,
      static_cast<int>(result->outlier_indices.size()));
  return e;
}

TEST(HandEyeOnTheTwinTest, TheTwinsErrorsLimitItAsOnARealCell) {
  const Errors perfect = Calibrate(WithoutErrors(Default()));
  const Errors real = Calibrate(Default());
  // A real cell (an uncalibrated KR210, ~1 mm absolute, and an optical
  // tracker left with tenths of a millimetre of bias): the hand-eye lands
  // within about a millimetre and a tenth of a degree, not better than
  // ~0.1 mm and ~0.01 deg.
  EXPECT_GT(real.tool_eebody_mm, 0.1);
  EXPECT_LT(real.tool_eebody_mm, 3.0);
  EXPECT_GT(real.world_base_mm, 0.1);
  EXPECT_LT(real.world_base_mm, 3.0);
  EXPECT_GT(real.tool_eebody_deg, 0.01);
  EXPECT_LT(real.tool_eebody_deg, 0.3);
  // The errors, not the white noise, are what limits it.
  EXPECT_GT(real.world_base_mm, 3 * perfect.world_base_mm);
}

}  // namespace
}  // namespace visforce::sim
