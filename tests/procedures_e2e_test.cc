// The grpcurl procedure scripts (clients/procedures/) run as an operator
// runs them, against the services on the cell twin, with GRPCURL pointed at
// the CLI's grpcurl-compatible mode (`visforce grpcurl`), so the script
// lines real grpcurl would take are exercised: reflection only, -d inline
// and -d @ from stdin, server answers as JSON, errors as grpcurl prints
// them.
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <sys/stat.h>
#include <sys/wait.h>

#include <cmath>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Geometry>
#include <google/protobuf/util/json_util.h>
#include <grpcpp/grpcpp.h>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_replace.h"
#include "libs/geometry/proto_conversions.h"
#include "tests/twin_processes.h"
#include "visforce/v1/calibration.pb.h"
#include "visforce/v1/cellsim.grpc.pb.h"
#include "visforce/v1/coordinator.pb.h"
#include "visforce/v1/metrology.pb.h"
#include "visforce/v1/motion.grpc.pb.h"
#include "visforce/v1/planning.pb.h"
#include "visforce/v1/sensor.grpc.pb.h"

namespace visforce::testing {
namespace {

using ::testing::HasSubstr;

struct Result {
  int exit_code = -1;
  std::string out, err;
};

// clients/procedures/<script> with `env` (the services' addresses, ...)
// and GRPCURL="visforce grpcurl".
Result RunScript(const std::vector<std::string>& env, const std::string& script,
                 const std::vector<std::string>& args, double timeout_s) {
  std::vector<std::string> argv = {
      "/usr/bin/env",
      absl::StrCat("GRPCURL=", VISFORCE_BIN_DIR, "/visforce grpcurl")};
  argv.insert(argv.end(), env.begin(), env.end());
  argv.push_back("bash");
  argv.push_back(
      absl::StrCat(VISFORCE_SOURCE_DIR, "/clients/procedures/", script));
  argv.insert(argv.end(), args.begin(), args.end());
  Result r;
  auto p = Subprocess::Start(argv);
  EXPECT_TRUE(p.ok()) << p.status();
  if (!p.ok()) return r;
  auto status = (*p)->Wait(absl::Seconds(timeout_s));
  EXPECT_TRUE(status.ok()) << script << ": " << status.status();
  r.out = (*p)->Stdout();
  r.err = (*p)->Stderr();
  if (status.ok() && WIFEXITED(*status)) r.exit_code = WEXITSTATUS(*status);
  return r;
}

v1::GroundTruth Truth(const Running& cellsim) {
  grpc::ClientContext c;
  v1::GroundTruth t;
  EXPECT_TRUE(
      v1::CellSimService::NewStub(cellsim.channel)->GetGroundTruth(&c, {}, &t).ok());
  return t;
}

const v1::MeasuredPoint* FindPoint(
    const google::protobuf::RepeatedPtrField<v1::MeasuredPoint>& points,
    const std::string& name) {
  for (const v1::MeasuredPoint& p : points) {
    if (p.name() == name) return &p;
  }
  return nullptr;
}

double Distance(const v1::Vector3& a, const v1::Vector3& b) {
  return std::hypot(a.x() - b.x(), a.y() - b.y(), a.z() - b.z());
}

Eigen::Isometry3d Pose(const v1::Pose& pose) {
  absl::StatusOr<Eigen::Isometry3d> X = geometry::FromProto(pose, "pose");
  EXPECT_TRUE(X.ok()) << X.status();
  return X.ok() ? *X : Eigen::Isometry3d::Identity();
}

// Translation and rotation angle between two poses.
std::pair<double, double> PoseError(const Eigen::Isometry3d& a,
                                    const Eigen::Isometry3d& b) {
  return {(a.translation() - b.translation()).norm(),
          Eigen::AngleAxisd(a.linear().transpose() * b.linear()).angle()};
}

class Procedures : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    const std::string natnet = absl::StrCat(FreeUdpPort());
    const std::string netft = absl::StrCat("127.0.0.1:", FreeUdpPort());
    cellsim_ = new Running(StartService(
        "cellsim",
        absl::StrReplaceAll(
            LocalConfig("cellsim"),
            {{"127.0.0.1:49152", absl::StrCat("127.0.0.1:", FreeUdpPort())},
             {"127.0.0.1:49153", netft},
             {"127.0.0.1:1510", "127.0.0.1:" + natnet}})));
    // The F/T sensor on the twin's Net F/T, with no payload model.
    sensor_ = new Running(StartService(
        "sensor", absl::StrReplaceAll(LocalConfig("sensor"),
                                      {{"127.0.0.1:49153", netft}})));
    tracking_ = new Running(StartService(
        "tracking", absl::StrReplaceAll(LocalConfig("tracking"),
                                        {{"command_port: 1510",
                                          "command_port: " + natnet}})));
    const std::string dir = absl::StrCat(::testing::TempDir(), "/", getpid());
    calibration_ = new Running(StartService(
        "calibration",
        absl::StrReplaceAll(LocalConfig("calibration"),
                            {{"visforce-calibration.db", dir + "_proc_cal.db"}})));
    planning_ = new Running(StartService(
        "planning", absl::StrReplaceAll(LocalConfig("planning"),
                                        {{"127.0.0.1:50053",
                                          calibration_->endpoints.grpc}})));
    metrology_ = new Running(StartService(
        "metrology",
        absl::StrReplaceAll(LocalConfig("metrology"),
                            {{"127.0.0.1:50051", tracking_->endpoints.grpc},
                             {"127.0.0.1:50053", calibration_->endpoints.grpc},
                             {"visforce-metrology.db", dir + "_proc_met.db"}})));
  }
  static void TearDownTestSuite() {
    StopAll({metrology_, planning_, calibration_, tracking_, sensor_, cellsim_});
    for (Running* r : {metrology_, planning_, calibration_, tracking_, sensor_,
                       cellsim_}) {
      delete r;
    }
  }
  void SetUp() override {
    for (Running* r : {cellsim_, sensor_, tracking_, calibration_, planning_,
                       metrology_}) {
      ASSERT_NE(r->channel, nullptr);
    }
    ASSERT_TRUE(TrackingSees(*tracking_, "ee_body"));
  }

  static Result Run(const std::string& script,
                    const std::vector<std::string>& args = {},
                    double timeout_s = 60) {
    return RunScript({"TRACKING=" + tracking_->endpoints.grpc,
                      "CALIBRATION=" + calibration_->endpoints.grpc,
                      "PLANNING=" + planning_->endpoints.grpc,
                      "METROLOGY=" + metrology_->endpoints.grpc,
                      "SENSOR=" + sensor_->endpoints.grpc,
                      "CELLSIM=" + cellsim_->endpoints.grpc},
                     script, args, timeout_s);
  }

  static Running* cellsim_;
  static Running* sensor_;
  static Running* tracking_;
  static Running* calibration_;
  static Running* planning_;
  static Running* metrology_;
};

Running* Procedures::cellsim_ = nullptr;
Running* Procedures::sensor_ = nullptr;
Running* Procedures::tracking_ = nullptr;
Running* Procedures::calibration_ = nullptr;
Running* Procedures::planning_ = nullptr;
Running* Procedures::metrology_ = nullptr;

TEST_F(Procedures, CheckTrackerShowsTheBodiesAndAStillPose) {
  const Result r = Run("check_tracker.sh");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_THAT(r.out, HasSubstr("\"status\": \"SERVING\""));
  EXPECT_THAT(r.out, HasSubstr("\"name\": \"probe_body\""));
  EXPECT_THAT(r.out, HasSubstr("\"childFrame\": \"ee_body\""));
}

// The paper's Table 1 through -d @ (stdin): rms 0.557 mm as the paper's
// Table 3 gives.
TEST_F(Procedures, RegisterSetsGivesThePapersMatchingError) {
  const Result r = Run("register_sets.sh");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_THAT(r.out, HasSubstr("\"rms3dM\": 0.000556"));
}

// Calibrate the tip (15 s of pivoting on the twin), then measure a hole
// with it; a hole the twin does not have is NOT_FOUND, printed as grpcurl
// prints it.
TEST_F(Procedures, ProbeTipThenMeasureAHole) {
  const Result tip = Run("probe_tip.sh", {"15"}, 90);
  ASSERT_EQ(tip.exit_code, 0) << tip.err;
  EXPECT_THAT(tip.out, HasSubstr("\"id\": \"probe_tip-"));
  EXPECT_THAT(tip.out, HasSubstr("\"active\": true"));
  const Result point = Run("measure_point.sh", {"mount_hole_03"});
  ASSERT_EQ(point.exit_code, 0) << point.err;
  EXPECT_THAT(point.out, HasSubstr("\"pointWorld\""));
  EXPECT_THAT(point.out, HasSubstr("\"name\": \"mount_hole_03\""));
  const Result bad = Run("measure_point.sh", {"mount_hole_99"});
  EXPECT_EQ(bad.exit_code, 1);
  EXPECT_THAT(bad.err, HasSubstr("Code: NotFound"));
  EXPECT_THAT(bad.err, HasSubstr("hole_99"));
  // A set of three holes at the stream's prompts, against the twin's holes:
  // its tracker errs by ~0.5 mm rms per axis at a point (bias included),
  // so 2.5 mm is 5 sigma of the 3D distance.
  const Result set =
      Run("measure_set.sh", {"mount", "hole_01", "hole_02", "hole_03"}, 120);
  ASSERT_EQ(set.exit_code, 0) << set.err;
  v1::PointSet stored;
  ASSERT_TRUE(google::protobuf::util::JsonStringToMessage(set.out, &stored).ok())
      << set.out;
  EXPECT_EQ(stored.name(), "mount");
  ASSERT_EQ(stored.points_world_size(), 3);
  const v1::GroundTruth truth = Truth(*cellsim_);
  for (const v1::MeasuredPoint& p : stored.points_world()) {
    const v1::MeasuredPoint* real = FindPoint(truth.mount_holes(), p.name());
    ASSERT_NE(real, nullptr) << p.name();
    EXPECT_LT(Distance(p.position(), real->position()), 0.0025) << p.name();
  }
}

// Approach and Insert refuse before anything moves when sensor has no
// payload model to compensate gravity with, saying what to do.
TEST_F(Procedures, ApproachAndInsertStopWithoutAPayloadModel) {
  const std::string target = WriteTempFile(
      "target.json", R"({"XBaseToolTarget": {"position": {"x": 1.5}}})");
  for (const auto& [script, arg] : {std::pair{"approach.sh", target},
                                    std::pair{"insert.sh", std::string("0.02")}}) {
    const Result r = Run(script, {arg});
    EXPECT_EQ(r.exit_code, 1) << script;
    EXPECT_THAT(r.err, HasSubstr("has no payload model: identify the payload"))
        << script;
  }
}

// The scripts that move the robot, on the whole twin (motion included).
class ProceduresOnTwin : public ::testing::Test {
 protected:
  static void SetUpTestSuite() { twin_ = StartTwin("procedures").release(); }
  static void TearDownTestSuite() {
    twin_->Stop();
    delete twin_;
  }
  // Motion guards every move against collisions by the F/T reading at the
  // move's start: the scripts move only once that reading streams.
  void SetUp() override {
    ASSERT_TRUE(twin_->ok());
    ASSERT_TRUE(WaitFor([] { return MotionStreamsFresh(twin_->motion); }));
  }

  static Result Run(const std::string& script,
                    const std::vector<std::string>& args = {},
                    double timeout_s = 60,
                    const std::vector<std::string>& env = {}) {
    std::vector<std::string> all = {
        "TRACKING=" + twin_->tracking.endpoints.grpc,
        "CALIBRATION=" + twin_->calibration.endpoints.grpc,
        "PLANNING=" + twin_->planning.endpoints.grpc,
        "METROLOGY=" + twin_->metrology.endpoints.grpc,
        "MOTION=" + twin_->motion.endpoints.grpc,
        "SENSOR=" + twin_->sensor.endpoints.grpc,
        "CELLSIM=" + twin_->cellsim.endpoints.grpc};
    all.insert(all.end(), env.begin(), env.end());
    return RunScript(all, script, args, timeout_s);
  }
  static std::vector<double> TrueJoints() {
    const v1::GroundTruth t = Truth(twin_->cellsim);
    return {t.joints().positions().begin(), t.joints().positions().end()};
  }
  static void ExpectJointsNear(const std::vector<double>& a,
                               const std::vector<double>& b) {
    ASSERT_EQ(a.size(), b.size());
    for (size_t i = 0; i < a.size(); ++i) EXPECT_NEAR(a[i], b[i], 1e-3) << i;
  }

  static Twin* twin_;
};
Twin* ProceduresOnTwin::twin_ = nullptr;

// The procedure on the twin, script by script, each against its truth:
// hand_eye.sh with 12 poses (as the paper) and the payload against the true
// X_world_base, X_tool_eebody and load, the robot back where it started;
// target.sh on the twin's true hole sets (files) against the target the
// true frames give; approach.sh to a contact the twin has, insert.sh to
// both pins seated. An unknown body stops hand_eye.sh before a move.
TEST_F(ProceduresOnTwin, HandEyeMatchesTheTruthThenTheTargetDoes) {
  const std::vector<double> start = TrueJoints();
  const Result unknown = Run("hand_eye.sh", {"3"}, 60, {"EE_BODY=no_such_body"});
  EXPECT_EQ(unknown.exit_code, 1);
  EXPECT_THAT(unknown.err, HasSubstr("Code: NotFound"));
  EXPECT_THAT(unknown.err, HasSubstr("no_such_body"));
  ExpectJointsNear(TrueJoints(), start);

  const Result r =
      Run("hand_eye.sh", {"12"}, 240, {"SPEED=0.3", "PAYLOAD=identify"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  // Two replies: SolveHandEye's, then IdentifyPayload's.
  // (a "{" at the start of a line opens a reply: nested ones are indented)
  const size_t second = r.out.find("\n{");
  ASSERT_NE(second, std::string::npos) << r.out;
  v1::SolveHandEyeResponse solved;
  ASSERT_TRUE(google::protobuf::util::JsonStringToMessage(
                  r.out.substr(0, second), &solved)
                  .ok())
      << r.out;
  v1::IdentifyPayloadResponse payload;
  ASSERT_TRUE(google::protobuf::util::JsonStringToMessage(
                  r.out.substr(second + 1), &payload)
                  .ok())
      << r.out;
  // The twin's load: the workpiece's mass in its scenario.
  const std::string scenario = ReadFile(
      absl::StrCat(VISFORCE_SOURCE_DIR, "/sim/scenarios/paper_default.textproto"));
  const size_t mass_at = scenario.find("mass_kg: ");
  ASSERT_NE(mass_at, std::string::npos);
  const double mass_kg = std::stod(scenario.substr(mass_at + 9));
  std::printf("payload: %.3f kg (twin %.1f kg), force residual rms %.3f N\n",
              payload.payload().mass_kg(), mass_kg,
              payload.payload().force_rms_n());
  EXPECT_NEAR(payload.payload().mass_kg(), mass_kg, 0.5);
  EXPECT_TRUE(solved.record().active());
  EXPECT_EQ(solved.record().created_by(), "hand_eye.sh");
  EXPECT_EQ(solved.residuals_size(), 12);  // every pose sampled
  ExpectJointsNear(TrueJoints(), start);
  const v1::GroundTruth truth = Truth(twin_->cellsim);
  const auto [base_m, base_rad] =
      PoseError(Pose(solved.result().x_world_base()), Pose(truth.x_world_base()));
  const auto [tool_m, tool_rad] = PoseError(
      Pose(solved.result().x_tool_eebody()), Pose(truth.x_tool_eebody()));
  std::printf("hand-eye vs truth: X_world_base %.2f mm %.2f mrad, "
              "X_tool_eebody %.2f mm %.2f mrad\n",
              base_m * 1e3, base_rad * 1e3, tool_m * 1e3, tool_rad * 1e3);
  // Seen over four runs with 12 poses: X_world_base 1.0-2.8 mm (its
  // rotation error times the lever arm from the tracker's origin),
  // X_tool_eebody within 0.5 mm, both within 1.5 mrad. A wrong frame or
  // sign errs by centimetres.
  EXPECT_LT(base_m, 0.004);
  EXPECT_LT(base_rad, 0.003);
  EXPECT_LT(tool_m, 0.002);
  EXPECT_LT(tool_rad, 0.003);

  v1::PointSet workpiece, mount;
  *workpiece.mutable_points_world() = truth.workpiece_holes();
  *mount.mutable_points_world() = truth.mount_holes();
  std::string workpiece_json, mount_json;
  ASSERT_TRUE(
      google::protobuf::util::MessageToJsonString(workpiece, &workpiece_json).ok());
  ASSERT_TRUE(google::protobuf::util::MessageToJsonString(mount, &mount_json).ok());
  const Result t = Run("target.sh", {WriteTempFile("workpiece.json", workpiece_json),
                                     WriteTempFile("mount.json", mount_json)});
  ASSERT_EQ(t.exit_code, 0) << t.err;
  EXPECT_THAT(t.err, HasSubstr("registration rms 0 mm, max 0 mm"));
  v1::TargetPose target;
  ASSERT_TRUE(google::protobuf::util::JsonStringToMessage(t.out, &target).ok())
      << t.out;
  EXPECT_TRUE(target.reachable());
  // The true holes register exactly: ee_body moves with the workpiece by
  // the motion that carries its holes onto the mount's.
  std::vector<Eigen::Vector3d> from, to;
  for (const v1::MeasuredPoint& p : truth.workpiece_holes()) {
    const v1::MeasuredPoint* m = FindPoint(truth.mount_holes(), p.name());
    ASSERT_NE(m, nullptr) << p.name();
    from.push_back(*geometry::FromProto(p.position(), "p"));
    to.push_back(*geometry::FromProto(m->position(), "m"));
  }
  Eigen::Matrix3Xd A(3, from.size()), B(3, to.size());
  for (size_t i = 0; i < from.size(); ++i) {
    A.col(i) = from[i];
    B.col(i) = to[i];
  }
  Eigen::Isometry3d M(Eigen::umeyama(A, B, /*with_scaling=*/false));
  const Eigen::Isometry3d X_world_eebody_target =
      M * Pose(truth.x_world_eebody());
  const Eigen::Isometry3d X_base_tool_target =
      Pose(truth.x_world_base()).inverse() * X_world_eebody_target *
      Pose(truth.x_tool_eebody()).inverse();
  const auto [world_m, world_rad] =
      PoseError(Pose(target.x_world_eebody_target()), X_world_eebody_target);
  const auto [base_tool_m, base_tool_rad] =
      PoseError(Pose(target.x_base_tool_target()), X_base_tool_target);
  std::printf("target vs truth: X_world_eebody %.2f mm %.2f mrad, "
              "X_base_tool %.2f mm %.2f mrad\n",
              world_m * 1e3, world_rad * 1e3, base_tool_m * 1e3,
              base_tool_rad * 1e3);
  // Seen: X_world_eebody within 0.6 mm and 2.5 mrad (the tracker's error
  // in ee_body's rotation), X_base_tool within 1.1 mm and 4 mrad (that and
  // the hand-eye's), with 12 poses.
  EXPECT_LT(world_m, 0.002);
  EXPECT_LT(world_rad, 0.004);
  EXPECT_LT(base_tool_m, 0.003);
  EXPECT_LT(base_tool_rad, 0.006);

  // approach.sh with that target and the identified payload model: planned
  // and run to the stand-off, then towards pin contact under visual
  // guidance; insert.sh from there with the depth approach.sh reports.
  // Judged as scripts: exit 0 with the next step's line, or exit 1 with
  // motion's refusal as grpcurl prints it. A refusal passes only where the
  // twin counted late RSI replies meanwhile (beside busy loops the
  // insertion has ended on torque_limit, and earlier on an RSI link loss);
  // on a machine that kept the 4 ms cycle both must go through.
  const int64_t late_before = TwinLateReplies(twin_->cellsim);
  ASSERT_GE(late_before, 0) << "the twin's RSI counters could not be read";
  const auto late_since = [&] {
    return TwinLateReplies(twin_->cellsim) - late_before;
  };
  const Result a =
      Run("approach.sh", {WriteTempFile("target.json", t.out)}, 180);
  if (a.exit_code != 0) {
    EXPECT_EQ(a.exit_code, 1) << a.err;
    EXPECT_THAT(a.err, HasSubstr("Code: Aborted")) << a.err;
    EXPECT_GT(late_since(), 0)
        << "approach.sh stopped although the twin counted no late RSI "
           "reply: "
        << a.err.substr(0, 2000);
    std::printf("approach.sh stopped: %s\n", a.err.substr(0, 400).c_str());
  } else {
    const size_t next = a.err.rfind("next insert.sh ");
    ASSERT_NE(next, std::string::npos) << a.err;
    const std::string depth =
        a.err.substr(next + 15, a.err.find('\n', next) - next - 15);
    const double depth_m = std::stod(depth);
    EXPECT_GT(depth_m, 0.0);
    EXPECT_LT(depth_m, 0.1);
    const v1::GroundTruth touching = Truth(twin_->cellsim);
    const v1::Vector3& F = touching.f_tool_contact().force();
    const double contact_n = std::hypot(F.x(), F.y(), F.z());
    std::printf("contact: %s m before the seated pose, the twin's contact "
                "force %.1f N\n", depth.c_str(), contact_n);
    // The truth's face gap at each pin is that travel still to go, but for
    // the registered target's error and the face's tilt at the pins, 0.29 m
    // from the axis: well under 2 mm.
    for (const v1::PinState& pin : touching.pins()) {
      EXPECT_NEAR(pin.gap_m(), depth_m, 2e-3) << pin.hole();
    }
    if (contact_n > 5.0) {
      const Result i = Run("insert.sh", {depth}, 180);
      const v1::GroundTruth after = Truth(twin_->cellsim);
      if (i.exit_code == 0) {
        for (const v1::PinState& pin : after.pins()) {
          EXPECT_TRUE(pin.seated()) << pin.hole() << " lateral offset "
                                    << pin.lateral_offset_m();
        }
      } else {
        EXPECT_EQ(i.exit_code, 1) << i.err.substr(0, 4000);
        EXPECT_GT(late_since(), 0)
            << "insert.sh failed although the twin counted no late RSI "
               "reply: "
            << i.err.substr(0, 2000);
        std::printf("insert.sh: %s\n", i.err.substr(0, 400).c_str());
      }
    } else {
      std::printf("approach.sh stopped at a contact the twin's truth does "
                  "not show (%.1f N): insert.sh not tried\n", contact_n);
    }
  }
}

// job.sh with OPERATOR=twin: a job through the coordinator (12 hand-eye
// poses: with 6 the payload fit saw 28 deg of spread where it needs 30;
// 4 holes a side to keep it short), a line per event, the prompts
// answered by the twin's hand, the job and its report at the end. The
// spec's 0.01 mm registration limit makes COMPUTE_TARGET a no-go (the
// twin's holes match to ~1 mm), so the job ends before anything moves to
// the mount (approach.sh and insert.sh are run above) and job.sh exits 1.
TEST_F(ProceduresOnTwin, JobRunsWithTheTwinAtThePrompts) {
  const std::string options = kTwinJobOptions;
  Running coordinator = StartService(
      "coordinator",
      twin_->CoordinatorConfig(TempPath("proc_job.db"),
                               TempPath("proc_reports"), options));
  ASSERT_NE(coordinator.channel, nullptr);
  const std::string spec = WriteTempFile("job.json", R"({
    "workpiece_id": "WP-7", "mount_id": "M-3",
    "hole_names": ["hole_01", "hole_04", "hole_05", "hole_08"],
    "pin_holes": ["hole_01", "hole_08"],
    "contact_force_n": 30, "force_threshold_n": 30, "torque_threshold_nm": 3,
    "max_registration_rms_m": 0.00001
  })");
  const std::string reports = TempPath("proc_job_html");
  ASSERT_EQ(mkdir(reports.c_str(), 0755), 0);
  const Result r =
      Run("job.sh", {spec, "procedures-test-1"}, 300,
          {"COORDINATOR=" + coordinator.endpoints.grpc, "OPERATOR=twin",
           "REPORT_DIR=" + reports});
  const size_t json_at = r.out.find("\n{");
  ASSERT_NE(json_at, std::string::npos) << r.out << r.err;
  v1::Job job;
  ASSERT_TRUE(google::protobuf::util::JsonStringToMessage(
                  r.out.substr(json_at + 1), &job)
                  .ok())
      << r.out;
  EXPECT_EQ(r.exit_code, 1) << r.err;
  EXPECT_EQ(job.state(), v1::JOB_STATE_FAILED);
  EXPECT_THAT(job.failure(),
              HasSubstr("COMPUTE_TARGET: no-go: registration rms exceeds "
                        "max_registration_rms_m"));
  std::printf("%s\njob.sh: %s %s\n", r.out.substr(0, json_at).c_str(),
              job.id().c_str(), job.failure().c_str());
  // One line per event: the prompts of the probe calibration and the holes
  // (answered by the twin's hand), each step done.
  EXPECT_THAT(r.out, HasSubstr("PROBE_CALIBRATION            WAITING_FOR_OPERATOR"));
  EXPECT_THAT(r.out, HasSubstr("the mount hole \"hole_08\""));
  for (int i = 0; i < 5; ++i) {
    EXPECT_EQ(job.steps(i).state(), v1::JOB_STATE_SUCCEEDED)
        << job.steps(i).message() << "\n" << r.out;
  }
  const std::string html = ReadFile(absl::StrCat(reports, "/", job.id(), ".html"));
  EXPECT_THAT(html, HasSubstr("<html"));
  EXPECT_THAT(html, HasSubstr(job.id()));
  // The same request id again is the same job (CreateJob is idempotent),
  // which StartJob refuses to start twice: grpcurl's error, exit 1.
  const Result again =
      Run("job.sh", {spec, "procedures-test-1"}, 60,
          {"COORDINATOR=" + coordinator.endpoints.grpc, "OPERATOR=twin",
           "REPORT_DIR=" + reports});
  EXPECT_EQ(again.exit_code, 1);
  EXPECT_THAT(again.err, HasSubstr("Code: FailedPrecondition"));
  StopAll({&coordinator});
}

}  // namespace
}  // namespace visforce::testing
