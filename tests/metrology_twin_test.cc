// The probe procedure of the paper (§3.2, §5.1) through the real processes
// on loopback: visforce-cellsim (its operator pivots the probe and puts it
// into each hole), tracking (NatNet from the twin), calibration (the pivot
// solve and its store), metrology (the procedure) and planning (the
// registration of the two measured hole sets). Everything is judged against
// the twin's ground truth. The figures are printed for the report; the
// same procedure over many seeds runs in services/metrology/
// probe_accuracy_test.cc on the twin's tracker model.
#include <gmock/gmock.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include <Eigen/Geometry>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_replace.h"
#include "libs/geometry/proto_conversions.h"
#include "tests/twin_processes.h"
#include "visforce/v1/cellsim.grpc.pb.h"
#include "visforce/v1/metrology.grpc.pb.h"
#include "visforce/v1/planning.grpc.pb.h"

namespace visforce::testing {
namespace {

using ::testing::HasSubstr;

constexpr double kMm = 1e-3;
constexpr double kDeg = M_PI / 180;
constexpr int kHoles = 8;              // the paper's 8 + 8 (Table 1)
constexpr double kTremorM = 0.02e-3;   // a hand holding the ball in a hole
const Eigen::Vector3d kDepth = Eigen::Vector3d(0.6, 0.8, 0).normalized();

Eigen::Vector3d Vec(const v1::Vector3& v) { return {v.x(), v.y(), v.z()}; }

std::string TempDb(const std::string& name) {
  const std::string path =
      absl::StrCat(::testing::TempDir(), "/", getpid(), "_", name, ".db");
  unlink(path.c_str());
  return path;
}

class Twin {
 public:
  explicit Twin(std::shared_ptr<grpc::Channel> channel)
      : stub_(v1::CellSimService::NewStub(std::move(channel))) {}
  void Place(const std::string& hole, double tremor_m) {
    grpc::ClientContext c;
    v1::PlaceProbeRequest request;
    request.set_hole(hole);
    request.set_tremor_m(tremor_m);
    v1::ProbeState state;
    const grpc::Status s = stub_->PlaceProbe(&c, request, &state);
    ASSERT_TRUE(s.ok()) << hole << ": " << s.error_message();
  }
  void Pivot() {
    grpc::ClientContext c;
    v1::ProbeState state;
    const grpc::Status s = stub_->PivotProbe(&c, {}, &state);
    ASSERT_TRUE(s.ok()) << s.error_message();
  }
  void Remove() {
    grpc::ClientContext c;
    v1::ProbeState state;
    ASSERT_TRUE(stub_->RemoveProbe(&c, {}, &state).ok());
  }
  v1::GroundTruth Truth() {
    grpc::ClientContext c;
    v1::GroundTruth truth;
    EXPECT_TRUE(stub_->GetGroundTruth(&c, {}, &truth).ok());
    return truth;
  }

 private:
  std::unique_ptr<v1::CellSimService::Stub> stub_;
};

// The operator's side of MeasurePointSet: at each prompt, put the probe
// into the hole named by the point.
grpc::Status MeasureSet(v1::MetrologyService::Stub& metrology, Twin& twin,
                        const v1::MeasurePointSetRequest& request,
                        v1::PointSet* completed) {
  grpc::ClientContext c;
  auto reader = metrology.MeasurePointSet(&c, request);
  v1::MeasurePointSetEvent e;
  int prompts = 0;
  while (reader->Read(&e)) {
    if (e.has_prompt()) {
      twin.Place(request.point_names(prompts++), kTremorM);
    } else if (e.has_completed()) {
      *completed = e.completed();
    }
  }
  return reader->Finish();
}

struct Judged {
  int within_3_sigma = 0;
  int points = 0;
  double depth_sq = 0, lateral_sq = 0;
};

// Each point against the truth, in the point's frame; the error's depth
// part in world.
void Judge(const v1::MeasuredPoint& point, const Eigen::Vector3d& truth,
           const Eigen::Matrix3d& R_world_frame, Judged& j) {
  const Eigen::Vector3d e = Vec(point.position()) - truth;
  const Eigen::Vector3d sigma = Vec(point.stddev_m());
  bool inside = true;
  for (int axis = 0; axis < 3; ++axis) {
    inside &= std::abs(e[axis]) <= 3 * sigma[axis];
  }
  j.within_3_sigma += inside;
  ++j.points;
  const Eigen::Vector3d e_world = R_world_frame * e;
  const double along = e_world.dot(kDepth);
  j.depth_sq += along * along;
  j.lateral_sq += (e_world - along * kDepth).squaredNorm() / 2;
  std::printf(
      "  %-18s %-7s error (%6.3f %6.3f %6.3f) mm, sigma (%5.3f %5.3f %5.3f) "
      "mm, %u frames%s\n",
      point.name().c_str(), point.frame().c_str(), e.x() / kMm, e.y() / kMm,
      e.z() / kMm, sigma.x() / kMm, sigma.y() / kMm, sigma.z() / kMm,
      point.samples(), inside ? "" : "  OUTSIDE 3 sigma");
}

v1::RegisterPointSetsResponse Register(v1::PlanningService::Stub& planning,
                                       const std::vector<Eigen::Vector3d>& wp,
                                       const std::vector<Eigen::Vector3d>& mount) {
  v1::RegisterPointSetsRequest request;
  for (int i = 0; i < kHoles; ++i) {
    v1::MeasuredPoint* w = request.add_workpiece_points();
    w->set_name(absl::StrFormat("hole_%02d", i + 1));
    w->set_frame("world");
    *w->mutable_position() = geometry::ToProto(wp[i]);
    v1::MeasuredPoint* m = request.add_mount_points();
    m->set_frame("world");
    *m->mutable_position() = geometry::ToProto(mount[i]);
  }
  request.set_method(v1::REGISTRATION_METHOD_SVD);
  grpc::ClientContext c;
  v1::RegisterPointSetsResponse response;
  const grpc::Status s = planning.RegisterPointSets(&c, request, &response);
  EXPECT_TRUE(s.ok()) << s.error_message();
  return response;
}

Eigen::Isometry3d Motion(const v1::RigidMotion& m) {
  Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
  X.linear() = Eigen::Quaterniond(m.rotation().w(), m.rotation().x(),
                                  m.rotation().y(), m.rotation().z())
                   .normalized()
                   .toRotationMatrix();
  X.translation() = Vec(m.translation());
  return X;
}

TEST(MetrologyTwin, ProbeCalibrationHolesAndRegistrationAgainstTheTruth) {
  const std::string natnet = absl::StrCat(FreeUdpPort());
  Running cellsim = StartService(
      "cellsim",
      absl::StrReplaceAll(
          LocalConfig("cellsim"),
          {{"127.0.0.1:49152", absl::StrCat("127.0.0.1:", FreeUdpPort())},
           {"127.0.0.1:49153", absl::StrCat("127.0.0.1:", FreeUdpPort())},
           {"127.0.0.1:1510", "127.0.0.1:" + natnet}}));
  ASSERT_NE(cellsim.channel, nullptr);
  Running tracking = StartService(
      "tracking", absl::StrReplaceAll(LocalConfig("tracking"),
                                      {{"command_port: 1510",
                                        "command_port: " + natnet}}));
  ASSERT_NE(tracking.channel, nullptr);
  Running calibration = StartService(
      "calibration",
      absl::StrReplaceAll(LocalConfig("calibration"),
                          {{"visforce-calibration.db", TempDb("calibration")}}));
  ASSERT_NE(calibration.channel, nullptr);
  Running planning = StartService(
      "planning", absl::StrReplaceAll(LocalConfig("planning"),
                                      {{"127.0.0.1:50053",
                                        calibration.endpoints.grpc}}));
  ASSERT_NE(planning.channel, nullptr);
  Running metrology = StartService(
      "metrology",
      absl::StrReplaceAll(
          LocalConfig("metrology"),
          {{"127.0.0.1:50051", tracking.endpoints.grpc},
           {"127.0.0.1:50053", calibration.endpoints.grpc},
           {"\"visforce-metrology.db\"",
            absl::StrCat("\"", TempDb("metrology"), "\"")}}));
  ASSERT_NE(metrology.channel, nullptr);
  Twin twin(cellsim.channel);
  auto meter = v1::MetrologyService::NewStub(metrology.channel);
  auto planner = v1::PlanningService::NewStub(planning.channel);
  ASSERT_TRUE(TrackingSees(tracking, "ee_body"))
      << "tracking never saw ee_body from the twin";
  const v1::GroundTruth truth = twin.Truth();

  // Refused before anything is calibrated or recorded.
  {
    grpc::ClientContext c;
    v1::MeasurePointRequest request;
    request.set_name("hole_01");
    v1::MeasurePointResponse r;
    const grpc::Status s = meter->MeasurePoint(&c, request, &r);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
    EXPECT_THAT(s.error_message(), HasSubstr("no active probe tip calibration"));
    grpc::ClientContext c2;
    v1::CalibrateProbeRequest calibrate;
    calibrate.set_probe_body("wand");
    v1::SolvePivotResponse solved;
    const grpc::Status s2 = meter->CalibrateProbe(&c2, calibrate, &solved);
    EXPECT_EQ(s2.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_THAT(s2.error_message(),
                HasSubstr("probe_body: tracking at " + tracking.endpoints.grpc +
                          " has no rigid body \"wand\""));
  }

  // 1. The tip: the operator pivots the probe in a divot (mount hole_09,
  // off the measured ones) round a 30 deg cone every 4 s.
  twin.Place("mount/hole_09", 0);
  twin.Pivot();
  v1::SolvePivotResponse pivot;
  {
    grpc::ClientContext c;
    v1::CalibrateProbeRequest request;
    // The twin's tracker noise is correlated over 0.2 s: the tip takes
    // tens of seconds of pivoting (probe_accuracy_test: 0.08 mm median
    // after 90 s); 40 s here.
    request.mutable_duration()->set_seconds(40);
    request.mutable_solver()->set_trim_factor(5);
    request.mutable_solver()->set_store(true);
    request.mutable_solver()->set_activate(true);
    request.mutable_solver()->set_created_by("metrology_twin_test");
    const grpc::Status s = meter->CalibrateProbe(&c, request, &pivot);
    ASSERT_TRUE(s.ok()) << s.error_message();
  }
  twin.Remove();
  const v1::ProbeTipCalibration& tip = pivot.result();
  const double tip_error =
      (Vec(tip.p_probebody_tip()) - Vec(truth.p_probebody_tip())).norm();
  std::printf(
      "probe tip (%s, %u poses, range %.1f deg, condition %.2f): error vs "
      "truth %.3f mm; residual rms 3D %.3f mm, mean |e| %.3f mm, per axis "
      "%.3f / %.3f / %.3f mm\n",
      pivot.record().id().c_str(), tip.samples_used(),
      tip.rotation_range_rad() / kDeg, pivot.condition_number(),
      tip_error / kMm, tip.rms_3d_m() / kMm, tip.mean_distance_m() / kMm,
      tip.rms_per_axis_m().x() / kMm, tip.rms_per_axis_m().y() / kMm,
      tip.rms_per_axis_m().z() / kMm);
  EXPECT_LT(tip_error, 0.3 * kMm);
  EXPECT_TRUE(pivot.record().active());

  // 2. The holes: the workpiece's, held by the robot, relative to ee_body;
  // the mount's in world.
  v1::PointSet workpiece, mount;
  {
    v1::MeasurePointSetRequest request;
    request.set_set_name("workpiece");
    request.set_relative_to_body("ee_body");
    for (int i = 1; i <= kHoles; ++i) {
      request.add_point_names(absl::StrFormat("workpiece_hole_%02d", i));
    }
    const grpc::Status s = MeasureSet(*meter, twin, request, &workpiece);
    ASSERT_TRUE(s.ok()) << s.error_message();
    request.set_set_name("mount");
    request.clear_relative_to_body();
    request.clear_point_names();
    for (int i = 1; i <= kHoles; ++i) {
      request.add_point_names(absl::StrFormat("mount_hole_%02d", i));
    }
    const grpc::Status s2 = MeasureSet(*meter, twin, request, &mount);
    ASSERT_TRUE(s2.ok()) << s2.error_message();
  }
  ASSERT_EQ(workpiece.points_world_size(), kHoles);
  ASSERT_EQ(workpiece.points_body_size(), kHoles);
  ASSERT_EQ(mount.points_world_size(), kHoles);
  EXPECT_EQ(workpiece.probe_calibration_id(), pivot.record().id());

  auto X_world_eebody =
      geometry::FromProto(truth.x_world_eebody(), "truth", "world", "ee_body");
  ASSERT_TRUE(X_world_eebody.ok());
  Judged judged;
  std::vector<Eigen::Vector3d> wp_true, mount_true, wp_measured, mount_measured;
  std::printf("holes against the truth:\n");
  for (int i = 0; i < kHoles; ++i) {
    wp_true.push_back(Vec(truth.workpiece_holes(i).position()));
    mount_true.push_back(Vec(truth.mount_holes(i).position()));
    Judge(workpiece.points_body(i), X_world_eebody->inverse() * wp_true[i],
          X_world_eebody->linear(), judged);
    Judge(mount.points_world(i), mount_true[i], Eigen::Matrix3d::Identity(),
          judged);
    wp_measured.push_back(Vec(workpiece.points_world(i).position()));
    mount_measured.push_back(Vec(mount.points_world(i).position()));
  }
  std::printf(
      "within 3 sigma: %d of %d; error rms along the depth axis %.3f mm, "
      "across %.3f mm per axis\n",
      judged.within_3_sigma, judged.points,
      std::sqrt(judged.depth_sq / judged.points) / kMm,
      std::sqrt(judged.lateral_sq / judged.points) / kMm);
  // One run of 16 points; the >= 99% is over 192 in probe_accuracy_test.
  EXPECT_GE(judged.within_3_sigma, judged.points - 1);

  // 3. Registration of the measured sets (paper Table 3) against the
  // truth's.
  const v1::RegisterPointSetsResponse measured =
      Register(*planner, wp_measured, mount_measured);
  const v1::RegisterPointSetsResponse exact = Register(*planner, wp_true, mount_true);
  std::printf("matching error of hole couples (Table 3 form), mm:\n"
              "  hole      X       Y       Z    depth\n");
  for (const v1::HoleMatchError& e : measured.errors()) {
    const Eigen::Vector3d v = Vec(e.error());
    std::printf("  %s %7.3f %7.3f %7.3f %7.3f\n", e.name().c_str(), v.x() / kMm,
                v.y() / kMm, v.z() / kMm, v.dot(kDepth) / kMm);
  }
  const Eigen::Isometry3d M = Motion(measured.workpiece_to_mount());
  const Eigen::Isometry3d M_true = Motion(exact.workpiece_to_mount());
  double worst = 0;
  for (const Eigen::Vector3d& p : wp_true) {
    worst = std::max(worst, (M * p - M_true * p).norm());
  }
  const double rotation_error =
      Eigen::AngleAxisd(M.linear().transpose() * M_true.linear()).angle();
  std::printf(
      "max %.3f mm, rms %.3f mm (truth's own: %.4f mm); against the true "
      "motion: %.4f deg, holes moved within %.3f mm of where the true motion "
      "puts them\n",
      measured.max_distance_m() / kMm, measured.rms_3d_m() / kMm,
      exact.rms_3d_m() / kMm, rotation_error / kDeg, worst / kMm);
  EXPECT_LT(exact.rms_3d_m(), 0.01 * kMm);  // the twin's sets are congruent
  // Each couple's matching error holds both points' errors (~0.5 mm rms
  // per axis each on the twin's tracker): a max of 8 couples stays under
  // 2 mm (the paper's Table 3: up to 2.9 mm along Z, 0.8 mm in X/Y).
  EXPECT_LT(measured.max_distance_m(), 2 * kMm);
  EXPECT_LT(worst, 1 * kMm);

  // 4. Refused without storing anything half.
  {
    v1::MeasurePointSetRequest request;
    request.set_set_name("mount");
    request.add_point_names("mount_hole_01");
    v1::PointSet none;
    grpc::Status s = MeasureSet(*meter, twin, request, &none);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::ALREADY_EXISTS);
    EXPECT_THAT(s.error_message(), HasSubstr("set_name"));
    request.set_set_name("again");
    request.add_point_names("mount_hole_01");
    s = MeasureSet(*meter, twin, request, &none);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_THAT(s.error_message(), HasSubstr("point_names[1]"));
    request.set_set_name("");
    s = MeasureSet(*meter, twin, request, &none);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_THAT(s.error_message(), HasSubstr("set_name"));
    grpc::ClientContext c;
    v1::ListPointSetsResponse list;
    ASSERT_TRUE(meter->ListPointSets(&c, {}, &list).ok());
    ASSERT_EQ(list.point_sets_size(), 2);
    EXPECT_EQ(list.point_sets(0).SerializeAsString(), mount.SerializeAsString());
    EXPECT_EQ(list.point_sets(1).SerializeAsString(), workpiece.SerializeAsString());
  }
  EXPECT_EQ(ServiceMetric(metrology, "visforce_metrology_points_measured_total"),
            2 * kHoles);
  EXPECT_EQ(ServiceMetric(metrology, "visforce_metrology_dwell_seconds_count"),
            2 * kHoles);
  StopAll({&metrology, &planning, &calibration, &tracking, &cellsim});
}

}  // namespace
}  // namespace visforce::testing
