// Each of the twin's errors against its own truth: the robot's absolute
// error over the cell's work space and its repeatability, the grasp offset
// the physics holds, the tracker's bias field and correlated noise.
#include "sim/twin_errors.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>
#include <vector>

#include "gmock/gmock.h"
#include "libs/geometry/kuka.h"
#include "libs/geometry/proto_conversions.h"
#include "sim/lockstep.h"
#include "sim/scenario_loader.h"

namespace visforce::sim {
namespace {

using ::testing::HasSubstr;

Scenario Default() {
  auto s = LoadScenarioFile(VISFORCE_SOURCE_DIR
                            "/sim/scenarios/paper_default.textproto");
  EXPECT_TRUE(s.ok()) << s.status();
  return s.ok() ? *s : Scenario();
}

double Quantile(std::vector<double> v, double q) {
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, static_cast<size_t>(q * v.size()))];
}

geometry::Joints Joints(const Scenario& s) {
  return *geometry::FromProto(s.robot().initial_joints(), "initial");
}

// The cell's work space: encoder angles between the scenario's start and
// its seated pose, each axis spread +-15 deg (A1-A3) and +-30 deg (wrist),
// kept within the limits: where the robot carries, calibrates and inserts.
std::vector<geometry::Joints> WorkSpace(const Scenario& s, int n) {
  const kinematics::Kr210Kinematics nominal =
      *kinematics::Kr210Kinematics::Create();
  const ScenarioFrames f = *GetFrames(s);
  const geometry::Joints q0 = Joints(s);
  const geometry::Joints seated = *nominal.InverseNearest(*SeatedToolInBase(s), q0,
                                                    [&] {
                                                      kinematics::IkOptions o;
                                                      o.X_flange_tool =
                                                          f.X_flange_tool;
                                                      return o;
                                                    }());
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(0, 1), spread(-1, 1);
  std::vector<geometry::Joints> out;
  while (static_cast<int>(out.size()) < n) {
    const double a = u(rng);
    geometry::Joints q;
    for (int i = 0; i < 6; ++i) {
      const double half = (i < 3 ? 15 : 30) * kinematics::kDegToRad;
      q[i] = q0[i] + a * (seated[i] - q0[i]) + half * spread(rng);
    }
    if (nominal.CheckJointLimits(q).ok()) out.push_back(q);
  }
  return out;
}

// |FK_true(q) * tool - FK_nominal(q) * tool| at every work-space pose.
std::vector<double> ToolErrors(const Scenario& s, const RobotTruth& robot,
                               const std::vector<geometry::Joints>& poses) {
  const kinematics::Kr210Kinematics nominal =
      *kinematics::Kr210Kinematics::Create();
  const Eigen::Isometry3d tool = GetFrames(s)->X_flange_tool;
  std::vector<double> e;
  for (const geometry::Joints& q : poses) {
    const Eigen::Isometry3d X_true = robot.X_base_flange(q, {}) * tool;
    const Eigen::Isometry3d X_nominal = *nominal.Forward(q, tool);
    e.push_back((X_true.translation() - X_nominal.translation()).norm());
  }
  return e;
}

TEST(RobotTruthTest, WithoutErrorsIsTheNominalRobot) {
  const RobotTruth perfect;
  const auto nominal = *kinematics::Kr210Kinematics::Create();
  const geometry::Joints q = Joints(Default());
  const geometry::Joints travel = {0.3, 0.2, 0.1, 1.0, 2.0, 3.0};
  EXPECT_TRUE(perfect.X_base_flange(q, travel)
                  .isApprox(*nominal.Forward(q), 1e-12));
  auto drawn = RobotTruth::Draw(RobotAccuracy(), 1);
  ASSERT_TRUE(drawn.ok());
  EXPECT_TRUE(drawn->X_base_flange(q, travel)
                  .isApprox(*nominal.Forward(q), 1e-12));
}

// The absolute positioning error at the tool over the work space: ~0.5-1.5
// mm for the scenario's seed and across seeds.
TEST(RobotTruthTest, AbsoluteErrorOverTheWorkSpaceIsAMillimetre) {
  Scenario s = Default();
  const std::vector<geometry::Joints> poses = WorkSpace(s, 400);
  auto robot = RobotTruth::Draw(s.robot().accuracy(), s.seed());
  ASSERT_TRUE(robot.ok()) << robot.status();
  const std::vector<double> e = ToolErrors(s, *robot, poses);
  std::printf(
      "seed %llu: |FK_true - FK_nominal| at the tool over %zu work-space "
      "poses: median %.3f mm, p95 %.3f mm, max %.3f mm\n",
      static_cast<unsigned long long>(s.seed()), e.size(),
      Quantile(e, 0.5) * 1e3, Quantile(e, 0.95) * 1e3,
      Quantile(e, 1.0) * 1e3);
  EXPECT_GT(Quantile(e, 0.5), 0.5e-3);
  EXPECT_LT(Quantile(e, 0.5), 1.5e-3);
  EXPECT_LT(Quantile(e, 1.0), 3e-3);

  std::vector<double> medians, maxima;
  for (uint64_t seed = 1; seed <= 100; ++seed) {
    auto r = RobotTruth::Draw(s.robot().accuracy(), seed);
    ASSERT_TRUE(r.ok());
    const std::vector<double> es = ToolErrors(s, *r, poses);
    medians.push_back(Quantile(es, 0.5));
    maxima.push_back(Quantile(es, 1.0));
  }
  std::printf(
      "100 seeds: per-seed median error p5 %.3f / p50 %.3f / p95 %.3f mm, "
      "per-seed max p50 %.3f / p95 %.3f mm\n",
      Quantile(medians, 0.05) * 1e3, Quantile(medians, 0.5) * 1e3,
      Quantile(medians, 0.95) * 1e3, Quantile(maxima, 0.5) * 1e3,
      Quantile(maxima, 0.95) * 1e3);
  EXPECT_GT(Quantile(medians, 0.5), 0.5e-3);
  EXPECT_LT(Quantile(medians, 0.5), 1.5e-3);
}

// ISO 9283 pose repeatability at one pose visited 30 times, each axis
// travelling 0.1-0.6 rad on other moves between visits: RP = mean + 3 sd of
// the distances from the mean position.
TEST(RobotTruthTest, RepeatabilityIsSixHundredthsOfAMillimetre) {
  const Scenario s = Default();
  auto robot = RobotTruth::Draw(s.robot().accuracy(), s.seed());
  ASSERT_TRUE(robot.ok());
  const Eigen::Isometry3d tool = GetFrames(s)->X_flange_tool;
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> moves(0.1, 0.6);
  std::vector<double> rp;
  for (const geometry::Joints& q : WorkSpace(s, 10)) {
    std::vector<Eigen::Vector3d> p;
    Eigen::Vector3d mean = Eigen::Vector3d::Zero();
    geometry::Joints travel{};
    for (int k = 0; k < 30; ++k) {
      for (double& t : travel) t += moves(rng);
      p.push_back((robot->X_base_flange(q, travel) * tool).translation());
      mean += p.back() / 30;
    }
    double sum = 0, sum2 = 0;
    for (const auto& x : p) {
      const double l = (x - mean).norm();
      sum += l;
      sum2 += l * l;
    }
    const double l_mean = sum / 30;
    const double sd = std::sqrt(std::max(0.0, sum2 / 30 - l_mean * l_mean));
    rp.push_back(l_mean + 3 * sd);
  }
  std::printf("repeatability RP over 10 poses: median %.4f mm, max %.4f mm\n",
              Quantile(rp, 0.5) * 1e3, Quantile(rp, 1.0) * 1e3);
  EXPECT_GT(Quantile(rp, 0.5), 0.03e-3);
  EXPECT_LT(Quantile(rp, 0.5), 0.10e-3);
}

TEST(RobotTruthTest, EncoderJointsForReachTheTruePose) {
  const Scenario s = Default();
  auto robot = RobotTruth::Draw(s.robot().accuracy(), s.seed());
  ASSERT_TRUE(robot.ok());
  const Eigen::Isometry3d tool = GetFrames(s)->X_flange_tool;
  const Eigen::Isometry3d X_seated = *SeatedToolInBase(s);
  const geometry::Joints travel = {0.3, 0.2, 0.1, 1.0, 2.0, 3.0};
  auto q = robot->EncoderJointsFor(X_seated, tool, Joints(s), travel);
  ASSERT_TRUE(q.ok()) << q.status();
  const Eigen::Isometry3d X = robot->X_base_flange(*q, travel) * tool;
  EXPECT_LT((X.translation() - X_seated.translation()).norm(), 1e-9);
}

// An open-loop move to a computed target: the KR C4 reports (RIst) that it
// got there, the physics' tool is off by the robot's error.
TEST(RobotTruthTest, OpenLoopMoveMissesByTheAbsoluteError) {
  const Scenario s = Default();
  auto cell = LockstepCell::Create(s);
  ASSERT_TRUE(cell.ok()) << cell.status();
  const ScenarioFrames f = *GetFrames(s);
  const auto nominal = *kinematics::Kr210Kinematics::Create();
  kinematics::IkOptions ik;
  ik.X_flange_tool = f.X_flange_tool;
  // 5 cm back off the seat along the mount normal (tool z points into the
  // mount).
  const Eigen::Isometry3d X_target =
      *SeatedToolInBase(s) *
      Eigen::Isometry3d(Eigen::Translation3d(0, 0, -0.05));
  const geometry::Joints q0 = Joints(s);
  auto q = nominal.InverseNearest(X_target, q0, ik);
  ASSERT_TRUE(q.ok()) << q.status();
  drivers::rsi::AxisVector ak;
  for (int i = 0; i < 6; ++i) ak[i] = (*q)[i] - q0[i];
  (*cell)->SetRsiController([ak](const drivers::rsi::RobotState& t) {
    drivers::rsi::SensorReply r;
    r.ipoc = t.ipoc;
    r.axis_correction = ak;
    return std::optional<drivers::rsi::SensorReply>(r);
  });
  (*cell)->StepFor(2.0);
  const auto telegrams = (*cell)->TakeTelegrams();
  ASSERT_FALSE(telegrams.empty());
  const auto& rist = *telegrams.back().actual_pose;
  const Eigen::Isometry3d X_reported = geometry::TransformFromKuka(
      {rist.x, rist.y, rist.z, rist.a, rist.b, rist.c});
  const Eigen::Isometry3d X_true =
      f.X_world_base.inverse() * *(*cell)->physics().X_world("tool");
  const Eigen::Isometry3d X_expected =
      (*cell)->errors().robot.X_base_flange((*cell)->robot().actual(),
                                            (*cell)->physics().travel()) *
      f.X_flange_tool;
  const double reported_miss =
      (X_reported.translation() - X_target.translation()).norm();
  const double true_miss =
      (X_true.translation() - X_target.translation()).norm();
  std::printf(
      "open-loop move 5 cm off the seat: RIst %.4f mm from the target, the "
      "true tool %.3f mm\n",
      reported_miss * 1e3, true_miss * 1e3);
  EXPECT_LT(reported_miss, 0.02e-3);  // the controller thinks it is there
  EXPECT_GT(true_miss, 0.3e-3);
  EXPECT_LT(true_miss, 3e-3);
  // The physics puts the tool where the true robot is (but for the
  // payload's sag on the servo).
  EXPECT_LT((X_true.translation() - X_expected.translation()).norm(), 0.06e-3);
  // Standing still, the repeatability term does not wander.
  (*cell)->StepFor(1.0);
  const Eigen::Isometry3d X_later =
      f.X_world_base.inverse() * *(*cell)->physics().X_world("tool");
  EXPECT_LT((X_later.translation() - X_true.translation()).norm(), 1e-6);
}

TEST(GraspOffsetTest, PhysicsHoldsTheWorkpieceAtTheDrawnGrasp) {
  const Scenario s = Default();
  auto cell = LockstepCell::Create(s);
  ASSERT_TRUE(cell.ok());
  const TwinErrors& e = (*cell)->errors();
  const ScenarioFrames f = *GetFrames(s);
  CellPhysics& p = (*cell)->physics();
  const Eigen::Isometry3d X_tool_wp =
      p.X_world("tool")->inverse() * *p.X_world("workpiece");
  EXPECT_TRUE(X_tool_wp.isApprox(f.X_tool_workpiece * e.grasp_offset, 1e-9));
  EXPECT_TRUE(X_tool_wp.isApprox(e.X_tool_workpiece, 1e-9));
  const double lateral = e.grasp_offset.translation().head<2>().norm();
  const double angle = Eigen::AngleAxisd(e.grasp_offset.linear()).angle();
  std::printf("seed %llu grasp offset: (%.3f, %.3f, %.3f) mm, %.3f deg\n",
              static_cast<unsigned long long>(s.seed()),
              e.grasp_offset.translation().x() * 1e3,
              e.grasp_offset.translation().y() * 1e3,
              e.grasp_offset.translation().z() * 1e3,
              angle / kinematics::kDegToRad);
  EXPECT_GT(lateral, 1e-4);  // something to find
  // The workpiece holes the probe would find are off their nominal places.
  const auto holes = p.WorkpieceHolesWorld();
  const Eigen::Isometry3d X_world_nominal =
      *p.X_world("tool") * f.X_tool_workpiece;
  const auto& h = s.workpiece().holes(0).position();
  const Eigen::Vector3d nominal =
      X_world_nominal * Eigen::Vector3d(h.x(), h.y(), h.z());
  EXPECT_GT((holes[0].p_world - nominal).norm(), 1e-4);
}

TEST(GraspOffsetTest, SizesAcrossSeedsAreTheScenarios) {
  const GraspError g = Default().workpiece().grasp();
  double x2 = 0, z2 = 0, max_angle = 0;
  const int n = 2000;
  for (int seed = 1; seed <= n; ++seed) {
    auto X = DrawGraspOffset(g, seed);
    ASSERT_TRUE(X.ok());
    x2 += std::pow(X->translation().x(), 2) + std::pow(X->translation().y(), 2);
    z2 += std::pow(X->translation().z(), 2);
    max_angle = std::max(max_angle, Eigen::AngleAxisd(X->linear()).angle());
  }
  EXPECT_NEAR(std::sqrt(x2 / (2 * n)), g.lateral_stddev_m(),
              0.05 * g.lateral_stddev_m());
  EXPECT_NEAR(std::sqrt(z2 / n), g.axial_stddev_m(), 0.05 * g.axial_stddev_m());
  EXPECT_LE(max_angle, g.max_angle_rad() + 1e-12);
  EXPECT_GT(max_angle, 0.9 * g.max_angle_rad());
  EXPECT_TRUE(DrawGraspOffset(g, 5)->isApprox(*DrawGraspOffset(g, 5)));
  EXPECT_FALSE(DrawGraspOffset(g, 5)->isApprox(*DrawGraspOffset(g, 6)));
}

// The bias field: seeded, smooth (markers 5 cm apart see nearly the same
// bias), the rms the scenario asks for, larger along depth.
TEST(TrackerBiasTest, SmoothSeededAndSized) {
  const Scenario s = Default();
  const TrackerBiasField& field = s.tracker().bias();
  const Eigen::Vector3d depth =
      *geometry::FromProto(s.tracker().depth_axis_world(), "depth");
  auto a = TrackerBias::Draw(field, depth, 11);
  auto b = TrackerBias::Draw(field, depth, 11);
  auto c = TrackerBias::Draw(field, depth, 12);
  ASSERT_TRUE(a.ok() && b.ok() && c.ok());
  const Eigen::Vector3d p(1.2, -0.4, 0.9);
  EXPECT_EQ(a->At(p), b->At(p));
  EXPECT_GT((a->At(p) - c->At(p)).norm(), 1e-6);
  EXPECT_TRUE(TrackerBias().At(p).isZero());

  // Over a 3 m cube, 50 seeds: rms per axis and the change over 5 cm.
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-1.5, 1.5);
  const Eigen::Vector3d lateral = depth.cross(Eigen::Vector3d::UnitZ()).normalized();
  double d2 = 0, l2 = 0, step2 = 0, b2 = 0;
  int n = 0;
  for (int seed = 1; seed <= 50; ++seed) {
    auto field_s = TrackerBias::Draw(field, depth, seed);
    for (int i = 0; i < 200; ++i) {
      const Eigen::Vector3d x(u(rng), u(rng), u(rng) + 1.5);
      const Eigen::Vector3d bx = field_s->At(x);
      const Eigen::Vector3d dir =
          Eigen::Vector3d(u(rng), u(rng), u(rng)).normalized();
      d2 += std::pow(bx.dot(depth), 2);
      l2 += std::pow(bx.dot(lateral), 2);
      b2 += bx.squaredNorm();
      step2 += (field_s->At(x + 0.05 * dir) - bx).squaredNorm();
      ++n;
    }
  }
  const double depth_rms = std::sqrt(d2 / n), lateral_rms = std::sqrt(l2 / n);
  const double step_rms = std::sqrt(step2 / n), bias_rms = std::sqrt(b2 / n);
  std::printf(
      "bias field over 50 seeds: rms depth %.3f mm, lateral %.3f mm; rms "
      "change over 5 cm %.4f mm (%.0f%% of the bias)\n",
      depth_rms * 1e3, lateral_rms * 1e3, step_rms * 1e3,
      100 * step_rms / bias_rms);
  EXPECT_NEAR(depth_rms, field.depth_rms_m(), 0.15 * field.depth_rms_m());
  EXPECT_NEAR(lateral_rms, field.lateral_rms_m(), 0.15 * field.lateral_rms_m());
  EXPECT_LT(step_rms, 0.15 * bias_rms);
}

// A GetPose-like mean of the ee_body position over 0.5 s (120 frames) keeps
// the bias and most of the correlated noise: the windows scatter as the
// AR(1) predicts, several times what white noise alone would leave.
TEST(TrackerBiasTest, AHalfSecondAverageKeepsTheBiasAndTheCorrelatedNoise) {
  const Scenario s = Default();
  auto cell = LockstepCell::Create(s);
  ASSERT_TRUE(cell.ok());
  devices::Tracker& tracker = (*cell)->tracker();
  CellPhysics& physics = (*cell)->physics();
  const Eigen::Isometry3d X_truth = *physics.X_world("ee_body");
  const auto& layout = tracker.bodies()[0].p_body_markers;
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
  Eigen::Vector3d bias = Eigen::Vector3d::Zero();
  for (const auto& m : layout) {
    centroid += m / layout.size();
    bias += tracker.bias().At(X_truth * m) / layout.size();
  }
  const Eigen::Vector3d depth = tracker.depth_axis_world();
  const int windows = 60, per_window = 120;
  std::vector<double> depth_errors;
  Eigen::Vector3d mean_error = Eigen::Vector3d::Zero();
  for (int w = 0; w < windows; ++w) {
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    for (int k = 0; k < per_window; ++k) {
      const devices::TrackedBody b = tracker.Measure(physics).bodies[0];
      ASSERT_TRUE(b.tracking_valid);
      sum += b.X_world_body * centroid - X_truth * centroid;
    }
    const Eigen::Vector3d e = sum / per_window;
    mean_error += e / windows;
    depth_errors.push_back((e - bias).dot(depth));
    // 1.5 s between windows: the next one is nearly independent.
    for (int k = 0; k < 360; ++k) tracker.Measure(physics);
  }
  double var = 0;
  for (double e : depth_errors) var += e * e / windows;
  const double window_sd = std::sqrt(var);
  // Prediction: the centroid of n markers has variance sigma^2 / n per
  // axis; of the correlated part (f sigma^2 / n) a mean over N frames with
  // correlation rho keeps (1/N) (1 + 2 sum_k (1 - k/N) rho^k); the white
  // part ((1 - f) sigma^2 / n) keeps 1/N.
  const double f = tracker.correlated_fraction(), rho = tracker.correlation_rho();
  const double n = layout.size(), N = per_window;
  double keep = 1;
  for (int k = 1; k < per_window; ++k) keep += 2 * (1 - k / N) * std::pow(rho, k);
  keep /= N;
  const double sd = s.tracker().depth_stddev_m();
  const double predicted =
      std::sqrt(f * sd * sd / n * keep + (1 - f) * sd * sd / n / N);
  const double white_only = sd / std::sqrt(n * N);
  std::printf(
      "0.5 s mean of ee_body: bias %.3f mm (depth %.3f), mean error over "
      "%d windows %.3f mm; window scatter along depth %.3f mm (AR(1) "
      "predicts %.3f, white noise alone %.3f)\n",
      bias.norm() * 1e3, bias.dot(depth) * 1e3, windows,
      mean_error.norm() * 1e3, window_sd * 1e3, predicted * 1e3,
      white_only * 1e3);
  EXPECT_GT(bias.norm(), 0.05e-3);
  // The averages sit on the bias (to the windows' scatter / sqrt(60)).
  EXPECT_LT((mean_error - bias).norm(), 4 * predicted / std::sqrt(windows) +
                                            1e-5);
  EXPECT_NEAR(window_sd, predicted, 0.3 * predicted);
  EXPECT_GT(window_sd, 3 * white_only);
}

TEST(TwinErrorsTest, LoaderNamesTheBadField) {
  Scenario s = Default();
  s.mutable_robot()->mutable_accuracy()->set_joint_zero_stddev_rad(-1);
  EXPECT_THAT(std::string(ValidateScenario(s).message()),
              HasSubstr("robot.accuracy.joint_zero_stddev_rad"));
  s = Default();
  s.mutable_robot()->mutable_accuracy()->set_repeatability_max_travel_rad(
      0.01);
  EXPECT_THAT(std::string(ValidateScenario(s).message()),
              HasSubstr("repeatability_min_travel_rad"));
  s = Default();
  s.mutable_workpiece()->mutable_grasp()->set_lateral_stddev_m(0.5);
  EXPECT_THAT(std::string(ValidateScenario(s).message()),
              HasSubstr("workpiece.grasp"));
  s = Default();
  s.mutable_tracker()->set_correlated_fraction(1.0);
  EXPECT_THAT(std::string(ValidateScenario(s).message()),
              HasSubstr("tracker.correlated_fraction"));
  s = Default();
  s.mutable_tracker()->set_correlation_time_s(0);
  EXPECT_THAT(std::string(ValidateScenario(s).message()),
              HasSubstr("tracker.correlation_time_s"));
  s = Default();
  s.mutable_tracker()->mutable_bias()->set_max_wavelength_m(0.5);
  EXPECT_THAT(std::string(ValidateScenario(s).message()),
              HasSubstr("tracker.bias.min_wavelength_m"));
  s = Default();
  s.mutable_tracker()->mutable_bias()->set_components(40);
  EXPECT_THAT(std::string(ValidateScenario(s).message()),
              HasSubstr("tracker.bias.components"));
}

}  // namespace
}  // namespace visforce::sim
