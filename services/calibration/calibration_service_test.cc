// In-process: the calibration service on port 0 with real gRPC stubs, on a
// fresh SQLite file per test, against synthetic ground truth.
#include "services/calibration/calibration_service.h"

#include <gmock/gmock.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "absl/time/time.h"
#include "libs/geometry/proto_conversions.h"
#include "libs/kinematics/kr210.h"
#include "libs/service_kit/client/http_get.h"
#include "libs/service_kit/grpc_client_env.h"

namespace visforce::calibration {
namespace {

using ::testing::HasSubstr;
using ::testing::Not;
using ::testing::UnorderedElementsAre;

constexpr double kPi = 3.14159265358979323846;
constexpr double kDeg = kPi / 180.0;
constexpr double kMm = 1e-3;

// ---- Test-local geometry (independent of the code under test). ----

Eigen::Matrix3d Rot(const Eigen::Vector3d& v) {
  const double a = v.norm();
  if (a == 0) return Eigen::Matrix3d::Identity();
  return Eigen::AngleAxisd(a, v / a).toRotationMatrix();
}

Eigen::Matrix3d RandomRotation(std::mt19937& rng) {
  std::normal_distribution<double> g(0, 1);
  return Eigen::Quaterniond(g(rng), g(rng), g(rng), g(rng))
      .normalized()
      .toRotationMatrix();
}

Eigen::Isometry3d MakePose(const Eigen::Matrix3d& R, const Eigen::Vector3d& t) {
  Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
  X.linear() = R;
  X.translation() = t;
  return X;
}

double RotationError(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b) {
  return Eigen::AngleAxisd(a.linear().transpose() * b.linear()).angle();
}
double TranslationError(const Eigen::Isometry3d& a,
                        const Eigen::Isometry3d& b) {
  return (a.translation() - b.translation()).norm();
}

Eigen::Isometry3d FromPose(const v1::Pose& p) {
  auto X = geometry::FromProto(p, "test");
  EXPECT_TRUE(X.ok()) << X.status();
  return X.ok() ? *X : Eigen::Isometry3d::Identity();
}

// ---- The synthetic cell. ----

// True hand-eye transforms and the sensors' noise. The tracker is worst
// along its depth axis, here world x (as with cameras looking along x).
struct Cell {
  Eigen::Isometry3d X_world_base;   // truth A
  Eigen::Isometry3d X_tool_eebody;  // truth C
  Eigen::Vector3d tracker_sigma_world{0.3 * kMm, 0.1 * kMm, 0.1 * kMm};
  double tracker_rotation_sigma = 0.5e-3;
  double robot_translation_sigma = 0.05 * kMm;
  double robot_rotation_sigma = 0.01 * kDeg;
};

Cell MakeCell(uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-1, 1);
  Cell cell;
  cell.X_world_base =
      MakePose(RandomRotation(rng),
               Eigen::Vector3d(2.5 + 0.3 * u(rng), -0.8 + 0.3 * u(rng),
                               1.0 + 0.3 * u(rng)));
  cell.X_tool_eebody = MakePose(
      RandomRotation(rng),
      Eigen::Vector3d(0.06 * u(rng), 0.06 * u(rng), 0.12 + 0.03 * u(rng)));
  return cell;
}

v1::HandEyeNoise CellNoise(const Cell& cell) {
  v1::HandEyeNoise n;
  *n.mutable_tracker_position_stddev_m() =
      geometry::ToProto(cell.tracker_sigma_world);
  n.set_tracker_rotation_stddev_rad(cell.tracker_rotation_sigma);
  n.set_robot_position_stddev_m(cell.robot_translation_sigma);
  n.set_robot_rotation_stddev_rad(cell.robot_rotation_sigma);
  return n;
}

// D_i = A B_i C measured with tracker noise, B_i reported with robot noise.
std::vector<v1::HandEyeSample> MakeSamples(
    const Cell& cell, const std::vector<Eigen::Isometry3d>& X_base_tool_true,
    uint32_t seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> g(0, 1);
  auto gauss3 = [&] { return Eigen::Vector3d(g(rng), g(rng), g(rng)); };
  std::vector<v1::HandEyeSample> out;
  for (const Eigen::Isometry3d& B : X_base_tool_true) {
    const Eigen::Isometry3d D = cell.X_world_base * B * cell.X_tool_eebody;
    const Eigen::Isometry3d D_measured = MakePose(
        D.linear() * Rot(cell.tracker_rotation_sigma * gauss3()),
        D.translation() + cell.tracker_sigma_world.cwiseProduct(gauss3()));
    const Eigen::Isometry3d B_reported =
        MakePose(B.linear() * Rot(cell.robot_rotation_sigma * gauss3()),
                 B.translation() + cell.robot_translation_sigma * gauss3());
    v1::HandEyeSample s;
    *s.mutable_x_base_tool() = geometry::ToProto(B_reported, "base", "tool");
    *s.mutable_x_world_eebody() =
        geometry::ToProto(D_measured, "world", "ee_body");
    out.push_back(s);
  }
  return out;
}

// Tool pointing down (flange +X along base -Z) in front of the robot.
Eigen::Isometry3d NominalToolPose() {
  return MakePose(Rot(Eigen::Vector3d(0, kPi / 2, 0)),
                  Eigen::Vector3d(1.6, 0.2, 1.2));
}

// Probe poses pivoting about its tip: tilts up to `max_tilt` in a cone and
// spins of up to +-max_tilt about the probe axis, with isotropic tracker
// position noise.
struct Pivot {
  Eigen::Vector3d p_probebody_tip{0.012, -0.021, 0.153};
  Eigen::Vector3d p_world_pivot{0.45, 0.2, 1.8};
};
std::vector<v1::Pose> MakePivotSamples(const Pivot& truth, int n,
                                       double max_tilt, double sigma_m,
                                       uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(0, 1);
  std::normal_distribution<double> g(0, 1);
  std::vector<v1::Pose> out;
  for (int i = 0; i < n; ++i) {
    const double azimuth = 2 * kPi * i / n;
    const double tilt = max_tilt * (0.3 + 0.7 * u(rng));
    const Eigen::Matrix3d R =
        Rot(tilt * Eigen::Vector3d(std::cos(azimuth), std::sin(azimuth), 0)) *
        Rot(Eigen::Vector3d(0, 0, max_tilt * (2 * u(rng) - 1)));
    // R p_tip + t = p_pivot.
    const Eigen::Vector3d t = truth.p_world_pivot - R * truth.p_probebody_tip +
                              sigma_m * Eigen::Vector3d(g(rng), g(rng), g(rng));
    out.push_back(geometry::ToProto(MakePose(R, t), "world", "probe_body"));
  }
  return out;
}

// ---- A real server on port 0, with its own SQLite file. ----

class TestServer {
 public:
  explicit TestServer(std::string db_path) : db_path_(std::move(db_path)) {
    for (const char* suffix : {"", "-wal", "-shm"}) {
      std::remove(absl::StrCat(db_path_, suffix).c_str());
    }
    Start();
  }
  ~TestServer() {
    Stop();
    for (const char* suffix : {"", "-wal", "-shm"}) {
      std::remove(absl::StrCat(db_path_, suffix).c_str());
    }
  }

  void Start() {
    host_ = std::make_unique<service_kit::ServiceHost>("calibration");
    CalibrationOptions options = DefaultOptions();
    options.set_database_path(db_path_);
    absl::StatusOr<ParsedOptions> parsed = ValidateOptions(options);
    ASSERT_TRUE(parsed.ok()) << parsed.status();
    auto instance = Create(options, *parsed, *host_);
    ASSERT_TRUE(instance.ok()) << instance.status();
    instance_ = *std::move(instance);
    ASSERT_TRUE(host_->Start("127.0.0.1:0", "127.0.0.1:0").ok());
    stub_ = v1::CalibrationService::NewStub(service_kit::CreateClientChannel(
        absl::StrCat("127.0.0.1:", host_->port())));
  }
  // (ServiceHost's shutdown takes about 2 s: servers are shared where the
  // tests allow it.)
  void Stop() {
    if (host_ == nullptr) return;
    host_->Shutdown(absl::Seconds(1));
    stub_.reset();
    host_.reset();  // the service must outlive the host
    instance_.reset();
  }
  void Restart() {
    Stop();
    Start();
  }

  std::vector<Eigen::Isometry3d> CalibrationPoses(uint32_t count) {
    v1::GenerateHandEyePosesRequest request;
    *request.mutable_x_base_tool_nominal() =
        geometry::ToProto(NominalToolPose(), "base", "tool");
    request.set_count(count);
    v1::GenerateHandEyePosesResponse response;
    const grpc::Status s = Generate(request, &response);
    EXPECT_TRUE(s.ok()) << s.error_message();
    std::vector<Eigen::Isometry3d> out;
    for (const v1::Pose& p : response.x_base_tool()) out.push_back(FromPose(p));
    return out;
  }

  v1::SolveHandEyeRequest HandEyeRequest(const Cell& cell, uint32_t count,
                                         uint32_t seed) {
    v1::SolveHandEyeRequest request;
    for (const v1::HandEyeSample& s :
         MakeSamples(cell, CalibrationPoses(count), seed)) {
      *request.add_samples() = s;
    }
    *request.mutable_noise() = CellNoise(cell);
    return request;
  }

  grpc::Status Solve(const v1::SolveHandEyeRequest& request,
                     v1::SolveHandEyeResponse* response,
                     absl::Duration deadline = absl::InfiniteDuration()) {
    grpc::ClientContext context;
    if (deadline != absl::InfiniteDuration()) {
      context.set_deadline(absl::ToChronoTime(absl::Now() + deadline));
    }
    return stub_->SolveHandEye(&context, request, response);
  }
  grpc::Status SolvePivot(const v1::SolvePivotRequest& request,
                          v1::SolvePivotResponse* response) {
    grpc::ClientContext context;
    return stub_->SolvePivot(&context, request, response);
  }
  grpc::Status Verify(const v1::VerifyHandEyeRequest& request,
                      v1::VerifyHandEyeResponse* response) {
    grpc::ClientContext context;
    return stub_->VerifyHandEye(&context, request, response);
  }
  grpc::Status Get(const v1::GetCalibrationRequest& request,
                   v1::GetCalibrationResponse* response) {
    grpc::ClientContext context;
    return stub_->GetCalibration(&context, request, response);
  }
  grpc::Status List(const v1::ListCalibrationsRequest& request,
                    v1::ListCalibrationsResponse* response) {
    grpc::ClientContext context;
    return stub_->ListCalibrations(&context, request, response);
  }
  grpc::Status Activate(const std::string& id, v1::CalibrationRecord* out) {
    grpc::ClientContext context;
    v1::ActivateCalibrationRequest request;
    request.set_id(id);
    return stub_->ActivateCalibration(&context, request, out);
  }
  grpc::Status Generate(const v1::GenerateHandEyePosesRequest& request,
                        v1::GenerateHandEyePosesResponse* response) {
    grpc::ClientContext context;
    return stub_->GenerateHandEyePoses(&context, request, response);
  }

  // Every record, newest first.
  std::vector<v1::CalibrationRecord> AllRecords() {
    v1::ListCalibrationsRequest request;
    request.set_page_size(1000);
    v1::ListCalibrationsResponse response;
    EXPECT_TRUE(List(request, &response).ok());
    return {response.records().begin(), response.records().end()};
  }

  std::string Metrics() {
    auto body = service_kit::client::HttpGet("127.0.0.1", host_->metrics_port(),
                                             "/metrics");
    EXPECT_TRUE(body.ok()) << body.status();
    return body.ok() ? *body : "";
  }

 private:
  std::string db_path_;
  std::unique_ptr<service_kit::ServiceHost> host_;
  std::unique_ptr<service_kit::ServiceInstance> instance_;
  std::unique_ptr<v1::CalibrationService::Stub> stub_;
};

std::string UniqueDbPath(const std::string& tag) {
  const ::testing::TestInfo* info =
      ::testing::UnitTest::GetInstance()->current_test_info();
  std::string name =
      info == nullptr
          ? tag
          : absl::StrCat(tag, "_", info->test_suite_name(), "_", info->name());
  for (char& c : name) {
    if (c == '/') c = '_';
  }
  return absl::StrCat(::testing::TempDir(), "/calsvc_", name, "_", getpid(),
                      ".db");
}

// Tests that touch the store: a server and a database of their own.
class CalibrationServiceTest : public ::testing::Test {
 protected:
  void SetUp() override {
    server_ = std::make_unique<TestServer>(UniqueDbPath("own"));
  }
  void TearDown() override { server_.reset(); }
  TestServer& server() { return *server_; }

 private:
  std::unique_ptr<TestServer> server_;
};

// Tests that store nothing share one server per process (the rule: they
// never set `store`, and never look at the records).
class SharedServerEnvironment : public ::testing::Environment {
 public:
  static TestServer& Get() {
    if (server_ == nullptr) {
      server_ = std::make_unique<TestServer>(UniqueDbPath("shared"));
    }
    return *server_;
  }
  void TearDown() override { server_.reset(); }

 private:
  static inline std::unique_ptr<TestServer> server_;
};
[[maybe_unused]] ::testing::Environment* const kSharedServerEnvironment =
    ::testing::AddGlobalTestEnvironment(new SharedServerEnvironment);

class StatelessTest : public ::testing::Test {
 protected:
  TestServer& server() { return SharedServerEnvironment::Get(); }
};

void ExpectError(const grpc::Status& s, grpc::StatusCode code,
                 const std::string& text) {
  EXPECT_EQ(s.error_code(), code) << s.error_message();
  EXPECT_THAT(s.error_message(), HasSubstr(text));
}

// ---- GenerateHandEyePoses ----

TEST_F(StatelessTest, GeneratedPosesAreReachableWithNearestJoints) {
  auto kinematics = kinematics::Kr210Kinematics::Create();
  ASSERT_TRUE(kinematics.ok());
  for (uint32_t count : {27u, 40u}) {
    v1::GenerateHandEyePosesRequest request;
    *request.mutable_x_base_tool_nominal() =
        geometry::ToProto(NominalToolPose(), "base", "tool");
    request.set_count(count);
    v1::GenerateHandEyePosesResponse response;
    const grpc::Status s = server().Generate(request, &response);
    ASSERT_TRUE(s.ok()) << s.error_message();
    ASSERT_EQ(response.x_base_tool_size(), static_cast<int>(count));
    ASSERT_EQ(response.joints_size(), static_cast<int>(count));
    // The nominal pose comes first.
    const Eigen::Isometry3d first = FromPose(response.x_base_tool(0));
    EXPECT_LT(TranslationError(first, NominalToolPose()), 1e-12);
    EXPECT_LT(RotationError(first, NominalToolPose()), 1e-9);

    geometry::Joints previous = kinematics::HomeJoints();
    double max_tilt = 0, max_shift = 0;
    for (int i = 0; i < response.x_base_tool_size(); ++i) {
      const Eigen::Isometry3d X = FromPose(response.x_base_tool(i));
      EXPECT_EQ(response.x_base_tool(i).parent_frame(), "base");
      EXPECT_EQ(response.x_base_tool(i).child_frame(), "tool");
      max_tilt = std::max(max_tilt, RotationError(X, NominalToolPose()));
      max_shift = std::max(max_shift, TranslationError(X, NominalToolPose()));
      ASSERT_EQ(response.joints(i).positions_size(), 6);
      geometry::Joints q;
      for (int j = 0; j < 6; ++j) q[j] = response.joints(i).positions(j);
      EXPECT_TRUE(kinematics->CheckJointLimits(q).ok()) << "pose " << i;
      // The joints reach the pose ...
      auto fk = kinematics->Forward(q);
      ASSERT_TRUE(fk.ok());
      EXPECT_LT(TranslationError(*fk, X), 1e-9) << "pose " << i;
      EXPECT_LT(RotationError(*fk, X), 1e-9) << "pose " << i;
      // ... and are the solution nearest the previous pose's joints.
      kinematics::IkOptions ik;
      ik.reference = previous;
      auto all = kinematics->Inverse(X, ik);
      ASSERT_TRUE(all.ok());
      double best = 1e9;
      for (const geometry::Joints& c : all->solutions) {
        best = std::min(best, kinematics::WeightedJointDistance(c, previous));
      }
      EXPECT_NEAR(kinematics::WeightedJointDistance(q, previous), best, 1e-9)
          << "pose " << i;
      previous = q;
    }
    // Defaults: 20 deg tilts (10 deg for the half-angle ones), 0.1 m shifts.
    EXPECT_NEAR(max_tilt, 20 * kDeg, 1e-9);
    EXPECT_NEAR(max_shift, 0.1, 1e-9);
  }
}

TEST_F(StatelessTest, GeneratedPosesKeepTheMarkersFacingTheCameras) {
  // Marker normal = tool z, which the nominal pose turns to base +x; the
  // cameras are along base +x. Tilting by 20 deg about an axis at angle
  // theta to the normal turns it by 2 asin(sin(theta) sin(10 deg)): 0 for
  // the 2 tilts about tool z, 14.1 deg for the 8 about x+-z and y+-z, 16.3
  // deg for the 8 about the body diagonals, 20 deg for the 8 about x, y and
  // x+-y. A 15 deg limit keeps the nominal, 2 and 8: 11 poses.
  v1::GenerateHandEyePosesRequest request;
  *request.mutable_x_base_tool_nominal() =
      geometry::ToProto(NominalToolPose(), "base", "tool");
  request.set_count(27);
  *request.mutable_marker_normal_tool() =
      geometry::ToProto(Eigen::Vector3d(0, 0, 1));
  *request.mutable_camera_direction_base() =
      geometry::ToProto(Eigen::Vector3d(1, 0, 0));
  request.set_max_marker_angle_rad(15 * kDeg);
  v1::GenerateHandEyePosesResponse response;
  const grpc::Status s = server().Generate(request, &response);
  ASSERT_TRUE(s.ok()) << s.error_message();
  EXPECT_EQ(response.x_base_tool_size(), 11);
  for (const v1::Pose& p : response.x_base_tool()) {
    const Eigen::Vector3d n = FromPose(p).linear() * Eigen::Vector3d::UnitZ();
    EXPECT_LE(std::acos(std::clamp(n.x(), -1.0, 1.0)), 15 * kDeg + 1e-9);
  }
}

// ---- SolveHandEye ----

class HandEyeMethodTest
    : public StatelessTest,
      public ::testing::WithParamInterface<v1::HandEyeMethod> {};

TEST_P(HandEyeMethodTest, RecoversTheTrueTransforms) {
  const Cell cell = MakeCell(7);
  v1::SolveHandEyeRequest request = server().HandEyeRequest(cell, 40, 11);
  request.set_method(GetParam());
  v1::SolveHandEyeResponse response;
  const grpc::Status s = server().Solve(request, &response);
  ASSERT_TRUE(s.ok()) << s.error_message();

  const Eigen::Isometry3d A = FromPose(response.result().x_world_base());
  const Eigen::Isometry3d C = FromPose(response.result().x_tool_eebody());
  EXPECT_EQ(response.result().x_world_base().parent_frame(), "world");
  EXPECT_EQ(response.result().x_world_base().child_frame(), "base");
  EXPECT_EQ(response.result().x_tool_eebody().parent_frame(), "tool");
  EXPECT_EQ(response.result().x_tool_eebody().child_frame(), "ee_body");
  const double eA_t = TranslationError(A, cell.X_world_base);
  const double eA_r = RotationError(A, cell.X_world_base);
  const double eC_t = TranslationError(C, cell.X_tool_eebody);
  const double eC_r = RotationError(C, cell.X_tool_eebody);
  std::printf(
      "[ measured ] %s: X_world_base %.3f mm %.4f deg, X_tool_eebody %.3f mm "
      "%.4f deg, rms %.3f mm %.4f deg\n",
      v1::HandEyeMethod_Name(GetParam()).c_str(), eA_t / kMm, eA_r / kDeg,
      eC_t / kMm, eC_r / kDeg, response.result().translation_rms_m() / kMm,
      response.result().rotation_rms_rad() / kDeg);
  const bool refined = GetParam() == v1::HAND_EYE_METHOD_REFINED ||
                       GetParam() == v1::HAND_EYE_METHOD_UNSPECIFIED;
  // 40 samples, tracker 0.1-0.3 mm and 0.03 deg. The closed forms weight
  // every sample alike (and A's rotation error acts at the 2.7 m lever of
  // the base): ~1-1.5 mm; the noise-weighted refinement: ~0.2 mm.
  EXPECT_LT(eA_t, (refined ? 0.5 : 2.5) * kMm);
  EXPECT_LT(eA_r, (refined ? 0.02 : 0.08) * kDeg);
  EXPECT_LT(eC_t, (refined ? 0.3 : 0.6) * kMm);
  EXPECT_LT(eC_r, (refined ? 0.04 : 0.08) * kDeg);

  // Residuals per sample, at the noise level (rms of 0.35 mm noise in 3-D).
  ASSERT_EQ(response.residuals_size(), 40);
  EXPECT_GT(response.result().translation_rms_m(), 0.1 * kMm);
  EXPECT_LT(response.result().translation_rms_m(), 0.7 * kMm);
  EXPECT_LT(response.result().rotation_rms_rad(), 3e-3);
  for (const auto& r : response.residuals()) {
    EXPECT_TRUE(std::isfinite(r.normalized()));
    EXPECT_GT(r.normalized(), 0);
  }
  EXPECT_EQ(response.result().samples_used(), 40u);
  EXPECT_TRUE(response.result().outlier_samples().empty());
  // Diagnostics: 40 samples -> up to 780 pairs; well spread axes.
  EXPECT_GT(response.diagnostics().usable_pairs(), 100u);
  EXPECT_GT(response.diagnostics().rotation_axis_spread(), 0.2);
  EXPECT_LT(response.diagnostics().rotation_axis_spread(), 0.578);
  EXPECT_GT(response.diagnostics().smallest_rotation_rad(), 2 * kDeg - 1e-9);
  if (refined) {
    EXPECT_GT(response.diagnostics().iterations(), 0u);
    // Half a chi-square with 6 n - 12 = 228 degrees of freedom.
    EXPECT_GT(response.diagnostics().final_cost(), 0.5 * 228 * 0.7);
    EXPECT_LT(response.diagnostics().final_cost(), 0.5 * 228 * 1.3);
    ASSERT_EQ(response.result().x_world_base_covariance_size(), 36);
    ASSERT_EQ(response.result().x_tool_eebody_covariance_size(), 36);
    // The reported sigma of A's translation is of the size of its error.
    const double sigma_t =
        std::sqrt(response.result().x_world_base_covariance(0) +
                  response.result().x_world_base_covariance(7) +
                  response.result().x_world_base_covariance(14));
    EXPECT_GT(sigma_t, eA_t / 4);
    EXPECT_LT(sigma_t, eA_t * 10 + 0.05 * kMm);
  } else {
    EXPECT_EQ(response.diagnostics().iterations(), 0u);
    EXPECT_EQ(response.result().x_world_base_covariance_size(), 0);
  }
  EXPECT_FALSE(response.has_record());  // store not set
  EXPECT_TRUE(server().AllRecords().empty());
}

INSTANTIATE_TEST_SUITE_P(AllMethods, HandEyeMethodTest,
                         ::testing::Values(v1::HAND_EYE_METHOD_UNSPECIFIED,
                                           v1::HAND_EYE_METHOD_PARK_MARTIN,
                                           v1::HAND_EYE_METHOD_TSAI_LENZ,
                                           v1::HAND_EYE_METHOD_SHAH,
                                           v1::HAND_EYE_METHOD_REFINED),
                         [](const auto& info) {
                           return v1::HandEyeMethod_Name(info.param);
                         });

TEST_F(StatelessTest, RefinedDropsABadSampleAndSaysWhich) {
  const Cell cell = MakeCell(21);
  v1::SolveHandEyeRequest request = server().HandEyeRequest(cell, 27, 5);
  // The tracker saw sample 9 5 mm off (a marker reflection).
  v1::Vector3& p =
      *request.mutable_samples(9)->mutable_x_world_eebody()->mutable_position();
  p.set_y(p.y() + 5 * kMm);
  v1::SolveHandEyeResponse response;
  const grpc::Status s = server().Solve(request, &response);
  ASSERT_TRUE(s.ok()) << s.error_message();
  EXPECT_THAT(response.result().outlier_samples(), ::testing::ElementsAre(9u));
  EXPECT_EQ(response.result().samples_used(), 26u);
  EXPECT_TRUE(response.residuals(9).outlier());
  EXPECT_NEAR(response.residuals(9).translation_m(), 5 * kMm, 1 * kMm);
  EXPECT_FALSE(response.residuals(8).outlier());
  const Eigen::Isometry3d A = FromPose(response.result().x_world_base());
  const Eigen::Isometry3d C = FromPose(response.result().x_tool_eebody());
  std::printf("[ measured ] one 5 mm outlier in 27: A %.3f mm, C %.3f mm\n",
              TranslationError(A, cell.X_world_base) / kMm,
              TranslationError(C, cell.X_tool_eebody) / kMm);
  EXPECT_LT(TranslationError(A, cell.X_world_base), 1.5 * kMm);
  EXPECT_LT(TranslationError(C, cell.X_tool_eebody), 0.5 * kMm);
  // Dropping it is the same as never having had it.
  v1::SolveHandEyeRequest clean = request;
  clean.mutable_samples()->DeleteSubrange(9, 1);
  v1::SolveHandEyeResponse without;
  ASSERT_TRUE(server().Solve(clean, &without).ok());
  EXPECT_TRUE(without.result().outlier_samples().empty());
  EXPECT_LT(TranslationError(A, FromPose(without.result().x_world_base())),
            1e-6);
  EXPECT_LT(RotationError(A, FromPose(without.result().x_world_base())), 1e-8);
  EXPECT_LT(TranslationError(C, FromPose(without.result().x_tool_eebody())),
            1e-6);
}

TEST_F(StatelessTest, PerSampleTrackerCovarianceIsUsed) {
  // Cameras looking along a tilted axis: each sample carries its full
  // covariance, with 1 mm depth noise that a world-diagonal model cannot
  // describe.
  Cell cell = MakeCell(33);
  cell.tracker_sigma_world = Eigen::Vector3d::Zero();
  std::mt19937 rng(4);
  std::normal_distribution<double> g(0, 1);
  const Eigen::Matrix3d R_world_camera = RandomRotation(rng);
  const Eigen::Vector3d sigma_camera(0.1 * kMm, 0.1 * kMm, 1.0 * kMm);
  const Eigen::Matrix3d cov = R_world_camera *
                              sigma_camera.cwiseAbs2().asDiagonal() *
                              R_world_camera.transpose();
  v1::SolveHandEyeRequest request = server().HandEyeRequest(cell, 40, 8);
  for (v1::HandEyeSample& s : *request.mutable_samples()) {
    v1::Vector3& p = *s.mutable_x_world_eebody()->mutable_position();
    const Eigen::Vector3d e =
        R_world_camera *
        sigma_camera.cwiseProduct(Eigen::Vector3d(g(rng), g(rng), g(rng)));
    p.set_x(p.x() + e.x());
    p.set_y(p.y() + e.y());
    p.set_z(p.z() + e.z());
    *s.mutable_tracker_position_covariance() = geometry::ToProto(cov);
  }
  request.clear_noise();  // defaults for the rest
  request.mutable_noise()->set_tracker_rotation_stddev_rad(
      cell.tracker_rotation_sigma);
  v1::SolveHandEyeResponse response;
  const grpc::Status s = server().Solve(request, &response);
  ASSERT_TRUE(s.ok()) << s.error_message();
  const double eA_t = TranslationError(
      FromPose(response.result().x_world_base()), cell.X_world_base);
  const double eC_t = TranslationError(
      FromPose(response.result().x_tool_eebody()), cell.X_tool_eebody);
  std::printf("[ measured ] per-sample covariance: A %.3f mm, C %.3f mm\n",
              eA_t / kMm, eC_t / kMm);
  // 1 mm depth noise: about 3x the errors of the 0.3 mm cell.
  EXPECT_LT(eA_t, 2 * kMm);
  EXPECT_LT(eC_t, 0.5 * kMm);
  // Whitened by the right covariance, the residuals are ~chi(6): their
  // squares average 6 minus the fitted share (12 of 240 dof).
  double sum2 = 0;
  for (const auto& r : response.residuals())
    sum2 += r.normalized() * r.normalized();
  EXPECT_NEAR(sum2 / 40, 6 * (1 - 12.0 / 240), 1.5);
}

TEST_F(CalibrationServiceTest, StoredResultSurvivesARestartWithItsInputs) {
  const Cell cell = MakeCell(3);
  v1::SolveHandEyeRequest request = server().HandEyeRequest(cell, 27, 1);
  request.set_store(true);
  request.set_activate(true);
  request.set_created_by("operator anna, job 17");
  request.set_note("after the camera bar was moved");
  v1::SolveHandEyeResponse response;
  const grpc::Status s = server().Solve(request, &response);
  ASSERT_TRUE(s.ok()) << s.error_message();
  const v1::CalibrationRecord& record = response.record();
  EXPECT_EQ(record.id(), "hand_eye-000001");
  EXPECT_EQ(record.version(), 1u);
  EXPECT_EQ(record.kind(), v1::CALIBRATION_KIND_HAND_EYE);
  EXPECT_TRUE(record.active());
  EXPECT_EQ(record.method(), "refined");
  EXPECT_EQ(record.created_by(), "operator anna, job 17");
  EXPECT_EQ(record.note(), "after the camera bar was moved");
  EXPECT_GT(record.created_at().seconds(), 1600000000);
  EXPECT_EQ(record.hand_eye().SerializeAsString(),
            response.result().SerializeAsString());

  const std::string metrics = server().Metrics();
  EXPECT_THAT(metrics,
              HasSubstr("visforce_calibration_solves_total{code=\"OK\","
                        "kind=\"hand_eye\",method=\"refined\"} 1"));
  EXPECT_THAT(metrics,
              HasSubstr("visforce_calibration_records{kind=\"hand_eye\"} 1"));

  server().Restart();

  v1::GetCalibrationRequest get;
  get.set_kind(v1::CALIBRATION_KIND_HAND_EYE);
  get.set_include_inputs(true);
  v1::GetCalibrationResponse got;
  const grpc::Status gs = server().Get(get, &got);
  ASSERT_TRUE(gs.ok()) << gs.error_message();
  EXPECT_EQ(got.record().id(), "hand_eye-000001");
  EXPECT_TRUE(got.record().active());
  EXPECT_EQ(got.record().created_at().seconds(), record.created_at().seconds());
  EXPECT_EQ(got.record().hand_eye().SerializeAsString(),
            response.result().SerializeAsString());
  ASSERT_TRUE(got.inputs().has_hand_eye());
  EXPECT_EQ(got.inputs().hand_eye().SerializeAsString(),
            request.SerializeAsString());
  // The gauge starts from what is stored.
  EXPECT_THAT(server().Metrics(),
              HasSubstr("visforce_calibration_records{kind=\"hand_eye\"} 1"));

  // Without include_inputs, no inputs.
  get.set_include_inputs(false);
  got.Clear();
  ASSERT_TRUE(server().Get(get, &got).ok());
  EXPECT_FALSE(got.has_inputs());
}

// ---- Activate / List / Get ----

TEST_F(CalibrationServiceTest, ActivateListAndGetWithPaging) {
  const Cell cell = MakeCell(5);
  v1::SolveHandEyeRequest request = server().HandEyeRequest(cell, 27, 2);
  request.set_method(v1::HAND_EYE_METHOD_PARK_MARTIN);
  request.set_store(true);
  for (int i = 0; i < 5; ++i) {
    request.set_note(absl::StrCat("run ", i + 1));
    request.set_activate(i == 1);
    v1::SolveHandEyeResponse response;
    ASSERT_TRUE(server().Solve(request, &response).ok());
    EXPECT_EQ(response.record().id(), absl::StrCat("hand_eye-00000", i + 1));
  }
  v1::SolvePivotRequest pivot;
  pivot.set_probe_body("probe");
  for (const v1::Pose& p : MakePivotSamples(Pivot(), 20, 30 * kDeg, 0, 1)) {
    *pivot.add_samples() = p;
  }
  pivot.set_store(true);
  v1::SolvePivotResponse pivot_response;
  ASSERT_TRUE(server().SolvePivot(pivot, &pivot_response).ok());
  EXPECT_EQ(pivot_response.record().id(), "probe_tip-000001");
  EXPECT_EQ(pivot_response.record().method(), "least_squares");
  EXPECT_EQ(pivot_response.record().probe_tip().SerializeAsString(),
            pivot_response.result().SerializeAsString());

  // Hand-eye records, two a page, newest first.
  std::vector<std::string> ids;
  std::vector<bool> active;
  v1::ListCalibrationsRequest list;
  list.set_kind(v1::CALIBRATION_KIND_HAND_EYE);
  list.set_page_size(2);
  int pages = 0;
  for (;;) {
    v1::ListCalibrationsResponse page;
    const grpc::Status s = server().List(list, &page);
    ASSERT_TRUE(s.ok()) << s.error_message();
    ++pages;
    for (const auto& r : page.records()) {
      ids.push_back(r.id());
      active.push_back(r.active());
    }
    if (page.next_page_token().empty() || pages > 5) break;
    list.set_page_token(page.next_page_token());
  }
  EXPECT_EQ(pages, 3);
  EXPECT_EQ(ids, (std::vector<std::string>{"hand_eye-000005", "hand_eye-000004",
                                           "hand_eye-000003", "hand_eye-000002",
                                           "hand_eye-000001"}));
  EXPECT_EQ(active, (std::vector<bool>{false, false, false, true, false}));
  EXPECT_EQ(server().AllRecords().size(), 6u);
  EXPECT_EQ(server().AllRecords().front().id(), "probe_tip-000001");

  // Switch the active hand-eye record; the probe's stays untouched.
  v1::CalibrationRecord activated;
  ASSERT_TRUE(server().Activate("hand_eye-000004", &activated).ok());
  EXPECT_EQ(activated.id(), "hand_eye-000004");
  EXPECT_TRUE(activated.active());
  EXPECT_EQ(activated.note(), "run 4");
  v1::GetCalibrationRequest get;
  get.set_kind(v1::CALIBRATION_KIND_HAND_EYE);
  v1::GetCalibrationResponse got;
  ASSERT_TRUE(server().Get(get, &got).ok());
  EXPECT_EQ(got.record().id(), "hand_eye-000004");
  get.Clear();
  get.set_id("hand_eye-000002");
  ASSERT_TRUE(server().Get(get, &got).ok());
  EXPECT_FALSE(got.record().active());
  EXPECT_EQ(got.record().note(), "run 2");
  get.Clear();
  get.set_id("probe_tip-000001");
  get.set_include_inputs(true);
  ASSERT_TRUE(server().Get(get, &got).ok());
  EXPECT_FALSE(got.record().active());  // stored without activate
  EXPECT_EQ(got.inputs().probe_tip().samples_size(), 20);
  EXPECT_EQ(got.record().probe_tip().probe_body(), "probe");
}

// ---- VerifyHandEye ----

TEST_F(CalibrationServiceTest,
       VerifyPassesOnFreshDataAndFailsWhenTheCellMoved) {
  const Cell cell = MakeCell(9);
  const std::vector<Eigen::Isometry3d> poses = server().CalibrationPoses(12);
  v1::VerifyHandEyeRequest verify;
  for (const auto& s : MakeSamples(cell, poses, 99)) *verify.add_samples() = s;
  v1::VerifyHandEyeResponse ok;

  // Nothing stored: no active record to verify.
  ExpectError(server().Verify(verify, &ok),
              grpc::StatusCode::FAILED_PRECONDITION,
              "calibration_id: empty and no hand_eye calibration is active");
  // Stored but not activated: still none active; by id it can be verified.
  v1::SolveHandEyeRequest request = server().HandEyeRequest(cell, 27, 3);
  request.set_store(true);
  v1::SolveHandEyeResponse solved;
  ASSERT_TRUE(server().Solve(request, &solved).ok());
  ASSERT_EQ(solved.record().id(), "hand_eye-000001");
  ExpectError(server().Verify(verify, &ok),
              grpc::StatusCode::FAILED_PRECONDITION,
              "no hand_eye calibration is active");
  verify.set_calibration_id("hand_eye-000001");
  ASSERT_TRUE(server().Verify(verify, &ok).ok());
  EXPECT_TRUE(ok.passed());
  verify.clear_calibration_id();
  v1::CalibrationRecord activated;
  ASSERT_TRUE(server().Activate("hand_eye-000001", &activated).ok());

  // Fresh samples of the same cell (other noise) against the active record:
  // pass the 1 mm / 0.2 deg defaults.
  ok.Clear();
  grpc::Status s = server().Verify(verify, &ok);
  ASSERT_TRUE(s.ok()) << s.error_message();
  EXPECT_EQ(ok.calibration_id(), "hand_eye-000001");
  EXPECT_TRUE(ok.passed());
  ASSERT_EQ(ok.residuals_size(), 12);
  std::printf("[ measured ] verify, same cell: rms %.3f mm %.4f deg\n",
              ok.translation_rms_m() / kMm, ok.rotation_rms_rad() / kDeg);
  EXPECT_LT(ok.translation_rms_m(), 0.7 * kMm);
  EXPECT_GT(ok.translation_rms_m(), 0.1 * kMm);
  EXPECT_LT(ok.rotation_rms_rad(), 0.1 * kDeg);
  for (const auto& r : ok.residuals()) {
    EXPECT_FALSE(r.outlier());
    EXPECT_LT(r.normalized(), 6);  // within the noise model
  }

  // The robot base was bumped 3 mm along world y: fails, by about 3 mm.
  Cell moved = cell;
  moved.X_world_base.translation().y() += 3 * kMm;
  verify.clear_samples();
  for (const auto& x : MakeSamples(moved, poses, 98)) *verify.add_samples() = x;
  v1::VerifyHandEyeResponse bumped;
  s = server().Verify(verify, &bumped);
  ASSERT_TRUE(s.ok()) << s.error_message();
  EXPECT_FALSE(bumped.passed());
  std::printf("[ measured ] verify, base moved 3 mm: rms %.3f mm\n",
              bumped.translation_rms_m() / kMm);
  EXPECT_NEAR(bumped.translation_rms_m(), 3 * kMm, 0.5 * kMm);
  for (const auto& r : bumped.residuals()) {
    EXPECT_TRUE(r.outlier());
    EXPECT_GT(r.normalized(), 6);
  }
  // With a 5 mm limit the same data pass.
  verify.set_max_translation_error_m(5 * kMm);
  ASSERT_TRUE(server().Verify(verify, &bumped).ok());
  EXPECT_TRUE(bumped.passed());

  // Turned 0.5 deg about world z (about the base origin): the rotation
  // limit trips, naming the record explicitly.
  Cell turned = cell;
  turned.X_world_base.linear() =
      Rot(Eigen::Vector3d(0, 0, 0.5 * kDeg)) * cell.X_world_base.linear();
  v1::VerifyHandEyeRequest explicit_id;
  explicit_id.set_calibration_id("hand_eye-000001");
  explicit_id.set_max_translation_error_m(1.0);  // only rotation counts
  for (const auto& x : MakeSamples(turned, poses, 97)) {
    *explicit_id.add_samples() = x;
  }
  v1::VerifyHandEyeResponse rotated;
  ASSERT_TRUE(server().Verify(explicit_id, &rotated).ok());
  EXPECT_FALSE(rotated.passed());
  EXPECT_NEAR(rotated.rotation_rms_rad(), 0.5 * kDeg, 0.05 * kDeg);
}

// ---- SolvePivot ----

class PivotMethodTest : public StatelessTest,
                        public ::testing::WithParamInterface<v1::PivotMethod> {
};

TEST_P(PivotMethodTest, RecoversTipAndPivot) {
  const Pivot truth;
  v1::SolvePivotRequest request;
  request.set_probe_body("probe");
  request.set_method(GetParam());
  for (const v1::Pose& p :
       MakePivotSamples(truth, 40, 30 * kDeg, 0.1 * kMm, 17)) {
    *request.add_samples() = p;
  }
  v1::SolvePivotResponse response;
  const grpc::Status s = server().SolvePivot(request, &response);
  ASSERT_TRUE(s.ok()) << s.error_message();
  const auto tip = geometry::FromProto(response.result().p_probebody_tip(), "");
  const auto pivot = geometry::FromProto(response.result().p_world_pivot(), "");
  ASSERT_TRUE(tip.ok() && pivot.ok());
  const double e_tip = (*tip - truth.p_probebody_tip).norm();
  const double e_pivot = (*pivot - truth.p_world_pivot).norm();
  std::printf(
      "[ measured ] pivot %s: tip %.3f mm, pivot %.3f mm, rms %.3f mm, "
      "cond %.2f\n",
      v1::PivotMethod_Name(GetParam()).c_str(), e_tip / kMm, e_pivot / kMm,
      response.result().rms_3d_m() / kMm, response.condition_number());
  EXPECT_LT(e_tip, 0.2 * kMm);
  EXPECT_LT(e_pivot, 0.2 * kMm);
  // 0.1 mm per axis: |e| rms ~ sqrt(3) 0.1 mm less the fitted share.
  EXPECT_GT(response.result().rms_3d_m(), 0.1 * kMm);
  EXPECT_LT(response.result().rms_3d_m(), 0.25 * kMm);
  EXPECT_EQ(response.sample_error_m_size(), 40);
  EXPECT_EQ(response.result().samples_used(), 40u);
  EXPECT_TRUE(response.result().trimmed_samples().empty());
  EXPECT_GT(response.result().rotation_range_rad(), 30 * kDeg);
  EXPECT_GT(response.condition_number(), 1);
  EXPECT_LT(response.condition_number(), 20);
  EXPECT_EQ(response.result().probe_body(), "probe");
  EXPECT_FALSE(response.has_record());
}

INSTANTIATE_TEST_SUITE_P(AllMethods, PivotMethodTest,
                         ::testing::Values(v1::PIVOT_METHOD_UNSPECIFIED,
                                           v1::PIVOT_METHOD_DIFFERENCE,
                                           v1::PIVOT_METHOD_LEAST_SQUARES),
                         [](const auto& info) {
                           return v1::PivotMethod_Name(info.param);
                         });

TEST_F(StatelessTest, PivotTrimsASlippedSample) {
  v1::SolvePivotRequest request;
  request.set_probe_body("probe");
  for (const v1::Pose& p :
       MakePivotSamples(Pivot(), 30, 30 * kDeg, 0.1 * kMm, 23)) {
    *request.add_samples() = p;
  }
  request.mutable_samples(12)->mutable_position()->set_z(
      request.samples(12).position().z() + 4 * kMm);  // the tip slipped
  request.set_trim_factor(5);
  v1::SolvePivotResponse trimmed;
  ASSERT_TRUE(server().SolvePivot(request, &trimmed).ok());
  EXPECT_THAT(trimmed.result().trimmed_samples(), ::testing::ElementsAre(12u));
  EXPECT_EQ(trimmed.result().samples_used(), 29u);
  EXPECT_GT(trimmed.sample_error_m(12), 3 * kMm);
  const auto tip = geometry::FromProto(trimmed.result().p_probebody_tip(), "");
  EXPECT_LT((*tip - Pivot().p_probebody_tip).norm(), 0.2 * kMm);

  // trim_factor 0: no trimming, the slip pulls the fit.
  request.set_trim_factor(0);
  v1::SolvePivotResponse untrimmed;
  ASSERT_TRUE(server().SolvePivot(request, &untrimmed).ok());
  EXPECT_TRUE(untrimmed.result().trimmed_samples().empty());
  EXPECT_EQ(untrimmed.result().samples_used(), 30u);
  EXPECT_GT(untrimmed.result().rms_3d_m(), 2 * trimmed.result().rms_3d_m());
}

// ---- Bad requests: documented codes, messages naming the field, and the
// store left as it was. ----

TEST_F(CalibrationServiceTest, BadRequestsNameTheFieldAndLoseNothing) {
  // What is stored before: one active hand-eye and one probe record.
  const Cell cell = MakeCell(13);
  v1::SolveHandEyeRequest good = server().HandEyeRequest(cell, 27, 4);
  good.set_store(true);
  good.set_activate(true);
  v1::SolveHandEyeResponse he;
  ASSERT_TRUE(server().Solve(good, &he).ok());
  v1::SolvePivotRequest good_pivot;
  good_pivot.set_probe_body("probe");
  for (const v1::Pose& p : MakePivotSamples(Pivot(), 20, 30 * kDeg, 0, 2)) {
    *good_pivot.add_samples() = p;
  }
  good_pivot.set_store(true);
  v1::SolvePivotResponse pv;
  ASSERT_TRUE(server().SolvePivot(good_pivot, &pv).ok());
  std::vector<std::string> before;
  for (const auto& r : server().AllRecords())
    before.push_back(r.SerializeAsString());
  ASSERT_EQ(before.size(), 2u);

  v1::SolveHandEyeResponse r;
  {  // An unset orientation, with store and activate set.
    v1::SolveHandEyeRequest bad = good;
    bad.mutable_samples(3)->mutable_x_base_tool()->clear_orientation();
    ExpectError(server().Solve(bad, &r), grpc::StatusCode::INVALID_ARGUMENT,
                "samples[3].X_base_tool.orientation: not set");
  }
  {
    v1::SolveHandEyeRequest bad = good;
    bad.mutable_samples(1)->mutable_x_world_eebody()->set_parent_frame("base");
    ExpectError(server().Solve(bad, &r), grpc::StatusCode::INVALID_ARGUMENT,
                "samples[1].X_world_eebody.parent_frame is \"base\", expected "
                "\"world\"");
  }
  {
    v1::SolveHandEyeRequest bad = good;
    for (double v : {1e-8, 0.0, 0.0, 1e-8}) {
      bad.mutable_samples(2)
          ->mutable_tracker_position_covariance()
          ->add_row_major(v);
    }
    ExpectError(server().Solve(bad, &r), grpc::StatusCode::INVALID_ARGUMENT,
                "samples[2].tracker_position_covariance.row_major: 4 values");
  }
  {
    v1::SolveHandEyeRequest bad = good;
    bad.mutable_samples(0)->mutable_x_world_eebody()->mutable_position()->set_x(
        std::nan(""));
    ExpectError(server().Solve(bad, &r), grpc::StatusCode::INVALID_ARGUMENT,
                "samples[0].X_world_eebody.position");
  }
  {
    v1::SolveHandEyeRequest bad = good;
    bad.mutable_samples()->DeleteSubrange(2, bad.samples_size() - 2);
    ExpectError(server().Solve(bad, &r), grpc::StatusCode::INVALID_ARGUMENT,
                "at least 3 samples");
  }
  {  // Pure translations: no rotation to solve from.
    v1::SolveHandEyeRequest bad = good;
    for (auto& s : *bad.mutable_samples()) {
      *s.mutable_x_base_tool()->mutable_orientation() =
          good.samples(0).x_base_tool().orientation();
      *s.mutable_x_world_eebody()->mutable_orientation() =
          good.samples(0).x_world_eebody().orientation();
    }
    const grpc::Status s = server().Solve(bad, &r);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::FAILED_PRECONDITION)
        << s.error_message();
    EXPECT_FALSE(s.error_message().empty());
  }
  {
    v1::SolveHandEyeRequest bad = good;
    bad.set_method(static_cast<v1::HandEyeMethod>(17));
    ExpectError(server().Solve(bad, &r), grpc::StatusCode::INVALID_ARGUMENT,
                "method: 17 is not a HandEyeMethod");
  }
  {
    v1::SolveHandEyeRequest bad = good;
    bad.mutable_noise()->set_tracker_rotation_stddev_rad(-1e-3);
    ExpectError(server().Solve(bad, &r), grpc::StatusCode::INVALID_ARGUMENT,
                "noise.tracker_rotation_stddev_rad");
  }
  {
    v1::SolveHandEyeRequest bad = good;
    bad.mutable_noise()->mutable_tracker_position_stddev_m()->set_y(0);
    ExpectError(server().Solve(bad, &r), grpc::StatusCode::INVALID_ARGUMENT,
                "noise.tracker_position_stddev_m");
  }
  {
    v1::SolveHandEyeRequest bad = good;
    bad.set_store(false);
    ExpectError(server().Solve(bad, &r), grpc::StatusCode::INVALID_ARGUMENT,
                "activate: set without store");
  }

  v1::SolvePivotResponse p;
  {
    v1::SolvePivotRequest bad = good_pivot;
    bad.clear_probe_body();
    ExpectError(server().SolvePivot(bad, &p),
                grpc::StatusCode::INVALID_ARGUMENT, "probe_body: empty");
  }
  {
    v1::SolvePivotRequest bad = good_pivot;
    bad.set_trim_factor(0.5);
    ExpectError(server().SolvePivot(bad, &p),
                grpc::StatusCode::INVALID_ARGUMENT, "trim_factor = 0.5");
  }
  {
    v1::SolvePivotRequest bad = good_pivot;
    bad.set_min_rotation_range_rad(-0.1);
    ExpectError(server().SolvePivot(bad, &p),
                grpc::StatusCode::INVALID_ARGUMENT, "min_rotation_range_rad");
  }
  {
    v1::SolvePivotRequest bad = good_pivot;
    bad.set_method(static_cast<v1::PivotMethod>(9));
    ExpectError(server().SolvePivot(bad, &p),
                grpc::StatusCode::INVALID_ARGUMENT,
                "method: 9 is not a PivotMethod");
  }
  {
    v1::SolvePivotRequest bad = good_pivot;
    bad.mutable_samples(2)->clear_orientation();
    ExpectError(server().SolvePivot(bad, &p),
                grpc::StatusCode::INVALID_ARGUMENT,
                "samples[2].orientation: not set");
  }
  {
    v1::SolvePivotRequest bad = good_pivot;
    bad.mutable_samples(1)->set_parent_frame("base");
    ExpectError(server().SolvePivot(bad, &p),
                grpc::StatusCode::INVALID_ARGUMENT, "samples[1].parent_frame");
  }
  {  // Turned at most 12 deg: below the 15 deg default range.
    v1::SolvePivotRequest bad = good_pivot;
    bad.clear_samples();
    for (const v1::Pose& x : MakePivotSamples(Pivot(), 20, 3 * kDeg, 0, 3)) {
      *bad.add_samples() = x;
    }
    ExpectError(server().SolvePivot(bad, &p),
                grpc::StatusCode::FAILED_PRECONDITION, "rotation range");
    // ... which a smaller min_rotation_range_rad allows.
    bad.set_min_rotation_range_rad(2 * kDeg);
    bad.set_store(false);
    EXPECT_TRUE(server().SolvePivot(bad, &p).ok());
  }

  v1::VerifyHandEyeResponse v;
  v1::VerifyHandEyeRequest verify;
  for (const auto& s : good.samples()) *verify.add_samples() = s;
  {
    v1::VerifyHandEyeRequest bad = verify;
    bad.set_calibration_id("hand_eye-000099");
    ExpectError(server().Verify(bad, &v), grpc::StatusCode::NOT_FOUND,
                "calibration_id: no calibration record \"hand_eye-000099\"");
  }
  {
    v1::VerifyHandEyeRequest bad = verify;
    bad.set_calibration_id("probe_tip-000001");
    ExpectError(server().Verify(bad, &v), grpc::StatusCode::FAILED_PRECONDITION,
                "calibration_id: \"probe_tip-000001\" is a "
                "CALIBRATION_KIND_PROBE_TIP record");
  }
  {
    v1::VerifyHandEyeRequest bad = verify;
    bad.clear_samples();
    ExpectError(server().Verify(bad, &v), grpc::StatusCode::INVALID_ARGUMENT,
                "samples: empty");
  }
  {
    v1::VerifyHandEyeRequest bad = verify;
    bad.set_max_translation_error_m(-1);
    ExpectError(server().Verify(bad, &v), grpc::StatusCode::INVALID_ARGUMENT,
                "max_translation_error_m");
  }
  {
    v1::VerifyHandEyeRequest bad = verify;
    bad.mutable_samples(4)->mutable_x_world_eebody()->clear_orientation();
    ExpectError(server().Verify(bad, &v), grpc::StatusCode::INVALID_ARGUMENT,
                "samples[4].X_world_eebody.orientation: not set");
  }

  v1::GenerateHandEyePosesResponse g;
  v1::GenerateHandEyePosesRequest gen;
  *gen.mutable_x_base_tool_nominal() =
      geometry::ToProto(NominalToolPose(), "base", "tool");
  gen.set_count(10);
  {
    v1::GenerateHandEyePosesRequest bad = gen;
    bad.set_count(2);
    ExpectError(server().Generate(bad, &g), grpc::StatusCode::INVALID_ARGUMENT,
                "count = 2");
    bad.set_count(54);
    ExpectError(server().Generate(bad, &g), grpc::StatusCode::INVALID_ARGUMENT,
                "count = 54");
  }
  {
    v1::GenerateHandEyePosesRequest bad = gen;
    bad.mutable_x_base_tool_nominal()->clear_orientation();
    ExpectError(server().Generate(bad, &g), grpc::StatusCode::INVALID_ARGUMENT,
                "X_base_tool_nominal.orientation: not set");
  }
  {
    v1::GenerateHandEyePosesRequest bad = gen;
    bad.set_max_rotation_rad(4);
    ExpectError(server().Generate(bad, &g), grpc::StatusCode::INVALID_ARGUMENT,
                "max_rotation_rad");
  }
  {
    v1::GenerateHandEyePosesRequest bad = gen;
    *bad.mutable_marker_normal_tool() =
        geometry::ToProto(Eigen::Vector3d(0, 0, 1));
    ExpectError(server().Generate(bad, &g), grpc::StatusCode::INVALID_ARGUMENT,
                "camera_direction_base: not set");
  }
  {  // 5 m away: out of reach.
    v1::GenerateHandEyePosesRequest bad = gen;
    bad.mutable_x_base_tool_nominal()->mutable_position()->set_x(5.0);
    ExpectError(server().Generate(bad, &g),
                grpc::StatusCode::FAILED_PRECONDITION, "unreachable");
  }

  v1::GetCalibrationResponse got;
  {
    v1::GetCalibrationRequest bad;
    ExpectError(server().Get(bad, &got), grpc::StatusCode::INVALID_ARGUMENT,
                "id: empty and kind: unspecified");
  }
  {
    v1::GetCalibrationRequest bad;
    bad.set_id("hand_eye-000042");
    ExpectError(server().Get(bad, &got), grpc::StatusCode::NOT_FOUND,
                "id: no calibration record \"hand_eye-000042\"");
  }
  {
    v1::GetCalibrationRequest bad;
    bad.set_kind(v1::CALIBRATION_KIND_PAYLOAD);
    ExpectError(server().Get(bad, &got), grpc::StatusCode::NOT_FOUND,
                "kind: no payload calibration is active");
  }
  {
    v1::GetCalibrationRequest bad;
    bad.set_kind(static_cast<v1::CalibrationKind>(42));
    ExpectError(server().Get(bad, &got), grpc::StatusCode::INVALID_ARGUMENT,
                "kind: 42 is not a CalibrationKind");
  }
  {
    v1::GetCalibrationRequest bad;
    bad.set_id("probe_tip-000001");
    bad.set_kind(v1::CALIBRATION_KIND_HAND_EYE);
    ExpectError(server().Get(bad, &got), grpc::StatusCode::INVALID_ARGUMENT,
                "kind: CALIBRATION_KIND_HAND_EYE, but record");
  }

  v1::ListCalibrationsResponse l;
  {
    v1::ListCalibrationsRequest bad;
    bad.set_page_token("not-a-token");
    ExpectError(server().List(bad, &l), grpc::StatusCode::INVALID_ARGUMENT,
                "page_token");
  }
  {
    v1::ListCalibrationsRequest bad;
    bad.set_kind(static_cast<v1::CalibrationKind>(42));
    ExpectError(server().List(bad, &l), grpc::StatusCode::INVALID_ARGUMENT,
                "kind: 42");
  }
  {
    v1::ListCalibrationsRequest first;
    first.set_page_size(1);
    first.set_kind(v1::CALIBRATION_KIND_HAND_EYE);
    ASSERT_TRUE(server().List(first, &l).ok());
    v1::ListCalibrationsRequest bad;
    bad.set_page_token(l.next_page_token().empty() ? std::string("x")
                                                   : l.next_page_token());
    ExpectError(server().List(bad, &l), grpc::StatusCode::INVALID_ARGUMENT,
                "page_token");
  }

  v1::CalibrationRecord a;
  ExpectError(server().Activate("", &a), grpc::StatusCode::INVALID_ARGUMENT,
              "id: empty");
  ExpectError(server().Activate("hand_eye-000077", &a),
              grpc::StatusCode::NOT_FOUND,
              "id: no calibration record \"hand_eye-000077\"");

  // Nothing lost, nothing added, the active one unchanged.
  std::vector<std::string> after;
  for (const auto& rec : server().AllRecords())
    after.push_back(rec.SerializeAsString());
  EXPECT_EQ(after, before);
  // Failed solves are counted with their code.
  EXPECT_THAT(server().Metrics(),
              HasSubstr("visforce_calibration_solves_total{code=\"INVALID_"
                        "ARGUMENT\",kind=\"hand_eye\",method=\"invalid\"} 1"));
}

// ---- Bounded work, nothing meaningless stored (issue 13) ----

// `n` samples of random tilts (+-20 deg) and shifts (+-0.1 m) of the nominal
// tool pose.
v1::SolveHandEyeRequest ManySamples(const Cell& cell, int n, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-1, 1);
  std::vector<Eigen::Isometry3d> poses;
  for (int i = 0; i < n; ++i) {
    poses.push_back(
        NominalToolPose() *
        MakePose(Rot(20 * kDeg * Eigen::Vector3d(u(rng), u(rng), u(rng))),
                 0.1 * Eigen::Vector3d(u(rng), u(rng), u(rng))));
  }
  v1::SolveHandEyeRequest request;
  for (const v1::HandEyeSample& s : MakeSamples(cell, poses, seed + 1)) {
    *request.add_samples() = s;
  }
  *request.mutable_noise() = CellNoise(cell);
  return request;
}

TEST_F(CalibrationServiceTest, BigHandEyeRequestsAreBoundedAndHonourDeadlines) {
  const Cell cell = MakeCell(21);
  v1::SolveHandEyeResponse r;
  v1::SolveHandEyeRequest too_many = ManySamples(cell, 10001, 5);
  too_many.set_store(true);
  ExpectError(server().Solve(too_many, &r), grpc::StatusCode::INVALID_ARGUMENT,
              "samples: 10001 given, at most 10000");

  // The largest accepted request with a deadline it cannot meet: the
  // server stops on its own (its solve is counted DEADLINE_EXCEEDED, not OK)
  // and stores nothing.
  v1::SolveHandEyeRequest big = ManySamples(cell, 10000, 6);
  big.set_store(true);
  big.set_activate(true);
  EXPECT_EQ(server().Solve(big, &r, absl::Milliseconds(300)).error_code(),
            grpc::StatusCode::DEADLINE_EXCEEDED);
  const std::string counted =
      "visforce_calibration_solves_total{code=\"DEADLINE_EXCEEDED\","
      "kind=\"hand_eye\",method=\"refined\"} 1";
  std::string metrics;
  for (int i = 0; i < 600; ++i) {  // the condition, within 60 s
    metrics = server().Metrics();
    if (absl::StrContains(metrics, counted)) break;
    absl::SleepFor(absl::Milliseconds(100));
  }
  EXPECT_THAT(metrics, HasSubstr(counted));
  EXPECT_THAT(metrics, Not(HasSubstr("code=\"OK\",kind=\"hand_eye\"")));
  EXPECT_TRUE(server().AllRecords().empty());

  // Positions beyond a cell name the sample.
  v1::SolveHandEyeRequest far = ManySamples(cell, 20, 7);
  far.mutable_samples(13)->mutable_x_world_eebody()->mutable_position()->set_z(
      1e308);
  ExpectError(server().Solve(far, &r), grpc::StatusCode::INVALID_ARGUMENT,
              "samples[13].X_world_eebody: translation");
}

TEST_F(CalibrationServiceTest, FarPivotSampleIsRefusedAndNothingStored) {
  // Issue 13: one sample at z = 1e308 with store + activate answered OK with
  // rms_3d_m Infinity and became the active probe record.
  v1::SolvePivotRequest request;
  request.set_probe_body("probe");
  for (const v1::Pose& p : MakePivotSamples(Pivot(), 20, 30 * kDeg, 0, 2)) {
    *request.add_samples() = p;
  }
  request.set_store(true);
  request.set_activate(true);
  v1::SolvePivotResponse ok;
  ASSERT_TRUE(server().SolvePivot(request, &ok).ok());
  EXPECT_GT(ok.residual_sigma_m(), 0);
  EXPECT_EQ(ok.tip_covariance().row_major_size(), 9);
  const std::vector<v1::CalibrationRecord> before = server().AllRecords();
  ASSERT_EQ(before.size(), 1u);

  request.mutable_samples(11)->mutable_position()->set_z(1e308);
  v1::SolvePivotResponse r;
  ExpectError(server().SolvePivot(request, &r),
              grpc::StatusCode::INVALID_ARGUMENT, "samples[11]");
  EXPECT_EQ(server().AllRecords().size(), 1u);
  v1::GetCalibrationRequest active;
  active.set_kind(v1::CALIBRATION_KIND_PROBE_TIP);
  v1::GetCalibrationResponse got;
  ASSERT_TRUE(server().Get(active, &got).ok());
  EXPECT_EQ(got.record().id(), before[0].id());
}

TEST_F(CalibrationServiceTest, DefaultNoiseModelIsRescaledAndReported) {
  // The cell's tracker given 10x too small: solved, the scale reported.
  const Cell cell = MakeCell(22);
  v1::SolveHandEyeRequest request = ManySamples(cell, 30, 8);
  v1::HandEyeNoise& noise = *request.mutable_noise();
  const v1::HandEyeNoise truth = noise;
  noise.mutable_tracker_position_stddev_m()->set_x(
      truth.tracker_position_stddev_m().x() / 10);
  noise.mutable_tracker_position_stddev_m()->set_y(
      truth.tracker_position_stddev_m().y() / 10);
  noise.mutable_tracker_position_stddev_m()->set_z(
      truth.tracker_position_stddev_m().z() / 10);
  noise.set_tracker_rotation_stddev_rad(truth.tracker_rotation_stddev_rad() /
                                        10);
  noise.set_robot_position_stddev_m(truth.robot_position_stddev_m() / 10);
  noise.set_robot_rotation_stddev_rad(truth.robot_rotation_stddev_rad() / 10);
  v1::SolveHandEyeResponse small;
  const grpc::Status s = server().Solve(request, &small);
  ASSERT_TRUE(s.ok()) << s.error_message();
  EXPECT_NEAR(small.diagnostics().noise_scale(), 10, 2.5);
  EXPECT_EQ(small.diagnostics().noise_model_fit(),
            v1::NOISE_MODEL_FIT_TOO_OPTIMISTIC);
  EXPECT_EQ(small.diagnostics().degrees_of_freedom(), 6u * 30 - 12);
  EXPECT_EQ(small.result().samples_used(), 30u);
  // The same estimate and covariance as with the true model (the scale is
  // the only difference).
  *request.mutable_noise() = truth;
  v1::SolveHandEyeResponse right;
  ASSERT_TRUE(server().Solve(request, &right).ok());
  EXPECT_NEAR(right.diagnostics().noise_scale(), 1, 0.25);
  EXPECT_EQ(right.diagnostics().noise_model_fit(),
            v1::NOISE_MODEL_FIT_CONSISTENT);
  ASSERT_EQ(small.result().x_tool_eebody_covariance_size(), 36);
  ASSERT_EQ(right.result().x_tool_eebody_covariance_size(), 36);
  for (int k : {0, 7, 14, 21, 28, 35}) {
    EXPECT_NEAR(small.result().x_tool_eebody_covariance(k),
                right.result().x_tool_eebody_covariance(k),
                0.05 * right.result().x_tool_eebody_covariance(k));
  }
}

// ---- Start-up ----

TEST(CalibrationStartupTest, UnusableDatabaseFailsCreateNamingThePath) {
  const std::string garbage =
      absl::StrCat(::testing::TempDir(), "/calsvc_garbage_", getpid(), ".db");
  {
    std::ofstream out(garbage, std::ios::binary);
    for (int i = 0; i < 64; ++i) out << "definitely not SQLite. ";
  }
  service_kit::ServiceHost host("calibration");
  CalibrationOptions options = DefaultOptions();
  options.set_database_path(garbage);
  auto instance = Create(options, ParsedOptions{}, host);
  ASSERT_FALSE(instance.ok());
  EXPECT_EQ(instance.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(std::string(instance.status().message()), HasSubstr(garbage));
  std::remove(garbage.c_str());

  options.set_database_path(
      absl::StrCat(::testing::TempDir(), "/missing_dir_", getpid(), "/c.db"));
  instance = Create(options, ParsedOptions{}, host);
  ASSERT_FALSE(instance.ok());
  EXPECT_EQ(instance.status().code(), absl::StatusCode::kUnavailable);
  EXPECT_THAT(std::string(instance.status().message()),
              HasSubstr(options.database_path()));

  options.set_database_path("");
  EXPECT_THAT(std::string(ValidateOptions(options).status().message()),
              HasSubstr("database_path: empty"));
  options.set_database_path("x.db");
  options.mutable_x_flange_tool()->set_parent_frame("base");
  EXPECT_THAT(std::string(ValidateOptions(options).status().message()),
              HasSubstr("X_flange_tool.parent_frame"));

  // A good tool comes back parsed, for Create.
  Eigen::Isometry3d X_flange_tool = Eigen::Isometry3d::Identity();
  X_flange_tool.translation() = Eigen::Vector3d(0.02, 0, 0.31);
  *options.mutable_x_flange_tool() =
      geometry::ToProto(X_flange_tool, "flange", "tool");
  absl::StatusOr<ParsedOptions> parsed = ValidateOptions(options);
  ASSERT_TRUE(parsed.ok()) << parsed.status();
  EXPECT_TRUE(parsed->X_flange_tool.isApprox(X_flange_tool, 1e-12));
}

// ---- The tool from motion, its one owner ----

// A motion that reports a gripper tool (0.32 m along flange x, Ry 90 deg,
// the shipped cell's $TOOL).
class ToolMotion : public v1::MotionService::Service {
 public:
  static Eigen::Isometry3d Gripper() {
    return MakePose(Rot(Eigen::Vector3d(0, kPi / 2, 0)),
                    Eigen::Vector3d(0.32, 0, 0));
  }
  grpc::Status GetState(grpc::ServerContext*, const v1::GetStateRequest*,
                        v1::RobotState* state) override {
    *state->mutable_x_flange_tool() =
        geometry::ToProto(Gripper(), "flange", "tool");
    return grpc::Status::OK;
  }
};

// With motion_address, GenerateHandEyePoses solves its joints for motion's
// tool: FK(joints) with that tool is each pose. Calibration's own
// X_flange_tool, if set, must agree (else FAILED_PRECONDITION naming both);
// motion unreachable is UNAVAILABLE naming motion_address.
TEST(CalibrationToolTest, HandEyePosesAreSolvedForMotionsTool) {
  ToolMotion motion;
  service_kit::ServiceHost motion_host("motion");
  motion_host.AddService(&motion, v1::MotionService::service_full_name());
  ASSERT_TRUE(motion_host.Start("127.0.0.1:0", "127.0.0.1:0").ok());
  const std::string motion_address =
      absl::StrCat("127.0.0.1:", motion_host.port());
  auto kinematics = kinematics::Kr210Kinematics::Create();
  ASSERT_TRUE(kinematics.ok());

  const auto generate = [&](const CalibrationOptions& options,
                            v1::GenerateHandEyePosesResponse* response) {
    absl::StatusOr<ParsedOptions> parsed = ValidateOptions(options);
    EXPECT_TRUE(parsed.ok()) << parsed.status();
    service_kit::ServiceHost host("calibration");
    auto instance = Create(options, *parsed, host);
    EXPECT_TRUE(instance.ok()) << instance.status();
    EXPECT_TRUE(host.Start("127.0.0.1:0", "127.0.0.1:0").ok());
    auto stub = v1::CalibrationService::NewStub(service_kit::CreateClientChannel(
        absl::StrCat("127.0.0.1:", host.port())));
    v1::GenerateHandEyePosesRequest request;
    *request.mutable_x_base_tool_nominal() =
        geometry::ToProto(NominalToolPose(), "base", "tool");
    request.set_count(6);
    grpc::ClientContext c;
    const grpc::Status s = stub->GenerateHandEyePoses(&c, request, response);
    host.Shutdown(absl::ZeroDuration());
    return s;
  };
  const std::string db =
      absl::StrCat(::testing::TempDir(), "/calsvc_tool_", getpid(), ".db");
  CalibrationOptions options = DefaultOptions();
  options.set_database_path(db);
  options.set_motion_address(motion_address);

  v1::GenerateHandEyePosesResponse poses;
  grpc::Status s = generate(options, &poses);
  ASSERT_TRUE(s.ok()) << s.error_message();
  ASSERT_EQ(poses.joints_size(), 6);
  for (int i = 0; i < poses.joints_size(); ++i) {
    auto q = geometry::FromProto(poses.joints(i), "joints");
    ASSERT_TRUE(q.ok());
    auto X = kinematics->Forward(*q, ToolMotion::Gripper());
    ASSERT_TRUE(X.ok());
    EXPECT_LT(TranslationError(*X, FromPose(poses.x_base_tool(i))), 1e-6) << i;
  }

  // Its own option as a cross-check: the bare flange disagrees.
  *options.mutable_x_flange_tool() =
      geometry::ToProto(Eigen::Isometry3d::Identity(), "flange", "tool");
  s = generate(options, &poses);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_THAT(s.error_message(),
              HasSubstr("calibration's X_flange_tool option (0.0000, 0.0000, "
                        "0.0000) m differs from motion's (0.3200, 0.0000, "
                        "0.0000) m"));
  options.clear_x_flange_tool();

  motion_host.Shutdown(absl::ZeroDuration());
  s = generate(options, &poses);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::UNAVAILABLE);
  EXPECT_THAT(s.error_message(),
              HasSubstr("motion at " + motion_address +
                        " (motion_address), which owns the tool"));
  for (const char* suffix : {"", "-wal", "-shm"}) {
    std::remove(absl::StrCat(db, suffix).c_str());
  }
}

}  // namespace
}  // namespace visforce::calibration
