#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "libs/kinematics/kr210.h"
#include "sim/physics/cell_physics.h"
#include "sim/scenario_loader.h"

namespace visforce::sim {
namespace {

const std::string kDefaultPath =
    std::string(VISFORCE_SOURCE_DIR) + "/sim/scenarios/paper_default.textproto";

constexpr double kRsiCycleS = 0.004;

Scenario Default() {
  auto s = LoadScenarioFile(kDefaultPath);
  EXPECT_TRUE(s.ok()) << s.status();
  return s.ok() ? *s : Scenario();
}

std::unique_ptr<CellPhysics> Make(const Scenario& s) {
  auto p = CellPhysics::Create(s);
  EXPECT_TRUE(p.ok()) << p.status();
  return p.ok() ? std::move(*p) : nullptr;
}

Eigen::Isometry3d Translation(const Eigen::Vector3d& t) {
  Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
  X.translation() = t;
  return X;
}

// Drives the twin like the robot controller would: joint targets every RSI
// cycle, computed by IK from a workpiece pose in the mount frame. The
// physics is judged here, not the errors the product corrects, so the
// driver knows them: it commands the true robot (its link lengths and axis
// zeros) with the true grasp.
class Driver {
 public:
  explicit Driver(CellPhysics* p) : p_(p) {
    frames_ = *GetFrames(p->scenario());
    frames_.X_tool_workpiece = p->errors().X_tool_workpiece;
    seated_ = ComputeSeatedPose(p->scenario())->X_mount_workpiece;
  }

  // Joints placing the workpiece at X_mount_wp (nearest the current joints),
  // corrected for the servo's sag if CompensateSag() was called.
  geometry::Joints JointsFor(const Eigen::Isometry3d& X_mount_wp) const {
    const Eigen::Isometry3d X_base_tool =
        frames_.X_world_base.inverse() * frames_.X_world_mount * correction_ *
        X_mount_wp * frames_.X_tool_workpiece.inverse();
    auto q = p_->errors().robot.EncoderJointsFor(
        X_base_tool, frames_.X_flange_tool, p_->target_joints(),
        p_->travel());
    EXPECT_TRUE(q.ok()) << q.status();
    return q.ok() ? *q : p_->target_joints();
  }

  // Measures the static sag of the payload on the servo (actual vs
  // commanded, at rest) and corrects later commands by it, as a calibrated
  // robot program would. Valid while the orientation stays about the same.
  void CompensateSag() {
    Hold(0.2);
    const Eigen::Isometry3d sag =
        WorkpieceInMount() * CommandedWorkpieceInMount().inverse();
    correction_ = correction_ * sag.inverse();
  }

  // The seated pose shifted by `offset_mount` (mount frame).
  Eigen::Isometry3d Seated(const Eigen::Vector3d& offset_mount) const {
    return Translation(offset_mount) * seated_;
  }

  // Straight line (in the mount frame) to X_mount_wp at `speed` m/s.
  void MoveLinear(const Eigen::Isometry3d& to, double speed) {
    const Eigen::Isometry3d from =
        correction_.inverse() * CommandedWorkpieceInMount();
    const Eigen::Vector3d d = to.translation() - from.translation();
    const int n =
        std::max(1, static_cast<int>(std::ceil(d.norm() / speed / kRsiCycleS)));
    const Eigen::Quaterniond q0(from.linear()), q1(to.linear());
    for (int i = 1; i <= n; ++i) {
      const double s = static_cast<double>(i) / n;
      Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
      X.linear() = q0.slerp(s, q1).toRotationMatrix();
      X.translation() = from.translation() + s * d;
      Cycle(JointsFor(X));
    }
  }

  void Cycle(const geometry::Joints& q) {
    ASSERT_TRUE(p_->SetJoints(q, kRsiCycleS).ok());
    p_->StepFor(kRsiCycleS);
  }

  void Hold(double seconds) {
    const int n = static_cast<int>(std::lround(seconds / kRsiCycleS));
    for (int i = 0; i < n; ++i) Cycle(p_->target_joints());
  }

  Eigen::Isometry3d WorkpieceInMount() const {
    return frames_.X_world_mount.inverse() * *p_->X_world("workpiece");
  }
  // The commanded workpiece pose (from the joints through the true robot,
  // no servo deflection).
  Eigen::Isometry3d CommandedWorkpieceInMount() const {
    return frames_.X_world_mount.inverse() * frames_.X_world_base *
           p_->errors().robot.X_base_flange(p_->target_joints(),
                                            p_->travel()) *
           frames_.X_flange_tool * frames_.X_tool_workpiece;
  }

  const ScenarioFrames& frames() const { return frames_; }
  const kinematics::Kr210Kinematics& kin() const { return kin_; }

 private:
  CellPhysics* p_;
  ScenarioFrames frames_;
  Eigen::Isometry3d seated_;
  Eigen::Isometry3d correction_ = Eigen::Isometry3d::Identity();
  kinematics::Kr210Kinematics kin_ = *kinematics::Kr210Kinematics::Create();
};

// Gravity wrench expected at rest, from the true sensor pose (independent
// of MuJoCo: mass, centre of mass and gravity from the scenario).
geometry::Wrench ExpectedStatic(const CellPhysics& p) {
  const Scenario& s = p.scenario();
  const Eigen::Isometry3d X_world_sensor = *p.X_world("sensor");
  const Eigen::Isometry3d X_sensor_wp =
      X_world_sensor.inverse() * *p.X_world("workpiece");
  const auto& c = s.workpiece().p_workpiece_com();
  const Eigen::Vector3d c_sensor =
      X_sensor_wp * Eigen::Vector3d(c.x(), c.y(), c.z());
  geometry::Wrench w;
  w.force = s.workpiece().mass_kg() * X_world_sensor.linear().transpose() *
            GravityWorld(s);
  w.torque = c_sensor.cross(w.force);
  return w;
}

// The plate boxes tile the face except the open squares around the pin
// holes, without overlaps; the bore walls close each square.
TEST(ModelXmlTest, PlateTilesTheFaceAroundThePinHoles) {
  const Scenario s = Default();
  auto frames = GetFrames(s);
  ASSERT_TRUE(frames.ok());
  auto model = BuildModelXml(s, *frames, Eigen::Isometry3d::Identity(),
                             s.physics_step_s(), PhysicsOptions());
  ASSERT_TRUE(model.ok()) << model.status();
  const ModelInfo& info = model->info;
  const double sx = s.workpiece().size_m().x(), sy = s.workpiece().size_m().y();
  double area = 0;
  for (const auto& b : info.plate_boxes) area += (b[1] - b[0]) * (b[3] - b[2]);
  double open = 0;
  for (const PinInfo& pin : info.pins) {
    open += 4 * pin.open_half_side_m * pin.open_half_side_m;
    // Bore inside the open square, the square inside the wall ring's outer
    // circle (wall 4 mm).
    EXPECT_GT(pin.open_half_side_m, pin.bore_radius_m);
    EXPECT_LT(pin.open_half_side_m * std::sqrt(2.0), pin.bore_radius_m + 0.004);
    for (const auto& b : info.plate_boxes) {
      const double ox =
          std::min(b[1], pin.p_workpiece.x() + pin.open_half_side_m) -
          std::max(b[0], pin.p_workpiece.x() - pin.open_half_side_m);
      const double oy =
          std::min(b[3], pin.p_workpiece.y() + pin.open_half_side_m) -
          std::max(b[2], pin.p_workpiece.y() - pin.open_half_side_m);
      EXPECT_FALSE(ox > 1e-12 && oy > 1e-12)
          << "a plate box covers " << pin.hole;
    }
  }
  EXPECT_NEAR(area + open, sx * sy, 1e-12);
  for (size_t i = 0; i < info.plate_boxes.size(); ++i) {
    for (size_t j = i + 1; j < info.plate_boxes.size(); ++j) {
      const auto& a = info.plate_boxes[i];
      const auto& b = info.plate_boxes[j];
      const double ox = std::min(a[1], b[1]) - std::max(a[0], b[0]);
      const double oy = std::min(a[3], b[3]) - std::max(a[2], b[2]);
      EXPECT_FALSE(ox > 1e-12 && oy > 1e-12) << i << " overlaps " << j;
    }
  }
  EXPECT_LE(info.plate_boxes.size(), 10u);
}

TEST(CellPhysicsTest, CreatesFromTheDefaultScenario) {
  auto p = Make(Default());
  ASSERT_NE(p, nullptr);
  EXPECT_DOUBLE_EQ(p->time_s(), 0);
  EXPECT_DOUBLE_EQ(p->step_s(), p->scenario().physics_step_s());
  ASSERT_EQ(p->model_info().pins.size(), 2u);
  // Ø7 pin in a Ø7 hole: the physics widens the bore to 7.1 mm.
  EXPECT_NEAR(p->model_info().pins[0].bore_radius_m, 0.00355, 1e-12);
  for (const char* body : {"ee_body", "probe_body", "tool", "sensor",
                           "workpiece", "mount", "flange"}) {
    EXPECT_TRUE(p->X_world(body).ok()) << body;
  }
  EXPECT_EQ(p->X_world("elbow").status().code(), absl::StatusCode::kNotFound);
  // The simulated flange sits where the joints put it, but for the servo's
  // sag under the 30 kg payload (tens of micrometres, like a real robot).
  const Eigen::Isometry3d d =
      p->X_world("flange_command")->inverse() * *p->X_world("flange");
  std::printf("payload sag at the flange: %.1f um, %.4f mrad\n",
              d.translation().norm() * 1e6,
              Eigen::AngleAxisd(d.linear()).angle() * 1e3);
  EXPECT_LT(d.translation().norm(), 1e-4);
  EXPECT_GT(d.translation().norm(), 1e-7);  // the servo is not rigid
  EXPECT_LT(Eigen::AngleAxisd(d.linear()).angle(), 1e-3);
  // Frames chain as the scenario says: ee_body = tool * X_tool_eebody.
  const ScenarioFrames f = *GetFrames(p->scenario());
  EXPECT_TRUE(p->X_world("ee_body")->isApprox(
      *p->X_world("tool") * f.X_tool_eebody, 1e-12));
  EXPECT_TRUE(p->X_world("sensor")->isApprox(
      *p->X_world("flange") * f.X_flange_sensor, 1e-12));
  EXPECT_EQ(p->contact_count(), 0);
}

TEST(CellPhysicsTest, RejectsBadInputs) {
  Scenario s = Default();
  s.mutable_workpiece()->set_mass_kg(-1);
  EXPECT_EQ(CellPhysics::Create(s).status().code(),
            absl::StatusCode::kInvalidArgument);
  // A pin hole too near the plate edge for the bore geometry.
  s = Default();
  for (auto* holes : {s.mutable_workpiece()->mutable_holes(),
                      s.mutable_mount()->mutable_holes()}) {
    (*holes)[0].mutable_position()->set_x(-0.2163);
  }
  auto bad = CellPhysics::Create(s);
  EXPECT_EQ(bad.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(bad.status().message()),
              ::testing::HasSubstr("hole_01"));
  auto p = Make(Default());
  geometry::Joints q = p->joints();
  q[2] = std::nan("");
  EXPECT_EQ(p->SetJoints(q).code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(p->SetJoints(p->joints(), -1).code(),
            absl::StatusCode::kInvalidArgument);
  Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
  X.linear() *= 2;
  EXPECT_FALSE(p->SetProbePose(X).ok());
}

// The sensor reads the payload's weight m g and its moment c x m g in at
// least four orientations (MuJoCo's sign flipped to the ATI convention).
TEST(CellPhysicsTest, StaticPayloadReadsWeightAndMoment) {
  const Scenario s = Default();
  auto p = Make(s);
  ASSERT_NE(p, nullptr);
  Driver drive(p.get());
  const geometry::Joints q0 = p->joints();
  const std::vector<geometry::Joints> configs = {
      q0,
      {q0[0], q0[1], q0[2], q0[3] + 0.9, q0[4] + 0.6, q0[5] - 1.2},
      {q0[0] + 0.3, q0[1] - 0.1, q0[2] - 0.2, q0[3] - 1.2, q0[4] + 1.5,
       q0[5] + 2.0},
      {q0[0] - 0.2, q0[1] + 0.1, q0[2], q0[3] + 2.5, q0[4] + 0.9, q0[5]},
      {q0[0], q0[1], q0[2], q0[3], q0[4] + 1.6, q0[5] + 3.0},
  };
  const double mg = s.workpiece().mass_kg() * kStandardGravity;
  std::vector<Eigen::Vector3d> directions;
  for (size_t k = 0; k < configs.size(); ++k) {
    // Move there in 1.5 s and let it settle.
    ASSERT_TRUE(p->SetJoints(configs[k], 1.5).ok());
    p->StepFor(1.5 + 0.5);
    const geometry::Wrench expected = ExpectedStatic(*p);
    const geometry::Wrench got = p->F_sensor();
    const double moment = expected.torque.norm();
    std::printf(
        "config %zu: F = (%.3f %.3f %.3f) N (|F - mg| = %.4f N), "
        "T = (%.3f %.3f %.3f) N·m (err %.5f of %.2f)\n",
        k, got.force.x(), got.force.y(), got.force.z(),
        (got.force - expected.force).norm(), got.torque.x(), got.torque.y(),
        got.torque.z(), (got.torque - expected.torque).norm(), moment);
    EXPECT_NEAR(got.force.norm(), mg, 0.01 * mg);
    EXPECT_LT((got.force - expected.force).norm(), 0.01 * mg) << k;
    EXPECT_LT((got.torque - expected.torque).norm(), 0.01 * moment) << k;
    EXPECT_GT(moment, 10.0);  // a moment worth checking
    EXPECT_EQ(p->contact_count(), 0);
    // The load pulls the sensor down (world), whatever the orientation.
    const Eigen::Vector3d f_world = p->X_world("sensor")->linear() * got.force;
    EXPECT_NEAR(f_world.z(), -mg, 0.01 * mg);
    EXPECT_LT(f_world.head<2>().norm(), 0.01 * mg);
    directions.push_back(got.force.normalized());
  }
  // The orientations really differ (gravity seen from different sides).
  double spread = 0;
  for (const auto& a : directions) {
    for (const auto& b : directions)
      spread = std::max(spread, std::acos(std::clamp(a.dot(b), -1.0, 1.0)));
  }
  EXPECT_GT(spread, 60 * kinematics::kDegToRad);
}

// The servo's damper acts on the velocity relative to the command, so a
// steady move tracks the commanded pose (but for the static sag).
TEST(CellPhysicsTest, SteadyMotionTracksTheCommand) {
  auto p = Make(Default());
  Driver drive(p.get());
  const Eigen::Isometry3d start = drive.WorkpieceInMount();
  drive.MoveLinear(Translation(Eigen::Vector3d(0.05, -0.03, -0.06)) * start,
                   0.1);
  drive.Hold(0.2);
  // The static sag, constant while the orientation is.
  const Eigen::Vector3d sag = drive.WorkpieceInMount().translation() -
                              drive.CommandedWorkpieceInMount().translation();
  const Eigen::Isometry3d here = drive.CommandedWorkpieceInMount();
  const Eigen::Isometry3d to =
      Translation(Eigen::Vector3d(0.0, 0.04, 0.02)) * here;
  const Eigen::Vector3d d = to.translation() - here.translation();
  const int n = static_cast<int>(d.norm() / 0.1 / kRsiCycleS);
  double worst = 0;
  for (int i = 1; i <= n; ++i) {
    Eigen::Isometry3d X = here;
    X.translation() += d * i / n;
    drive.Cycle(drive.JointsFor(X));
    if (i > n / 3) {
      worst = std::max(worst,
                       (drive.WorkpieceInMount().translation() -
                        drive.CommandedWorkpieceInMount().translation() - sag)
                           .norm());
    }
  }
  std::printf("tracking error at 0.1 m/s: %.2f um (static sag %.1f um)\n",
              worst * 1e6, sag.norm() * 1e6);
  // A mocap target (no velocity) would make it trail by 2 * 5 ms * 0.1 m/s
  // = 1 mm.
  EXPECT_LT(worst, 20e-6);
}

// Pressing the face onto the mount with a force loop along tool z gives the
// commanded normal force, and the sensor sees it on top of gravity.
TEST(CellPhysicsTest, FaceContactGivesTheCommandedForce) {
  const Scenario s = Default();
  auto p = Make(s);
  Driver drive(p.get());
  // Pins go into their holes on the way: come in straight along the axis,
  // corrected for the payload's sag (so the faces meet flat).
  drive.MoveLinear(drive.Seated(Eigen::Vector3d(0, 0, 0.05)), 0.1);
  drive.CompensateSag();
  drive.MoveLinear(drive.Seated(Eigen::Vector3d(0, 0, 0.0003)), 0.1);
  drive.Hold(0.1);
  EXPECT_EQ(p->contact_count(), 0);
  const geometry::Wrench gravity = ExpectedStatic(*p);

  constexpr double kCommandN = 50;
  // Loop gain per cycle K * kGain * cycle ~ 0.3 for the ~8e6 N/m cell.
  constexpr double kGain = 1e-5;  // m/s per N
  for (int i = 0; i < 500; ++i) {
    // The mount pushes the workpiece back along -tool z.
    const double normal = -p->F_contact_tool().force.z();
    const double v = std::clamp(kGain * (kCommandN - normal), -0.001, 0.001);
    auto J = drive.kin().GeometricJacobian(p->target_joints(),
                                           drive.frames().X_flange_tool);
    ASSERT_TRUE(J.ok());
    auto X_base_tool =
        drive.kin().Forward(p->target_joints(), drive.frames().X_flange_tool);
    Eigen::Matrix<double, 6, 1> twist = Eigen::Matrix<double, 6, 1>::Zero();
    twist.head<3>() = X_base_tool->linear().col(2) * v * kRsiCycleS;
    const Eigen::Matrix<double, 6, 1> dq = J->fullPivLu().solve(twist);
    geometry::Joints q = p->target_joints();
    for (int j = 0; j < 6; ++j) q[j] += dq[j];
    drive.Cycle(q);
  }
  const geometry::Wrench f0 = p->F_contact_tool();
  const double normal = -f0.force.z();
  std::printf(
      "face contact: normal %.3f N (command %.0f), lateral %.3f N, "
      "%d contacts, gap %.1f um\n",
      normal, kCommandN, f0.force.head<2>().norm(), p->contact_count(),
      p->PinStates()[0].gap_m * 1e6);
  EXPECT_NEAR(normal, kCommandN, 0.05 * kCommandN);
  EXPECT_LT(f0.force.head<2>().norm(), 0.05 * kCommandN);
  EXPECT_FALSE(p->BuffersOverflowed());
  for (const PinState& pin : p->PinStates()) {
    EXPECT_TRUE(pin.seated) << pin.hole;
    EXPECT_LT(pin.lateral_offset_m, 1e-4) << pin.hole;
  }
  // Position-controlled 10 um further: the force rise is the cell's
  // stiffness (the servo's, in series with the much stiffer contacts).
  {
    auto J = drive.kin().GeometricJacobian(p->target_joints(),
                                           drive.frames().X_flange_tool);
    auto X_base_tool =
        drive.kin().Forward(p->target_joints(), drive.frames().X_flange_tool);
    Eigen::Matrix<double, 6, 1> twist = Eigen::Matrix<double, 6, 1>::Zero();
    twist.head<3>() = X_base_tool->linear().col(2) * 10e-6;
    const Eigen::Matrix<double, 6, 1> dq = J->fullPivLu().solve(twist);
    geometry::Joints q = p->target_joints();
    for (int j = 0; j < 6; ++j) q[j] += dq[j];
    const double before = -p->F_contact_tool().force.z();
    drive.Cycle(q);
    drive.Hold(0.1);
    const double stiffness = (-p->F_contact_tool().force.z() - before) / 10e-6;
    std::printf("cell stiffness along the tool axis: %.3g N/m\n", stiffness);
    EXPECT_GT(stiffness, 3e6);
    EXPECT_LT(stiffness, 3e7);
    geometry::Joints back = p->target_joints();
    for (int j = 0; j < 6; ++j) back[j] -= dq[j];
    drive.Cycle(back);
    drive.Hold(0.1);
  }
  // The sensor reads gravity plus the contact force (in sensor axes).
  const geometry::Wrench f = p->F_contact_tool();
  const Eigen::Isometry3d X_sensor_tool =
      p->X_world("sensor")->inverse() * *p->X_world("tool");
  const Eigen::Vector3d contact_sensor = X_sensor_tool.linear() * f.force;
  const Eigen::Vector3d reading = p->F_sensor().force - gravity.force;
  std::printf(
      "sensor minus gravity: (%.3f %.3f %.3f), contact in sensor: "
      "(%.3f %.3f %.3f)\n",
      reading.x(), reading.y(), reading.z(), contact_sensor.x(),
      contact_sensor.y(), contact_sensor.z());
  EXPECT_LT((reading - contact_sensor).norm(), 0.02 * kCommandN);
}

// The payload's sag on the servo stays inside the pin clearance, so an
// insertion commanded straight onto the true seat (no sag correction, no
// compliance) slides the bores over the pins down to the face untouched.
TEST(CellPhysicsTest, AlignedInsertionSeatsDespiteTheSag) {
  auto p = Make(Default());
  Driver drive(p.get());
  drive.MoveLinear(drive.Seated(Eigen::Vector3d(0, 0, 0.030)), 0.1);
  drive.Hold(0.2);
  const PinInfo& info = p->model_info().pins[0];
  const double clearance = info.bore_radius_m - info.pin_radius_m;
  double offset = 0;
  for (const PinState& pin : p->PinStates()) {
    offset = std::max(offset, pin.lateral_offset_m);
  }
  const Eigen::Isometry3d sag =
      p->X_world("flange_command")->inverse() * *p->X_world("flange");
  double peak = 0;
  for (double z = 0.030; z > 0.0001; z -= 0.005 * kRsiCycleS) {
    drive.Cycle(drive.JointsFor(drive.Seated(Eigen::Vector3d(0, 0, z))));
    peak = std::max(peak, p->F_contact_world_at_workpiece().force.norm());
  }
  drive.Cycle(drive.JointsFor(drive.Seated(Eigen::Vector3d(0, 0, 0.0001))));
  drive.Hold(0.1);
  std::printf(
      "sag %.1f um at the flange; hole centres %.1f um off the pin axes "
      "(radial clearance %.1f um); peak contact on the way down %.2f N\n",
      sag.translation().norm() * 1e6, offset * 1e6, clearance * 1e6, peak);
  EXPECT_LT(offset, clearance - 5e-6);
  EXPECT_LT(peak, 1.0);
  for (const PinState& pin : p->PinStates()) {
    EXPECT_TRUE(pin.seated) << pin.hole;
  }
}

// A position-controlled descent 2 mm off the pin axes lands the hole edges
// on the cones, which push the workpiece back towards the axes.
TEST(CellPhysicsTest, PinConePushesTowardsTheAxis) {
  auto p = Make(Default());
  Driver drive(p.get());
  const Eigen::Vector3d off(0.002, 0, 0);  // mount frame
  drive.MoveLinear(drive.Seated(off + Eigen::Vector3d(0, 0, 0.030)), 0.1);
  drive.CompensateSag();
  drive.MoveLinear(drive.Seated(off + Eigen::Vector3d(0, 0, 0.030)), 0.1);
  drive.Hold(0.05);
  ASSERT_EQ(p->contact_count(), 0);
  for (const PinState& pin : p->PinStates()) {
    EXPECT_NEAR(pin.lateral_offset_m, 0.002, 1e-5);
    EXPECT_FALSE(pin.engaged);
  }
  // Down at 2 mm/s until the contact force, held still, stays above 20 N
  // (the first touch's transient passes it on the way).
  double height = 0.030;
  Eigen::Vector3d f_world = Eigen::Vector3d::Zero();
  while (height > 0.010) {
    height -= 0.002 * kRsiCycleS;
    drive.MoveLinear(drive.Seated(off + Eigen::Vector3d(0, 0, height)), 1.0);
    if (p->F_contact_world_at_workpiece().force.norm() <= 20) continue;
    drive.Hold(0.05);
    if (p->F_contact_world_at_workpiece().force.norm() > 20) break;
  }
  drive.Hold(0.1);
  f_world = p->F_contact_world_at_workpiece().force;
  const Eigen::Matrix3d R_mount_world =
      drive.frames().X_world_mount.linear().transpose();
  const Eigen::Vector3d f_mount = R_mount_world * f_world;
  const Eigen::Vector3d lateral(f_mount.x(), f_mount.y(), 0);
  const auto pins = p->PinStates();
  // Towards the axes = against the lateral offset of the holes.
  const Eigen::Vector3d towards = -pins[0].lateral_offset_mount.normalized();
  std::printf(
      "cone contact at gap %.2f mm: F_mount = (%.2f %.2f %.2f) N, "
      "%d contacts, engagement %.2f mm\n",
      pins[0].gap_m * 1e3, f_mount.x(), f_mount.y(), f_mount.z(),
      p->contact_count(), pins[0].engagement_m * 1e3);
  // Each contact is a bore wall on a cone: its normal is the cone's, at
  // the half angle atan((3.5 - 0.5) / 10) from the radial direction.
  const double half_angle = std::atan((0.0035 - 0.0005) / 0.010);
  for (const auto& c : p->Contacts()) {
    const Eigen::Vector3d n = R_mount_world * c.normal_world;
    const Eigen::Vector3d f = R_mount_world * c.force_world;
    std::printf(
        "  %s on %s: normal (%.3f %.3f %.3f), force (%.2f %.2f %.2f) "
        "N, penetration %.3f um\n",
        c.workpiece_geom.c_str(), c.other_geom.c_str(), n.x(), n.y(), n.z(),
        f.x(), f.y(), f.z(), c.penetration_m * 1e6);
    EXPECT_THAT(c.other_geom, ::testing::StartsWith("pin"));
    EXPECT_THAT(c.workpiece_geom, ::testing::StartsWith("bore"));
    EXPECT_NEAR(n.z(), std::sin(half_angle), 0.01);
    EXPECT_GT(n.head<2>().dot(towards.head<2>()), 0.9);
  }
  EXPECT_GT(f_mount.z(), 0.1 * lateral.norm());  // pushed back off the pins
  EXPECT_GT(lateral.dot(towards), 0.9 * lateral.norm());
  EXPECT_GT(lateral.norm(), 5);
  // The hole edge sits on the cone: the pin tip is inside the hole, the
  // shank is not.
  // Where: the bore wall (radius 3.55 mm) meets the cone 2 mm off axis at
  // radius 1.55 mm, (1.55 - 0.5) / tan(half angle) = 3.5 mm below the tip.
  for (const PinState& pin : pins) {
    EXPECT_TRUE(pin.engaged) << pin.hole;
    EXPECT_NEAR(
        pin.engagement_m,
        (p->model_info().pins[0].bore_radius_m - pin.lateral_offset_m -
         0.0005) /
            std::tan(half_angle),
        5e-5)
        << pin.hole;
    EXPECT_FALSE(pin.seated);
  }
  // In tool axes too (the paper's Fig. 11 frame).
  const Eigen::Matrix3d R_tool_world = p->X_world("tool")->linear().transpose();
  const Eigen::Vector3d towards_tool =
      R_tool_world * drive.frames().X_world_mount.linear() * towards;
  EXPECT_GT(p->F_contact_tool().force.dot(towards_tool), 5);
}

// Lateral compliance in the test loop lets the cones guide the workpiece
// from 2 mm off onto the pins, down to the mount face.
TEST(CellPhysicsTest, CompliantDescentSeatsOnThePins) {
  auto p = Make(Default());
  Driver drive(p.get());
  // 2.5 mm off the axes, 1 mm above where the hole edges meet the cones.
  Eigen::Vector3d pos(0.002, -0.0015, 0.0243);
  drive.MoveLinear(drive.Seated(pos), 0.1);
  const Eigen::Matrix3d R_mount_world =
      drive.frames().X_world_mount.linear().transpose();
  double peak = 0;
  int last_contact = -1000;
  for (int i = 0; i < 5000; ++i) {
    const Eigen::Vector3d f =
        R_mount_world * p->F_contact_world_at_workpiece().force;
    peak = std::max(peak, f.norm());
    // Admittance: lateral velocity along the lateral force, descent
    // slowing with the contact force. The cell is ~8e6 N/m and the loop
    // runs every 4 ms, so in contact the gains keep K * gain * cycle below
    // 0.5; out of contact (on the shanks) it descends faster.
    if (f.norm() > 0) last_contact = i;
    const double v_max = i - last_contact < 25 ? 0.001 : 0.005;
    pos.x() += 1e-5 * f.x() * kRsiCycleS;
    pos.y() += 1e-5 * f.y() * kRsiCycleS;
    pos.z() -= v_max * std::clamp(1 - f.norm() / 80, 0.0, 1.0) * kRsiCycleS;
    drive.Cycle(drive.JointsFor(drive.Seated(pos)));
    if (p->PinStates()[0].seated && p->PinStates()[1].seated && f.z() > 15) {
      break;
    }
  }
  drive.Hold(0.1);
  const auto pins = p->PinStates();
  std::printf(
      "seated %d %d: lateral %.1f / %.1f um, gap %.1f um, tilt %.4f "
      "deg, peak contact %.1f N, t = %.2f s\n",
      pins[0].seated, pins[1].seated, pins[0].lateral_offset_m * 1e6,
      pins[1].lateral_offset_m * 1e6, pins[0].gap_m * 1e6,
      pins[0].tilt_rad / kinematics::kDegToRad, peak, p->time_s());
  for (const PinState& pin : pins) {
    EXPECT_TRUE(pin.seated) << pin.hole;
    EXPECT_LT(pin.lateral_offset_m, 1e-4) << pin.hole;
  }
  // Hole centres now coincide with the mount holes (to the bore clearance
  // plus the soft contact).
  const auto wp = p->WorkpieceHolesWorld();
  const auto mt = p->MountHolesWorld();
  ASSERT_EQ(wp.size(), mt.size());
  for (size_t i = 0; i < wp.size(); ++i) {
    EXPECT_EQ(wp[i].name, mt[i].name);
    EXPECT_LT((wp[i].p_world - mt[i].p_world).norm(), 2e-4) << wp[i].name;
    EXPECT_LT(wp[i].axis_world.dot(mt[i].axis_world), -0.9999);
  }
}

// With room for 2 contacts, a face pressed flat (~30 contacts) overflows
// MuJoCo's contact list, and the physics says so.
TEST(CellPhysicsTest, BuffersOverflowedTellsOfDroppedContacts) {
  PhysicsOptions options;
  options.max_contacts = 2;
  auto p = CellPhysics::Create(Default(), options);
  ASSERT_TRUE(p.ok()) << p.status();
  Driver drive(p->get());
  drive.Hold(0.05);
  EXPECT_FALSE((*p)->BuffersOverflowed());  // free
  drive.MoveLinear(drive.Seated(Eigen::Vector3d(0, 0, 0.002)), 0.1);
  drive.MoveLinear(drive.Seated(Eigen::Vector3d(0, 0, -40e-6)), 0.01);
  drive.Hold(0.05);
  EXPECT_TRUE((*p)->BuffersOverflowed());
  EXPECT_LE((*p)->contact_count(), 2);
}

TEST(CellPhysicsTest, IsDeterministic) {
  const Scenario s = Default();
  auto a = Make(s);
  auto b = Make(s);
  for (auto* p : {a.get(), b.get()}) {
    Driver drive(p);
    drive.MoveLinear(drive.Seated(Eigen::Vector3d(0.001, 0, 0.017)), 0.1);
    drive.Hold(0.1);
  }
  EXPECT_EQ(a->F_sensor().force, b->F_sensor().force);
  EXPECT_EQ(a->F_sensor().torque, b->F_sensor().torque);
  EXPECT_EQ(a->X_world("workpiece")->matrix(),
            b->X_world("workpiece")->matrix());
  EXPECT_GT(a->contact_count(), 0);
}

TEST(CellPhysicsTest, StepForDoesNotDrift) {
  auto p = Make(Default());
  for (int i = 0; i < 300; ++i) p->StepFor(0.0012);  // not a whole step
  EXPECT_NEAR(p->time_s(), 0.36, 0.5 * p->step_s() + 1e-9);
  p->Step();
  EXPECT_NEAR(p->time_s(), 0.36 + p->step_s(), 0.5 * p->step_s() + 1e-9);
}

TEST(CellPhysicsTest, ProbeIsWhereTheCallerPutsIt) {
  auto p = Make(Default());
  Eigen::Isometry3d X = Translation(Eigen::Vector3d(1.0, 0.2, 0.9));
  X.linear() = Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, 3).normalized())
                   .toRotationMatrix();
  ASSERT_TRUE(p->SetProbePose(X).ok());
  p->StepFor(0.01);
  EXPECT_TRUE(p->X_world("probe_body")->isApprox(X));
}

// The real-time twin's robot: axes that change every 4 ms RSI cycle, handed
// to the physics once per 2 ms chunk. Stepped, the payload rings on the F/T
// weld; through the arm's low-pass it reads its weight with the small drag
// of a moving arm, and at rest sits exactly on the axes again.
struct StairRun {
  double worst_moving_n = 0;  // max |F - F_rest| while A1 turns steadily
  double worst_rest_n = 0;    // the same over the last 0.1 s after the stop
  geometry::Joints rest_error{};
};

StairRun RunStairs(double smoothing_hz) {
  StairRun run;
  auto p = Make(Default());
  EXPECT_TRUE(p->SetArmSmoothing(smoothing_hz).ok());
  const geometry::Joints q0 = p->joints();
  const Eigen::Vector3d f_rest = p->F_sensor().force;
  geometry::Joints q = q0;
  constexpr double kRate = 0.1;  // rad/s on A1: ~0.2 m/s at the payload
  constexpr double kChunkS = 0.002;
  for (int chunk = 0; chunk < 400; ++chunk) {
    if (chunk % 2 == 0 && chunk < 300) q[0] += kRate * kRsiCycleS;
    EXPECT_TRUE(p->SetJoints(q, kChunkS).ok());
    p->StepFor(kChunkS);
    const double dF = (p->F_sensor().force - f_rest).norm();
    if (chunk > 100 && chunk < 300) {
      run.worst_moving_n = std::max(run.worst_moving_n, dF);
    }
    if (chunk >= 350) run.worst_rest_n = std::max(run.worst_rest_n, dF);
  }
  for (int i = 0; i < 6; ++i) run.rest_error[i] = p->joints()[i] - q[i];
  return run;
}

TEST(CellPhysicsTest, ArmSmoothingStopsTheRingingOfAxesInSteps) {
  const StairRun stepped = RunStairs(0);
  const StairRun smooth = RunStairs(50);
  std::printf("A1 at 0.1 rad/s in 4 ms steps: |dF| %.0f N stepped, %.1f N "
              "through a 50 Hz arm; at rest %.2f N\n",
              stepped.worst_moving_n, smooth.worst_moving_n,
              smooth.worst_rest_n);
  EXPECT_GT(stepped.worst_moving_n, 300);  // what the twin read before
  // The sensor's 1 ms front end sees the arm's residual 250 Hz ripple, ~10 N
  // at this speed (single steps sampled at the chunk's end hit its quiet
  // phase: 0.7 N).
  EXPECT_LT(smooth.worst_moving_n, 15);
  EXPECT_LT(smooth.worst_rest_n, 1);
  for (int i = 0; i < 6; ++i) EXPECT_EQ(smooth.rest_error[i], 0) << i;
}

TEST(CellPhysicsTest, ArmSmoothingRefusesABadCorner) {
  auto p = Make(Default());
  EXPECT_EQ(p->SetArmSmoothing(-1).code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(p->SetArmSmoothing(std::nan("")).code(),
            absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace visforce::sim
