// In-process: the planning service on port 0 behind real stubs; hand-eye
// from the request, from a fake HandEyeSource, and from a GMock'd
// calibration server through the real client.
#include "services/planning/planning_service.h"

#include <arpa/inet.h>
#include <gmock/gmock.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <limits>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "libs/geometry/kuka.h"
#include "libs/geometry/proto_conversions.h"
#include "libs/geometry/rotation.h"
#include "libs/geometry/transform.h"
#include "libs/kinematics/kr210.h"
#include "libs/service_kit/grpc_client_env.h"
#include "libs/service_kit/service_host.h"
#include "visforce/v1/calibration.grpc.pb.h"
#include "visforce/v1/planning.grpc.pb.h"

namespace visforce::planning {
namespace {

namespace v1 = ::visforce::v1;
using Eigen::Isometry3d;
using Eigen::Matrix3d;
using Eigen::Vector3d;
using geometry::Joints;
using ::testing::_;
using ::testing::DoAll;
using ::testing::HasSubstr;
using ::testing::Return;
using ::testing::SetArgPointee;
using ::testing::Truly;

constexpr double kMm = 1e-3;
constexpr double kDeg = kinematics::kDegToRad;
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// ---------------------------------------------------------------------------
// The paper's Table 1 (mm), workpiece holes P_s1 and mount holes P_s2.
const double kPs1Mm[8][3] = {{-525.3, 86.9, 271.8},   {-395.9, 85.9, 285.7},
                             {-266.6, 84.8, 300.0},   {-137.1, 83.6, 314.4},
                             {-530.6, -332.8, 288.2}, {-400.6, -333.5, 302.2},
                             {-271.9, -335.2, 317.0}, {-142.7, -336.5, 331.4}};
const double kPs2Mm[8][3] = {{-987.7, 96.4, 460.0},   {-951.1, 101.0, 584.9},
                             {-913.8, 105.6, 709.2},  {-875.8, 109.6, 833.9},
                             {-996.4, -323.3, 477.6}, {-959.0, -318.9, 602.2},
                             {-921.5, -314.2, 726.5}, {-884.0, -310.1, 851.0}};

v1::MeasuredPoint Point(const std::string& name, const Vector3d& p_world) {
  v1::MeasuredPoint out;
  out.set_name(name);
  out.set_frame("world");
  *out.mutable_position() = geometry::ToProto(p_world);
  return out;
}

v1::RegisterPointSetsRequest Table1Request(v1::RegistrationMethod method) {
  v1::RegisterPointSetsRequest r;
  for (int i = 0; i < 8; ++i) {
    *r.add_workpiece_points() =
        Point(absl::StrCat("hole_", i + 1),
              Vector3d(kPs1Mm[i][0], kPs1Mm[i][1], kPs1Mm[i][2]) * kMm);
    *r.add_mount_points() =
        Point(absl::StrCat("mount_", i + 1),
              Vector3d(kPs2Mm[i][0], kPs2Mm[i][1], kPs2Mm[i][2]) * kMm);
  }
  r.set_method(method);
  return r;
}

Vector3d FromProtoOrDie(const v1::Vector3& v) {
  return Vector3d(v.x(), v.y(), v.z());
}

Isometry3d PoseOrDie(const v1::Pose& pose) {
  auto X = geometry::FromProto(pose, "test");
  EXPECT_TRUE(X.ok()) << X.status();
  return X.ok() ? *X : Isometry3d::Identity();
}

Isometry3d MotionOrDie(const v1::RigidMotion& m) {
  const Eigen::Quaterniond q(m.rotation().w(), m.rotation().x(),
                             m.rotation().y(), m.rotation().z());
  return geometry::MakeTransform(q.normalized(),
                                 FromProtoOrDie(m.translation()));
}

// ---------------------------------------------------------------------------
// A synthetic cell with known truth.

Isometry3d GripperTool() {  // tool z along the flange x, 0.25 m out
  return geometry::MakeTransform(
      Eigen::AngleAxisd(kinematics::kPi / 2, Vector3d::UnitY())
          .toRotationMatrix(),
      Vector3d(0.25, 0, 0));
}

struct Scene {
  Isometry3d X_world_base, X_tool_eebody, X_flange_tool;
  Joints q_now, q_target;
  Isometry3d X_base_tool_now, X_base_tool_target;
  Isometry3d X_world_eebody_now, X_world_eebody_target;
  std::vector<Vector3d> p_workpiece_world, p_mount_world;
};

Scene MakeScene() {
  Scene s;
  s.X_world_base = geometry::MakeTransform(
      geometry::ExpSO3(Vector3d(0.02, -0.03, 30 * kDeg)),
      Vector3d(2.0, -1.0, 0.3));
  s.X_tool_eebody = geometry::MakeTransform(
      geometry::ExpSO3(Vector3d(0.3, -0.2, 0.1)), Vector3d(0.05, 0.1, 0.02));
  s.X_flange_tool = GripperTool();
  s.q_now = {0.1, -1.4, 1.5, 0.0, 0.6, -0.1};
  s.q_target = {-0.3, -1.2, 1.3, 0.4, 0.9, 0.2};
  auto kin = kinematics::Kr210Kinematics::Create();
  s.X_base_tool_now = *kin->Forward(s.q_now, s.X_flange_tool);
  s.X_base_tool_target = *kin->Forward(s.q_target, s.X_flange_tool);
  s.X_world_eebody_now = s.X_world_base * s.X_base_tool_now * s.X_tool_eebody;
  s.X_world_eebody_target =
      s.X_world_base * s.X_base_tool_target * s.X_tool_eebody;
  // The motion the workpiece (held with ee_body) needs.
  const Isometry3d M = s.X_world_eebody_target * s.X_world_eebody_now.inverse();
  // Holes in ee_body: two rows of four plus two, like the paper's plate.
  for (int i = 0; i < 10; ++i) {
    const Vector3d p_eebody =
        i < 8 ? Vector3d(-0.2 + 0.13 * (i % 4), i < 4 ? 0.21 : -0.21, 0.15)
              : Vector3d(i == 8 ? -0.26 : 0.26, 0.0, 0.15);
    s.p_workpiece_world.push_back(s.X_world_eebody_now * p_eebody);
    s.p_mount_world.push_back(M * s.p_workpiece_world.back());
  }
  return s;
}

v1::HandEyeCalibration HandEyeProto(const Scene& s) {
  v1::HandEyeCalibration h;
  *h.mutable_x_world_base() =
      geometry::ToProto(s.X_world_base, "world", "base");
  *h.mutable_x_tool_eebody() =
      geometry::ToProto(s.X_tool_eebody, "tool", "ee_body");
  return h;
}

v1::CalibrationRecord HandEyeRecord(const Scene& s, const std::string& id) {
  v1::CalibrationRecord r;
  r.set_id(id);
  r.set_kind(v1::CALIBRATION_KIND_HAND_EYE);
  r.set_active(true);
  *r.mutable_hand_eye() = HandEyeProto(s);
  return r;
}

class FakeHandEyeSource : public HandEyeSource {
 public:
  absl::StatusOr<HandEye> Get(const std::string& id) override {
    requested.push_back(id);
    const std::string key = id.empty() ? active : id;
    auto it = records.find(key);
    if (it == records.end()) {
      return id.empty() ? absl::FailedPreconditionError("no active hand-eye")
                        : absl::NotFoundError("no such record");
    }
    return it->second;
  }
  std::map<std::string, HandEye> records;
  std::string active;
  std::vector<std::string> requested;
};

class MockCalibration : public v1::CalibrationService::Service {
 public:
  MOCK_METHOD(grpc::Status, GetCalibration,
              (grpc::ServerContext*, const v1::GetCalibrationRequest*,
               v1::GetCalibrationResponse*),
              (override));
};

PlanningOptions TestOptions() {
  PlanningOptions o = DefaultOptions();
  *o.mutable_x_flange_tool() =
      geometry::ToProto(GripperTool(), "flange", "tool");
  return o;
}

// A planning server on port 0 around a given HandEyeSource.
class PlanningServer {
 public:
  PlanningServer(const PlanningOptions& options,
                 std::shared_ptr<HandEyeSource> source) {
    absl::StatusOr<ParsedOptions> parsed = ValidateOptions(options);
    EXPECT_TRUE(parsed.ok()) << parsed.status();
    auto service =
        PlanningServiceImpl::Create(options, *parsed, std::move(source));
    EXPECT_TRUE(service.ok()) << service.status();
    service_ = std::move(*service);
    host_.AddService(service_.get(), v1::PlanningService::service_full_name());
    const absl::Status s = host_.Start("127.0.0.1:0", "127.0.0.1:0");
    EXPECT_TRUE(s.ok()) << s;
    stub_ = v1::PlanningService::NewStub(service_kit::CreateClientChannel(
        absl::StrCat("127.0.0.1:", host_.port())));
  }
  ~PlanningServer() { host_.Shutdown(absl::ZeroDuration()); }
  v1::PlanningService::Stub& stub() { return *stub_; }

 private:
  std::unique_ptr<PlanningServiceImpl> service_;
  service_kit::ServiceHost host_{"planning"};
  std::unique_ptr<v1::PlanningService::Stub> stub_;
};

grpc::Status Register(v1::PlanningService::Stub& stub,
                      const v1::RegisterPointSetsRequest& request,
                      v1::RegisterPointSetsResponse* response) {
  grpc::ClientContext context;
  return stub.RegisterPointSets(&context, request, response);
}
grpc::Status Target(v1::PlanningService::Stub& stub,
                    const v1::ComputeTargetPoseRequest& request,
                    v1::TargetPose* response) {
  grpc::ClientContext context;
  return stub.ComputeTargetPose(&context, request, response);
}
grpc::Status Approach(v1::PlanningService::Stub& stub,
                      const v1::PlanApproachRequest& request,
                      v1::ApproachPlan* response) {
  grpc::ClientContext context;
  return stub.PlanApproach(&context, request, response);
}

// One server for the suite (starting and stopping a host takes ~2 s).
class PlanningServiceTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    fake_ = new std::shared_ptr<FakeHandEyeSource>(
        std::make_shared<FakeHandEyeSource>());
    server_ = new PlanningServer(TestOptions(), *fake_);
  }
  static void TearDownTestSuite() {
    delete server_;
    delete fake_;
    server_ = nullptr;
    fake_ = nullptr;
  }
  void SetUp() override {
    FakeHandEyeSource& f = fake();
    f.records.clear();
    f.active.clear();
    f.requested.clear();
  }
  static FakeHandEyeSource& fake() { return **fake_; }
  static v1::PlanningService::Stub& stub() { return server_->stub(); }

  void ExpectError(const grpc::Status& s, grpc::StatusCode code,
                   const std::string& text) {
    EXPECT_EQ(s.error_code(), code) << s.error_message();
    EXPECT_THAT(s.error_message(), HasSubstr(text));
  }

  // SVD registration of the scene's holes, through the RPC.
  v1::RigidMotion SceneMotion() {
    v1::RegisterPointSetsRequest r;
    for (size_t i = 0; i < scene_.p_workpiece_world.size(); ++i) {
      *r.add_workpiece_points() = Point("", scene_.p_workpiece_world[i]);
      *r.add_mount_points() = Point("", scene_.p_mount_world[i]);
    }
    v1::RegisterPointSetsResponse response;
    const grpc::Status s = Register(stub(), r, &response);
    EXPECT_TRUE(s.ok()) << s.error_message();
    EXPECT_LT(response.max_distance_m(), 1e-12);
    return response.workpiece_to_mount();
  }

  v1::ComputeTargetPoseRequest SceneTargetRequest() {
    v1::ComputeTargetPoseRequest r;
    *r.mutable_workpiece_to_mount() = SceneMotion();
    *r.mutable_x_world_eebody() =
        geometry::ToProto(scene_.X_world_eebody_now, "world", "ee_body");
    *r.mutable_current_joints() = geometry::ToProto(scene_.q_now);
    return r;
  }

  void ExpectSceneTruth(const v1::TargetPose& t) {
    const geometry::PoseError e_tool = geometry::PoseDifference(
        PoseOrDie(t.x_base_tool_target()), scene_.X_base_tool_target);
    const geometry::PoseError e_body = geometry::PoseDifference(
        PoseOrDie(t.x_world_eebody_target()), scene_.X_world_eebody_target);
    std::printf(
        "target vs truth: tool %.2e m %.2e rad, ee_body %.2e m %.2e rad\n",
        e_tool.translation_m, e_tool.rotation_rad, e_body.translation_m,
        e_body.rotation_rad);
    EXPECT_LT(e_tool.translation_m, 1e-9);
    EXPECT_LT(e_tool.rotation_rad, 1e-9);
    EXPECT_LT(e_body.translation_m, 1e-9);
    EXPECT_LT(e_body.rotation_rad, 1e-9);
    EXPECT_EQ(t.x_base_tool_target().parent_frame(), "base");
    EXPECT_EQ(t.x_base_tool_target().child_frame(), "tool");
    EXPECT_EQ(t.x_world_eebody_target().parent_frame(), "world");
    EXPECT_EQ(t.x_world_eebody_target().child_frame(), "ee_body");
    const geometry::KukaFrame k =
        geometry::KukaFromTransform(scene_.X_base_tool_target);
    EXPECT_NEAR(t.kuka_target().x(), k.x, 1e-9);
    EXPECT_NEAR(t.kuka_target().y(), k.y, 1e-9);
    EXPECT_NEAR(t.kuka_target().z(), k.z, 1e-9);
    EXPECT_NEAR(t.kuka_target().a(), k.a, 1e-9);
    EXPECT_NEAR(t.kuka_target().b(), k.b, 1e-9);
    EXPECT_NEAR(t.kuka_target().c(), k.c, 1e-9);
    EXPECT_TRUE(t.reachable()) << t.unreachable_reason();
    ASSERT_EQ(t.joints().positions_size(), 6);
    for (int i = 0; i < 6; ++i) {
      EXPECT_NEAR(t.joints().positions(i), scene_.q_target[i], 1e-9) << i;
    }
  }

  static std::shared_ptr<FakeHandEyeSource>* fake_;
  static PlanningServer* server_;
  const Scene scene_ = MakeScene();
};
std::shared_ptr<FakeHandEyeSource>* PlanningServiceTest::fake_ = nullptr;
PlanningServer* PlanningServiceTest::server_ = nullptr;

// ---------------------------------------------------------------------------
// RegisterPointSets

TEST_F(PlanningServiceTest, RegisterTable1Svd) {
  for (v1::RegistrationMethod method :
       {v1::REGISTRATION_METHOD_SVD, v1::REGISTRATION_METHOD_UNSPECIFIED}) {
    v1::RegisterPointSetsResponse r;
    const grpc::Status s = Register(stub(), Table1Request(method), &r);
    ASSERT_TRUE(s.ok()) << s.error_message();
    EXPECT_EQ(r.method(), v1::REGISTRATION_METHOD_SVD);
    const Vector3d axis = FromProtoOrDie(r.max_abs_per_axis_m());
    std::printf(
        "Table 1 via RPC, SVD: rms_3d %.3f mm, max %.3f mm, per axis %.3f "
        "%.3f %.3f mm\n",
        r.rms_3d_m() / kMm, r.max_distance_m() / kMm, axis.x() / kMm,
        axis.y() / kMm, axis.z() / kMm);
    EXPECT_LE(r.rms_3d_m(), 0.6 * kMm);
    EXPECT_LE(axis.maxCoeff(), 0.85 * kMm);
    EXPECT_GT(r.rms_3d_m(), 0.1 * kMm);  // the table's noise is there

    // The motion carries each workpiece hole onto its mount hole; the
    // per-hole error is (moved workpiece hole) - (mount hole), in world.
    EXPECT_EQ(r.workpiece_to_mount().frame(), "world");
    const Isometry3d M = MotionOrDie(r.workpiece_to_mount());
    ASSERT_EQ(r.errors_size(), 8);
    double sum2 = 0, max_d = 0;
    for (int i = 0; i < 8; ++i) {
      const Vector3d wp(kPs1Mm[i][0], kPs1Mm[i][1], kPs1Mm[i][2]);
      const Vector3d mount(kPs2Mm[i][0], kPs2Mm[i][1], kPs2Mm[i][2]);
      const Vector3d e = M * (wp * kMm) - mount * kMm;
      EXPECT_EQ(r.errors(i).name(), absl::StrCat("hole_", i + 1));
      EXPECT_LT((FromProtoOrDie(r.errors(i).error()) - e).norm(), 1e-9);
      EXPECT_NEAR(r.errors(i).distance_m(), e.norm(), 1e-9);
      EXPECT_FALSE(r.errors(i).outlier());
      sum2 += e.squaredNorm();
      max_d = std::max(max_d, e.norm());
    }
    EXPECT_NEAR(r.rms_3d_m(), std::sqrt(sum2 / 8), 1e-9);
    EXPECT_NEAR(r.max_distance_m(), max_d, 1e-9);

    // Paper form: T = O_s2 - O_s1 (eq. 26) from Table 1 by hand; R maps
    // mount-centred to workpiece-centred holes, so it is M's rotation
    // transposed and close to Table 2's R.
    EXPECT_LT((FromProtoOrDie(r.paper_translation()) -
               Vector3d(-602.325, 17.8625, 354.325) * kMm)
                  .norm(),
              1e-9);
    auto R_paper = geometry::FromProto(r.paper_rotation(), "paper_rotation");
    ASSERT_TRUE(R_paper.ok());
    EXPECT_LT((*R_paper - M.linear().transpose()).norm(), 1e-9);
    Matrix3d table2;
    table2 << 0.3918, 0.0450, 0.9190, -0.0314, 0.9989, -0.0355, -0.9195,
        -0.0149, 0.3927;
    EXPECT_LT(geometry::AngleBetween(*R_paper, geometry::ProjectToSO3(table2)),
              1.0 * kDeg);
  }
}

TEST_F(PlanningServiceTest, RegisterTable1PaperMethodRuns) {
  v1::RegisterPointSetsResponse paper, svd;
  ASSERT_TRUE(Register(stub(),
                       Table1Request(v1::REGISTRATION_METHOD_PAPER_AXIS_ANGLE),
                       &paper)
                  .ok());
  ASSERT_TRUE(
      Register(stub(), Table1Request(v1::REGISTRATION_METHOD_SVD), &svd).ok());
  EXPECT_EQ(paper.method(), v1::REGISTRATION_METHOD_PAPER_AXIS_ANGLE);
  std::printf(
      "Table 1 via RPC, paper axis/angle: rms_3d %.3f mm, max %.3f mm\n",
      paper.rms_3d_m() / kMm, paper.max_distance_m() / kMm);
  // Ill-conditioned on this data (libs/registration): several mm, well
  // above SVD.
  EXPECT_GT(paper.max_distance_m(), 2.0 * kMm);
  EXPECT_GT(paper.rms_3d_m(), 2 * svd.rms_3d_m());
}

TEST_F(PlanningServiceTest, RegisterWeightedUsesTheCovariances) {
  // Equal isotropic covariances: the maximum-likelihood fit is the
  // least-squares one.
  v1::RegisterPointSetsRequest request =
      Table1Request(v1::REGISTRATION_METHOD_WEIGHTED);
  const Matrix3d cov = Matrix3d::Identity() * std::pow(0.3 * kMm, 2);
  for (auto* set :
       {request.mutable_workpiece_points(), request.mutable_mount_points()}) {
    for (v1::MeasuredPoint& p : *set) {
      *p.mutable_covariance() = geometry::ToProto(cov);
    }
  }
  v1::RegisterPointSetsResponse weighted, svd;
  grpc::Status s = Register(stub(), request, &weighted);
  ASSERT_TRUE(s.ok()) << s.error_message();
  ASSERT_TRUE(
      Register(stub(), Table1Request(v1::REGISTRATION_METHOD_SVD), &svd).ok());
  EXPECT_EQ(weighted.method(), v1::REGISTRATION_METHOD_WEIGHTED);
  const Isometry3d Mw = MotionOrDie(weighted.workpiece_to_mount());
  const Isometry3d Ms = MotionOrDie(svd.workpiece_to_mount());
  EXPECT_LT((Mw.translation() - Ms.translation()).norm(), 1e-6);
  EXPECT_LT(geometry::AngleBetween(Mw.linear(), Ms.linear()), 1e-6);

  // Depth (world z) 100x less certain on the mount: the fit follows x and y
  // and lets z absorb the error, so it differs from SVD.
  Matrix3d aniso = cov;
  aniso(2, 2) *= 1e4;
  for (v1::MeasuredPoint& p : *request.mutable_mount_points()) {
    *p.mutable_covariance() = geometry::ToProto(aniso);
  }
  s = Register(stub(), request, &weighted);
  ASSERT_TRUE(s.ok()) << s.error_message();
  auto rms = [](const v1::RegisterPointSetsResponse& r, int axis) {
    double sum = 0;
    for (const v1::HoleMatchError& e : r.errors()) {
      const double v = FromProtoOrDie(e.error())(axis);
      sum += v * v;
    }
    return std::sqrt(sum / r.errors_size());
  };
  const double w_xy = std::hypot(rms(weighted, 0), rms(weighted, 1));
  const double s_xy = std::hypot(rms(svd, 0), rms(svd, 1));
  std::printf(
      "weighted (mount depth sigma 30 mm): xy rms %.3f mm, z rms %.3f "
      "mm; SVD: xy rms %.3f mm, z rms %.3f mm\n",
      w_xy / kMm, rms(weighted, 2) / kMm, s_xy / kMm, rms(svd, 2) / kMm);
  EXPECT_LT(w_xy, s_xy);
  EXPECT_GT(rms(weighted, 2), rms(svd, 2));

  // Without covariances, or with some missing, it says what is wrong.
  v1::RegisterPointSetsResponse r;
  ExpectError(
      Register(stub(), Table1Request(v1::REGISTRATION_METHOD_WEIGHTED), &r),
      grpc::StatusCode::INVALID_ARGUMENT,
      "needs point covariances: workpiece_points[].covariance");
  request.mutable_mount_points(3)->clear_covariance();
  ExpectError(Register(stub(), request, &r), grpc::StatusCode::INVALID_ARGUMENT,
              "mount_points[3].covariance is empty but mount_points[0]."
              "covariance is given");
  request.mutable_mount_points(3)->mutable_covariance()->add_row_major(1);
  ExpectError(Register(stub(), request, &r), grpc::StatusCode::INVALID_ARGUMENT,
              "mount_points[3].covariance.row_major: 1 values, need 9");
}

TEST_F(PlanningServiceTest, RegisterRobustFlagsAMisprobedHole) {
  // Table 1 is clean within 2 mm: nothing flagged, same fit as SVD.
  v1::RegisterPointSetsResponse clean, svd;
  ASSERT_TRUE(
      Register(stub(), Table1Request(v1::REGISTRATION_METHOD_ROBUST), &clean)
          .ok());
  ASSERT_TRUE(
      Register(stub(), Table1Request(v1::REGISTRATION_METHOD_SVD), &svd).ok());
  EXPECT_EQ(clean.method(), v1::REGISTRATION_METHOD_ROBUST);
  for (const v1::HoleMatchError& e : clean.errors()) EXPECT_FALSE(e.outlier());
  EXPECT_NEAR(clean.rms_3d_m(), svd.rms_3d_m(), 1e-12);

  // Mount hole 6 probed 5 mm off: flagged, the rest fit as well as before.
  v1::RegisterPointSetsRequest request =
      Table1Request(v1::REGISTRATION_METHOD_ROBUST);
  v1::Vector3& p = *request.mutable_mount_points(5)->mutable_position();
  p.set_x(p.x() + 3 * kMm);
  p.set_z(p.z() + 4 * kMm);
  v1::RegisterPointSetsResponse r;
  const grpc::Status s = Register(stub(), request, &r);
  ASSERT_TRUE(s.ok()) << s.error_message();
  for (int i = 0; i < 8; ++i) {
    EXPECT_EQ(r.errors(i).outlier(), i == 5) << i;
  }
  std::printf(
      "robust: outlier hole_6 error %.3f mm; inlier rms %.3f mm, max "
      "%.3f mm\n",
      r.errors(5).distance_m() / kMm, r.rms_3d_m() / kMm,
      r.max_distance_m() / kMm);
  EXPECT_GT(r.errors(5).distance_m(), 4 * kMm);
  EXPECT_LT(r.rms_3d_m(), 0.6 * kMm);
  EXPECT_LT(r.max_distance_m(), r.errors(5).distance_m());
  // SVD on the same data spreads the error over all holes.
  request.set_method(v1::REGISTRATION_METHOD_SVD);
  ASSERT_TRUE(Register(stub(), request, &svd).ok());
  EXPECT_GT(svd.rms_3d_m(), 1.0 * kMm);

  // The threshold is in metres as given: at 10 mm the 5 mm hole is kept.
  request.set_method(v1::REGISTRATION_METHOD_ROBUST);
  request.set_outlier_threshold_m(10 * kMm);
  ASSERT_TRUE(Register(stub(), request, &r).ok());
  for (int i = 0; i < 8; ++i) EXPECT_FALSE(r.errors(i).outlier()) << i;
}

TEST_F(PlanningServiceTest, RegisterBadRequestsNameTheField) {
  v1::RegisterPointSetsResponse r;
  ExpectError(Register(stub(), v1::RegisterPointSetsRequest(), &r),
              grpc::StatusCode::INVALID_ARGUMENT,
              "workpiece_points: 0 points, registration needs at least 3");

  v1::RegisterPointSetsRequest nan = Table1Request(v1::REGISTRATION_METHOD_SVD);
  nan.mutable_workpiece_points(2)->mutable_position()->set_y(kNaN);
  ExpectError(Register(stub(), nan, &r), grpc::StatusCode::INVALID_ARGUMENT,
              "workpiece_points[2].position: has a NaN");

  v1::RegisterPointSetsRequest short_set =
      Table1Request(v1::REGISTRATION_METHOD_SVD);
  short_set.mutable_mount_points()->RemoveLast();
  ExpectError(Register(stub(), short_set, &r),
              grpc::StatusCode::INVALID_ARGUMENT,
              "mount_points: 7 points but workpiece_points has 8");

  v1::RegisterPointSetsRequest frame =
      Table1Request(v1::REGISTRATION_METHOD_SVD);
  frame.mutable_mount_points(4)->set_frame("ee_body");
  ExpectError(Register(stub(), frame, &r), grpc::StatusCode::INVALID_ARGUMENT,
              "mount_points[4].frame is \"ee_body\", expected \"world\"");

  // Issue 13: bounded before any work, echoed input capped.
  v1::RegisterPointSetsRequest many;
  for (int i = 0; i < 10001; ++i) {
    many.add_workpiece_points();
    many.add_mount_points();
  }
  ExpectError(Register(stub(), many, &r), grpc::StatusCode::INVALID_ARGUMENT,
              "workpiece_points: 10001 given, at most 10000 are accepted");
  v1::RegisterPointSetsRequest long_name =
      Table1Request(v1::REGISTRATION_METHOD_SVD);
  long_name.mutable_workpiece_points(1)->set_name(std::string(8000, 'n'));
  ExpectError(Register(stub(), long_name, &r),
              grpc::StatusCode::INVALID_ARGUMENT,
              "workpiece_points[1].name: 8000 bytes, at most 64 are accepted");
  long_name = Table1Request(v1::REGISTRATION_METHOD_SVD);
  long_name.mutable_mount_points(0)->set_frame(std::string(8000, 'f'));
  const grpc::Status echoed = Register(stub(), long_name, &r);
  ExpectError(echoed, grpc::StatusCode::INVALID_ARGUMENT, "...(8000 bytes)");
  EXPECT_LT(echoed.error_message().size(), 200u);

  v1::RegisterPointSetsRequest method =
      Table1Request(v1::REGISTRATION_METHOD_SVD);
  method.set_method(static_cast<v1::RegistrationMethod>(9));
  ExpectError(Register(stub(), method, &r), grpc::StatusCode::INVALID_ARGUMENT,
              "method: 9 is not a RegistrationMethod");

  v1::RegisterPointSetsRequest threshold =
      Table1Request(v1::REGISTRATION_METHOD_ROBUST);
  threshold.set_outlier_threshold_m(-1e-3);
  ExpectError(Register(stub(), threshold, &r),
              grpc::StatusCode::INVALID_ARGUMENT,
              "outlier_threshold_m: -0.001 m must be positive");

  // Issue 13: a 0.1 mm threshold under 0.1 mm table rounding left every
  // hole an outlier and answered OK with rms 0.
  v1::RegisterPointSetsRequest tight =
      Table1Request(v1::REGISTRATION_METHOD_ROBUST);
  tight.set_outlier_threshold_m(0.1 * kMm);
  ExpectError(Register(stub(), tight, &r),
              grpc::StatusCode::FAILED_PRECONDITION, "a fit needs at least 3");

  v1::RegisterPointSetsRequest far = Table1Request(v1::REGISTRATION_METHOD_SVD);
  far.mutable_mount_points(6)->mutable_position()->set_x(1e308);
  ExpectError(Register(stub(), far, &r), grpc::StatusCode::INVALID_ARGUMENT,
              "mount hole 6");

  // Collinear holes: the library's reason comes through.
  v1::RegisterPointSetsRequest line;
  for (int i = 0; i < 4; ++i) {
    *line.add_workpiece_points() = Point("", Vector3d(0.1 * i, 0, 0));
    *line.add_mount_points() = Point("", Vector3d(0.1 * i, 1, 0));
  }
  ExpectError(Register(stub(), line, &r), grpc::StatusCode::INVALID_ARGUMENT,
              "collinear");
}

// ---------------------------------------------------------------------------
// ComputeTargetPose

TEST_F(PlanningServiceTest, TargetPoseWithExplicitHandEyeMatchesTheTruth) {
  v1::ComputeTargetPoseRequest request = SceneTargetRequest();
  *request.mutable_x_world_base() =
      geometry::ToProto(scene_.X_world_base, "world", "base");
  *request.mutable_x_tool_eebody() =
      geometry::ToProto(scene_.X_tool_eebody, "tool", "ee_body");
  v1::TargetPose t;
  const grpc::Status s = Target(stub(), request, &t);
  ASSERT_TRUE(s.ok()) << s.error_message();
  ExpectSceneTruth(t);
  EXPECT_TRUE(fake().requested.empty());  // the source was not asked
}

TEST_F(PlanningServiceTest, TargetPoseWithHandEyeFromTheSource) {
  fake().records["hand_eye-000002"] =
      HandEye{"hand_eye-000002", scene_.X_world_base, scene_.X_tool_eebody};
  // A wrong record under another id, to see which one is used.
  fake().records["hand_eye-000001"] = HandEye{
      "hand_eye-000001", Isometry3d::Identity(), Isometry3d::Identity()};
  fake().active = "hand_eye-000002";
  v1::TargetPose t;
  // Neither transform nor id: the active record.
  v1::ComputeTargetPoseRequest request = SceneTargetRequest();
  grpc::Status s = Target(stub(), request, &t);
  ASSERT_TRUE(s.ok()) << s.error_message();
  ExpectSceneTruth(t);
  // By id.
  fake().active = "hand_eye-000001";
  request.set_hand_eye_calibration_id("hand_eye-000002");
  s = Target(stub(), request, &t);
  ASSERT_TRUE(s.ok()) << s.error_message();
  ExpectSceneTruth(t);
  EXPECT_THAT(fake().requested, ::testing::ElementsAre("", "hand_eye-000002"));
  // Unknown id and no active record: the source's codes.
  request.set_hand_eye_calibration_id("hand_eye-000099");
  ExpectError(Target(stub(), request, &t), grpc::StatusCode::NOT_FOUND,
              "no such record");
  fake().active.clear();
  request.clear_hand_eye_calibration_id();
  ExpectError(Target(stub(), request, &t),
              grpc::StatusCode::FAILED_PRECONDITION, "no active hand-eye");
}

TEST_F(PlanningServiceTest, TargetPoseWithoutCurrentJointsStillReachable) {
  // Without current joints the IK picks the solution nearest HOME; the pose
  // itself is the same.
  v1::ComputeTargetPoseRequest request = SceneTargetRequest();
  request.clear_current_joints();
  *request.mutable_x_world_base() =
      geometry::ToProto(scene_.X_world_base, "world", "base");
  *request.mutable_x_tool_eebody() =
      geometry::ToProto(scene_.X_tool_eebody, "tool", "ee_body");
  v1::TargetPose t;
  ASSERT_TRUE(Target(stub(), request, &t).ok());
  EXPECT_TRUE(t.reachable());
  auto kin = kinematics::Kr210Kinematics::Create();
  auto q = geometry::FromProto(t.joints(), "joints");
  ASSERT_TRUE(q.ok());
  const geometry::PoseError e = geometry::PoseDifference(
      *kin->Forward(*q, GripperTool()), scene_.X_base_tool_target);
  EXPECT_LT(e.translation_m, 1e-9);
  EXPECT_LT(e.rotation_rad, 1e-9);
}

TEST_F(PlanningServiceTest, UnreachableTargetIsReportedNotAnError) {
  v1::ComputeTargetPoseRequest request = SceneTargetRequest();
  *request.mutable_x_world_base() =
      geometry::ToProto(scene_.X_world_base, "world", "base");
  *request.mutable_x_tool_eebody() =
      geometry::ToProto(scene_.X_tool_eebody, "tool", "ee_body");
  // Move the workpiece 4 m further along world x.
  v1::Vector3& t = *request.mutable_workpiece_to_mount()->mutable_translation();
  t.set_x(t.x() + 4.0);
  v1::TargetPose reply;
  const grpc::Status s = Target(stub(), request, &reply);
  ASSERT_TRUE(s.ok()) << s.error_message();
  EXPECT_FALSE(reply.reachable());
  EXPECT_THAT(reply.unreachable_reason(), HasSubstr("out of reach"));
  EXPECT_EQ(reply.joints().positions_size(), 0);
  EXPECT_TRUE(reply.has_x_base_tool_target());  // still says where it is
}

TEST_F(PlanningServiceTest, TargetPoseBadRequestsNameTheField) {
  v1::TargetPose t;
  ExpectError(Target(stub(), v1::ComputeTargetPoseRequest(), &t),
              grpc::StatusCode::INVALID_ARGUMENT,
              "workpiece_to_mount: not set");
  v1::ComputeTargetPoseRequest request = SceneTargetRequest();
  request.mutable_workpiece_to_mount()->mutable_rotation()->set_w(2);
  ExpectError(Target(stub(), request, &t), grpc::StatusCode::INVALID_ARGUMENT,
              "workpiece_to_mount.rotation: |q| =");
  request = SceneTargetRequest();
  request.mutable_workpiece_to_mount()->set_frame("base");
  ExpectError(Target(stub(), request, &t), grpc::StatusCode::INVALID_ARGUMENT,
              "workpiece_to_mount.frame is \"base\", expected \"world\"");
  request = SceneTargetRequest();
  request.clear_x_world_eebody();
  ExpectError(Target(stub(), request, &t), grpc::StatusCode::INVALID_ARGUMENT,
              "X_world_eebody: not set");
  request = SceneTargetRequest();
  *request.mutable_x_world_base() =
      geometry::ToProto(scene_.X_world_base, "world", "base");
  ExpectError(Target(stub(), request, &t), grpc::StatusCode::INVALID_ARGUMENT,
              "X_tool_eebody: not set; give both X_world_base and "
              "X_tool_eebody");
  request.set_hand_eye_calibration_id("hand_eye-000002");
  ExpectError(Target(stub(), request, &t), grpc::StatusCode::INVALID_ARGUMENT,
              "hand_eye_calibration_id: \"hand_eye-000002\" given together");
  request = SceneTargetRequest();
  *request.mutable_x_world_base() =
      geometry::ToProto(scene_.X_world_base, "base", "world");
  *request.mutable_x_tool_eebody() =
      geometry::ToProto(scene_.X_tool_eebody, "tool", "ee_body");
  ExpectError(Target(stub(), request, &t), grpc::StatusCode::INVALID_ARGUMENT,
              "X_world_base.parent_frame is \"base\", expected \"world\"");
  request = SceneTargetRequest();
  request.mutable_current_joints()->mutable_positions()->RemoveLast();
  ExpectError(Target(stub(), request, &t), grpc::StatusCode::INVALID_ARGUMENT,
              "current_joints.positions: 5 values, need 6");
}

// ---------------------------------------------------------------------------
// Hand-eye from a (GMock'd) calibration service through the real client.

// One mock calibration server and one planning server for the suite.
class CalibrationClientTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    calibration_ = new MockCalibration;
    calibration_host_ = new service_kit::ServiceHost("calibration");
    calibration_host_->AddService(calibration_,
                                  v1::CalibrationService::service_full_name());
    const absl::Status s =
        calibration_host_->Start("127.0.0.1:0", "127.0.0.1:0");
    EXPECT_TRUE(s.ok()) << s;
    address_ =
        new std::string(absl::StrCat("127.0.0.1:", calibration_host_->port()));
    PlanningOptions options = TestOptions();
    options.set_calibration_address(*address_);
    planning_ = new PlanningServer(
        options, std::make_shared<CalibrationServiceHandEyeSource>(
                     *address_, absl::Seconds(5)));
  }
  static void TearDownTestSuite() {
    delete planning_;
    calibration_host_->Shutdown(absl::ZeroDuration());
    delete calibration_host_;
    delete calibration_;
    delete address_;
  }
  void TearDown() override {
    ::testing::Mock::VerifyAndClearExpectations(calibration_);
  }

  v1::ComputeTargetPoseRequest Request(const std::string& id) {
    PlanningServer& p = *planning_;
    v1::RegisterPointSetsRequest reg;
    for (size_t i = 0; i < scene_.p_workpiece_world.size(); ++i) {
      *reg.add_workpiece_points() = Point("", scene_.p_workpiece_world[i]);
      *reg.add_mount_points() = Point("", scene_.p_mount_world[i]);
    }
    v1::RegisterPointSetsResponse motion;
    EXPECT_TRUE(Register(p.stub(), reg, &motion).ok());
    v1::ComputeTargetPoseRequest r;
    *r.mutable_workpiece_to_mount() = motion.workpiece_to_mount();
    *r.mutable_x_world_eebody() =
        geometry::ToProto(scene_.X_world_eebody_now, "world", "ee_body");
    *r.mutable_current_joints() = geometry::ToProto(scene_.q_now);
    r.set_hand_eye_calibration_id(id);
    return r;
  }

  const Scene scene_ = MakeScene();
  static MockCalibration* calibration_;
  static service_kit::ServiceHost* calibration_host_;
  static std::string* address_;
  static PlanningServer* planning_;
};
MockCalibration* CalibrationClientTest::calibration_ = nullptr;
service_kit::ServiceHost* CalibrationClientTest::calibration_host_ = nullptr;
std::string* CalibrationClientTest::address_ = nullptr;
PlanningServer* CalibrationClientTest::planning_ = nullptr;

TEST_F(CalibrationClientTest, ActiveAndByIdRecords) {
  v1::GetCalibrationResponse active;
  *active.mutable_record() = HandEyeRecord(scene_, "hand_eye-000004");
  EXPECT_CALL(*calibration_,
              GetCalibration(_, Truly([](const v1::GetCalibrationRequest* r) {
                               return r->id().empty() &&
                                      r->kind() ==
                                          v1::CALIBRATION_KIND_HAND_EYE;
                             }),
                             _))
      .WillOnce(DoAll(SetArgPointee<2>(active), Return(grpc::Status::OK)));
  EXPECT_CALL(*calibration_,
              GetCalibration(_, Truly([](const v1::GetCalibrationRequest* r) {
                               return r->id() == "hand_eye-000003";
                             }),
                             _))
      .WillOnce(DoAll(SetArgPointee<2>(active), Return(grpc::Status::OK)));
  v1::TargetPose t;
  grpc::Status s = Target(planning_->stub(), Request(""), &t);
  ASSERT_TRUE(s.ok()) << s.error_message();
  EXPECT_TRUE(t.reachable());
  const geometry::PoseError e = geometry::PoseDifference(
      PoseOrDie(t.x_base_tool_target()), scene_.X_base_tool_target);
  EXPECT_LT(e.translation_m, 1e-9);
  EXPECT_LT(e.rotation_rad, 1e-9);
  for (int i = 0; i < 6; ++i) {
    EXPECT_NEAR(t.joints().positions(i), scene_.q_target[i], 1e-9);
  }
  s = Target(planning_->stub(), Request("hand_eye-000003"), &t);
  ASSERT_TRUE(s.ok()) << s.error_message();
}

TEST_F(CalibrationClientTest, CalibrationErrorsBecomeActionableCodes) {
  v1::GetCalibrationResponse probe;
  probe.mutable_record()->set_id("probe_tip-000001");
  probe.mutable_record()->set_kind(v1::CALIBRATION_KIND_PROBE_TIP);
  probe.mutable_record()->mutable_probe_tip()->set_probe_body("probe");
  v1::GetCalibrationResponse broken;
  *broken.mutable_record() = HandEyeRecord(scene_, "hand_eye-000005");
  broken.mutable_record()
      ->mutable_hand_eye()
      ->mutable_x_world_base()
      ->mutable_orientation()
      ->set_w(0.5);
  EXPECT_CALL(*calibration_, GetCalibration)
      .WillOnce(Return(grpc::Status(grpc::StatusCode::NOT_FOUND,
                                    "kind: no active HAND_EYE record")))
      .WillOnce(Return(grpc::Status(grpc::StatusCode::NOT_FOUND,
                                    "no record \"hand_eye-000042\"")))
      .WillOnce(DoAll(SetArgPointee<2>(probe), Return(grpc::Status::OK)))
      .WillOnce(DoAll(SetArgPointee<2>(broken), Return(grpc::Status::OK)))
      .WillOnce(Return(grpc::Status::OK));  // an empty answer
  v1::TargetPose t;
  grpc::Status s = Target(planning_->stub(), Request(""), &t);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_THAT(s.error_message(),
              HasSubstr("no active hand-eye calibration in the calibration "
                        "service at " +
                        *address_));
  s = Target(planning_->stub(), Request("hand_eye-000042"), &t);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::NOT_FOUND);
  EXPECT_THAT(s.error_message(), HasSubstr("hand_eye_calibration_id"));
  s = Target(planning_->stub(), Request("probe_tip-000001"), &t);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(s.error_message(),
              HasSubstr("is a CALIBRATION_KIND_PROBE_TIP record, not a "
                        "hand-eye calibration"));
  s = Target(planning_->stub(), Request(""), &t);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_THAT(s.error_message(),
              HasSubstr("calibration record \"hand_eye-000005\" "
                        "hand_eye.X_world_base.orientation"));
  s = Target(planning_->stub(), Request(""), &t);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_THAT(s.error_message(), HasSubstr("no active hand-eye calibration"));
}

// A loopback port that refuses connections: bound, never listening.
class RefusingPort {
 public:
  RefusingPort() {
    fd_ = socket(AF_INET, SOCK_STREAM, 0);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    bind(fd_, reinterpret_cast<sockaddr*>(&a), sizeof a);
    socklen_t len = sizeof a;
    getsockname(fd_, reinterpret_cast<sockaddr*>(&a), &len);
    port_ = ntohs(a.sin_port);
  }
  ~RefusingPort() { close(fd_); }
  std::string address() const { return absl::StrCat("127.0.0.1:", port_); }

 private:
  int fd_ = -1;
  uint16_t port_ = 0;
};

TEST(PlanningCreateTest, UnreachableCalibrationIsUnavailableNamingTheAddress) {
  // The production Create(), as the binary builds it.
  RefusingPort refusing;
  PlanningOptions options = TestOptions();
  options.set_calibration_address(refusing.address());
  service_kit::ServiceHost host("planning");
  absl::StatusOr<ParsedOptions> parsed = ValidateOptions(options);
  ASSERT_TRUE(parsed.ok()) << parsed.status();
  auto instance = Create(options, *parsed, host);
  ASSERT_TRUE(instance.ok()) << instance.status();
  ASSERT_TRUE(host.Start("127.0.0.1:0", "127.0.0.1:0").ok());
  auto stub = v1::PlanningService::NewStub(service_kit::CreateClientChannel(
      absl::StrCat("127.0.0.1:", host.port())));
  const Scene scene = MakeScene();
  v1::ComputeTargetPoseRequest request;
  request.mutable_workpiece_to_mount()->mutable_rotation()->set_w(1);
  *request.mutable_x_world_eebody() =
      geometry::ToProto(scene.X_world_eebody_now, "world", "ee_body");
  v1::TargetPose t;
  const grpc::Status s = Target(*stub, request, &t);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::UNAVAILABLE);
  EXPECT_THAT(s.error_message(),
              HasSubstr("the calibration service at " + refusing.address() +
                        " is unreachable"));
  // The other RPCs need no calibration service.
  v1::RegisterPointSetsResponse r;
  EXPECT_TRUE(
      Register(*stub, Table1Request(v1::REGISTRATION_METHOD_SVD), &r).ok());
  host.Shutdown(absl::Seconds(1));
}

// ---------------------------------------------------------------------------
// The tool from motion, its one owner.

class MockMotion : public v1::MotionService::Service {
 public:
  MOCK_METHOD(grpc::Status, GetState,
              (grpc::ServerContext*, const v1::GetStateRequest*,
               v1::RobotState*),
              (override));
};

TEST(MotionToolSourceTest, TakesMotionsToolAndRefusesADifferentFallback) {
  MockMotion motion;
  service_kit::ServiceHost host("motion");
  host.AddService(&motion, v1::MotionService::service_full_name());
  ASSERT_TRUE(host.Start("127.0.0.1:0", "127.0.0.1:0").ok());
  const std::string address = absl::StrCat("127.0.0.1:", host.port());
  EXPECT_CALL(motion, GetState)
      .WillRepeatedly([](grpc::ServerContext*, const v1::GetStateRequest*,
                         v1::RobotState* state) {
        *state->mutable_x_flange_tool() =
            geometry::ToProto(GripperTool(), "flange", "tool");
        return grpc::Status::OK;
      });
  MotionToolSource plain(address, absl::Seconds(2), std::nullopt, "planning");
  absl::StatusOr<Eigen::Isometry3d> X = plain.X_flange_tool();
  ASSERT_TRUE(X.ok()) << X.status();
  EXPECT_TRUE(X->isApprox(GripperTool(), 1e-12));
  // The same fallback passes; the bare flange (the old default) does not.
  MotionToolSource same(address, absl::Seconds(2), GripperTool(), "planning");
  EXPECT_TRUE(same.X_flange_tool().ok());
  MotionToolSource identity(address, absl::Seconds(2),
                            Eigen::Isometry3d::Identity(), "planning");
  const absl::Status mismatch = identity.X_flange_tool().status();
  EXPECT_EQ(mismatch.code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(mismatch.message(),
              HasSubstr("planning's X_flange_tool option (0.0000, 0.0000, "
                        "0.0000) m differs from motion's"));
  host.Shutdown(absl::ZeroDuration());
  RefusingPort refusing;
  MotionToolSource gone(refusing.address(), absl::Seconds(2), std::nullopt,
                        "planning");
  const absl::Status unavailable = gone.X_flange_tool().status();
  EXPECT_EQ(unavailable.code(), absl::StatusCode::kUnavailable);
  EXPECT_THAT(unavailable.message(),
              HasSubstr("motion at " + refusing.address() +
                        " (motion_address), which owns the tool"));
}

TEST(PlanningOptionsTest, ValidateReturnsTheParsedTool) {
  absl::StatusOr<ParsedOptions> parsed = ValidateOptions(TestOptions());
  ASSERT_TRUE(parsed.ok()) << parsed.status();
  EXPECT_TRUE(parsed->X_flange_tool.isApprox(GripperTool(), 1e-12));
  parsed = ValidateOptions(DefaultOptions());  // X_flange_tool unset
  ASSERT_TRUE(parsed.ok()) << parsed.status();
  EXPECT_TRUE(parsed->X_flange_tool.isApprox(Eigen::Isometry3d::Identity()));
}

TEST(PlanningOptionsTest, ValidateNamesTheField) {
  EXPECT_TRUE(ValidateOptions(DefaultOptions()).ok());
  PlanningOptions o = DefaultOptions();
  o.set_calibration_timeout_s(0);
  EXPECT_THAT(std::string(ValidateOptions(o).status().message()),
              HasSubstr("calibration_timeout_s"));
  o = DefaultOptions();
  o.set_trajectory_sample_period_s(1e-5);
  EXPECT_THAT(std::string(ValidateOptions(o).status().message()),
              HasSubstr("trajectory_sample_period_s"));
  o = DefaultOptions();
  o.set_joint_acceleration_per_speed(-1);
  EXPECT_THAT(std::string(ValidateOptions(o).status().message()),
              HasSubstr("joint_acceleration_per_speed"));
  o = DefaultOptions();
  *o.mutable_x_flange_tool() = geometry::ToProto(GripperTool(), "base", "tool");
  EXPECT_THAT(std::string(ValidateOptions(o).status().message()),
              HasSubstr("X_flange_tool.parent_frame is \"base\", expected "
                        "\"flange\""));
  o = DefaultOptions();
  o.set_calibration_address("nowhere");
  EXPECT_THAT(std::string(ValidateOptions(o).status().message()),
              HasSubstr("calibration_address"));
}

// ---------------------------------------------------------------------------
// PlanApproach

TEST_F(PlanningServiceTest, ApproachTrajectoryWithinLimitsEndsAtStandoff) {
  // Target from ComputeTargetPose, then the approach to it.
  v1::ComputeTargetPoseRequest target_request = SceneTargetRequest();
  *target_request.mutable_x_world_base() =
      geometry::ToProto(scene_.X_world_base, "world", "base");
  *target_request.mutable_x_tool_eebody() =
      geometry::ToProto(scene_.X_tool_eebody, "tool", "ee_body");
  v1::TargetPose target;
  ASSERT_TRUE(Target(stub(), target_request, &target).ok());

  v1::PlanApproachRequest request;
  *request.mutable_x_base_tool_current() =
      geometry::ToProto(scene_.X_base_tool_now, "base", "tool");
  *request.mutable_x_base_tool_target() = target.x_base_tool_target();
  *request.mutable_current_joints() = geometry::ToProto(scene_.q_now);
  v1::ApproachPlan plan;
  const grpc::Status s = Approach(stub(), request, &plan);
  ASSERT_TRUE(s.ok()) << s.error_message();

  ASSERT_EQ(plan.waypoints_size(), 3);
  EXPECT_EQ(plan.waypoints(0).name(), "current");
  EXPECT_EQ(plan.waypoints(1).name(), "standoff");
  EXPECT_EQ(plan.waypoints(2).name(), "contact");
  // Stand-off: 0.05 m (default) back along the target's tool z (default).
  const Isometry3d X_standoff = PoseOrDie(plan.waypoints(1).x_base_tool());
  EXPECT_LT((X_standoff.translation() -
             (scene_.X_base_tool_target.translation() -
              0.05 * scene_.X_base_tool_target.linear().col(2)))
                .norm(),
            1e-9);
  EXPECT_LT(geometry::AngleBetween(X_standoff.linear(),
                                   scene_.X_base_tool_target.linear()),
            1e-9);
  const geometry::KukaFrame k = geometry::KukaFromTransform(X_standoff);
  EXPECT_NEAR(plan.waypoints(1).kuka().x(), k.x, 1e-12);
  EXPECT_NEAR(plan.waypoints(1).kuka().b(), k.b, 1e-12);
  // Joints of each waypoint reach its pose; contact = the true target joints.
  auto kin = kinematics::Kr210Kinematics::Create();
  for (int w = 0; w < 3; ++w) {
    auto q = geometry::FromProto(plan.waypoints(w).joints(), "joints");
    ASSERT_TRUE(q.ok());
    const geometry::PoseError e =
        geometry::PoseDifference(*kin->Forward(*q, GripperTool()),
                                 PoseOrDie(plan.waypoints(w).x_base_tool()));
    EXPECT_LT(e.translation_m, 1e-9) << w;
    EXPECT_LT(e.rotation_rad, 1e-9) << w;
  }
  for (int i = 0; i < 6; ++i) {
    EXPECT_NEAR(plan.waypoints(2).joints().positions(i), scene_.q_target[i],
                1e-9);
  }

  // The trajectory: current -> stand-off joints, within 0.2 x the limits.
  const v1::JointTrajectory& traj = plan.trajectory();
  ASSERT_GE(traj.points_size(), 2);
  const kinematics::Kr210Parameters p;
  double worst_v = 0, worst_a = 0;
  for (int k = 0; k < traj.points_size(); ++k) {
    const v1::JointTrajectoryPoint& pt = traj.points(k);
    ASSERT_EQ(pt.positions_size(), 6);
    ASSERT_EQ(pt.velocities_size(), 6);
    for (int i = 0; i < 6; ++i) {
      const double vmax = 0.2 * p.limits[i].max_speed_rad_s;
      const double amax = 2.5 * vmax;
      worst_v = std::max(worst_v, std::abs(pt.velocities(i)) / vmax);
      if (k == 0) continue;
      const v1::JointTrajectoryPoint& prev = traj.points(k - 1);
      const double h = pt.time_from_start_s() - prev.time_from_start_s();
      ASSERT_GT(h, 0);
      ASSERT_LE(h, 0.012 + 1e-12);
      worst_v = std::max(
          worst_v, std::abs(pt.positions(i) - prev.positions(i)) / h / vmax);
      worst_a = std::max(
          worst_a, std::abs(pt.velocities(i) - prev.velocities(i)) / h / amax);
    }
  }
  std::printf(
      "approach via RPC: %d points, %.3f s; max |v|/vmax %.9f, max "
      "|a|/amax %.9f (at 0.2 speed)\n",
      traj.points_size(), plan.duration_s(), worst_v, worst_a);
  EXPECT_LE(worst_v, 1 + 1e-9);
  EXPECT_LE(worst_a, 1 + 1e-9);
  EXPECT_GT(worst_v, 0.99);
  for (int i = 0; i < 6; ++i) {
    EXPECT_EQ(traj.points(0).positions(i), scene_.q_now[i]);
    EXPECT_EQ(traj.points(traj.points_size() - 1).positions(i),
              plan.waypoints(1).joints().positions(i));
    EXPECT_EQ(traj.points(traj.points_size() - 1).velocities(i), 0);
  }
  EXPECT_EQ(traj.points(traj.points_size() - 1).time_from_start_s(),
            plan.duration_s());

  // Full speed is faster; a custom axis and distance move the stand-off.
  request.set_speed_fraction(1.0);
  request.set_standoff_m(0.02);
  *request.mutable_insertion_axis_tool() = geometry::ToProto(Vector3d(1, 0, 0));
  v1::ApproachPlan fast;
  ASSERT_TRUE(Approach(stub(), request, &fast).ok());
  EXPECT_LT(fast.duration_s(), plan.duration_s());
  EXPECT_LT((PoseOrDie(fast.waypoints(1).x_base_tool()).translation() -
             (scene_.X_base_tool_target.translation() -
              0.02 * scene_.X_base_tool_target.linear().col(0)))
                .norm(),
            1e-9);
}

TEST_F(PlanningServiceTest, ApproachBadRequestsAndUnreachableTargets) {
  v1::PlanApproachRequest good;
  *good.mutable_x_base_tool_target() =
      geometry::ToProto(scene_.X_base_tool_target, "base", "tool");
  *good.mutable_current_joints() = geometry::ToProto(scene_.q_now);
  v1::ApproachPlan plan;
  ASSERT_TRUE(Approach(stub(), good, &plan).ok());

  ExpectError(Approach(stub(), v1::PlanApproachRequest(), &plan),
              grpc::StatusCode::INVALID_ARGUMENT,
              "X_base_tool_target: not set");
  v1::PlanApproachRequest r = good;
  r.clear_current_joints();
  ExpectError(Approach(stub(), r, &plan), grpc::StatusCode::INVALID_ARGUMENT,
              "current_joints: not set");
  r = good;
  r.set_speed_fraction(1.5);
  ExpectError(Approach(stub(), r, &plan), grpc::StatusCode::INVALID_ARGUMENT,
              "speed_fraction: 1.5 is outside [0.01, 1]");
  r = good;
  r.set_standoff_m(-0.01);
  ExpectError(Approach(stub(), r, &plan), grpc::StatusCode::INVALID_ARGUMENT,
              "standoff_m: -0.01 m");
  r = good;
  *r.mutable_insertion_axis_tool() = geometry::ToProto(Vector3d(0, 3, 0));
  ExpectError(Approach(stub(), r, &plan), grpc::StatusCode::INVALID_ARGUMENT,
              "insertion_axis_tool:");
  r = good;
  r.mutable_current_joints()->set_positions(4, kNaN);
  ExpectError(Approach(stub(), r, &plan), grpc::StatusCode::INVALID_ARGUMENT,
              "current_joints.positions[4] (A5): NaN");
  r = good;
  r.mutable_current_joints()->set_positions(1, 0.5);  // A2 above -5 deg
  ExpectError(Approach(stub(), r, &plan), grpc::StatusCode::INVALID_ARGUMENT,
              "current_joints: joint limits");
  r = good;
  Isometry3d off = scene_.X_base_tool_now;
  off.translation().z() += 0.01;
  *r.mutable_x_base_tool_current() = geometry::ToProto(off, "base", "tool");
  ExpectError(Approach(stub(), r, &plan), grpc::StatusCode::INVALID_ARGUMENT,
              "X_base_tool_current: differs from the forward kinematics");
  r = good;
  r.mutable_x_base_tool_target()->set_child_frame("ee_body");
  ExpectError(Approach(stub(), r, &plan), grpc::StatusCode::INVALID_ARGUMENT,
              "X_base_tool_target.child_frame is \"ee_body\"");
  // 3 m away: out of reach, a precondition saying why.
  r = good;
  r.mutable_x_base_tool_target()->mutable_position()->set_x(
      scene_.X_base_tool_target.translation().x() + 3.0);
  ExpectError(Approach(stub(), r, &plan), grpc::StatusCode::FAILED_PRECONDITION,
              "stand-off (50.0 mm before the target along the insertion "
              "axis) is out of reach: target out of reach");
}

}  // namespace
}  // namespace visforce::planning
