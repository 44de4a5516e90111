// In-process: visforce-metrology on port 0 against a scripted tracking
// service (a pose stream of synthetic truth plus seeded noise, sent as fast
// as the client reads: the procedures run on the stream's own clock) and
// the real calibration service on a fresh SQLite file.
#include "services/metrology/metrology_service.h"

#include <gmock/gmock.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <atomic>
#include <cmath>
#include <functional>
#include <memory>
#include <optional>
#include <random>
#include <string>
#include <vector>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/clock.h"
#include "libs/geometry/proto_conversions.h"
#include "libs/service_kit/client/http_get.h"
#include "libs/service_kit/grpc_client_env.h"
#include "services/calibration/calibration_service.h"

namespace visforce::metrology {
namespace {

using ::testing::AllOf;
using ::testing::HasSubstr;

constexpr double kMm = 1e-3;
constexpr double kDeg = M_PI / 180;
constexpr double kRate = 240;

const Eigen::Vector3d kTip(0.004, -0.003, -0.152);  // truth, probe_body

Eigen::Matrix3d Rot(const Eigen::Vector3d& v) {
  return v.norm() > 0
             ? Eigen::AngleAxisd(v.norm(), v.normalized()).toRotationMatrix()
             : Eigen::Matrix3d::Identity();
}

// The probe with its tip at p_world, shaft along world z turned by `R`.
Eigen::Isometry3d ProbeAt(const Eigen::Vector3d& p_world,
                          const Eigen::Matrix3d& R = Rot({0.3, -0.2, 0.4})) {
  Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
  X.linear() = R;
  X.translation() = p_world - R * kTip;
  return X;
}

// Where the robot holds ee_body (still).
Eigen::Isometry3d EeBody() {
  Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
  X.linear() = Rot({0.1, 0.5, -0.3});
  X.translation() = Eigen::Vector3d(1.6, -0.5, 0.9);
  return X;
}

// Tracking with two bodies. Stream k (counting every StreamPoses call)
// shows the probe where script(k, i) says for its frame i (nullopt = not
// tracked), with 0.3 mm / 2 mrad of noise per frame, until the caller ends
// the stream. Frame numbers run on across streams; times are the frames'
// (240 Hz), sent as fast as they are read.
class ScriptedTracking : public v1::TrackingService::Service {
 public:
  using Script =
      std::function<std::optional<Eigen::Isometry3d>(int stream, int frame)>;

  void SetScript(Script script) {
    absl::MutexLock lock(&mu_);
    script_ = std::move(script);
    streams_ = 0;
  }
  int streams() {
    absl::MutexLock lock(&mu_);
    return streams_;
  }

  grpc::Status ListRigidBodies(grpc::ServerContext*,
                               const v1::ListRigidBodiesRequest*,
                               v1::ListRigidBodiesResponse* response) override {
    for (const char* name : {"ee_body", "probe_body"}) {
      response->add_bodies()->mutable_definition()->set_name(name);
    }
    return grpc::Status::OK;
  }

  grpc::Status StreamPoses(grpc::ServerContext* context,
                           const v1::StreamPosesRequest* request,
                           grpc::ServerWriter<v1::PoseSample>* writer) override {
    Script script;
    int stream = 0;
    {
      absl::MutexLock lock(&mu_);
      script = script_;
      stream = streams_++;
    }
    std::mt19937 rng(100 + stream);
    std::normal_distribution<double> n;
    const auto noisy = [&](const Eigen::Isometry3d& X) {
      Eigen::Isometry3d out = X;
      out.linear() = Rot(2e-3 * Eigen::Vector3d(n(rng), n(rng), n(rng))) * X.linear();
      out.translation() += 0.3 * kMm * Eigen::Vector3d(n(rng), n(rng), n(rng));
      return out;
    };
    // Like a live tracker: until the caller ends the stream.
    for (int i = 0; !context->IsCancelled(); ++i) {
      const int64_t frame = ++frame_;
      for (const std::string& body : {std::string("ee_body"), std::string("probe_body")}) {
        if (std::find(request->bodies().begin(), request->bodies().end(), body) ==
            request->bodies().end()) {
          continue;
        }
        std::optional<Eigen::Isometry3d> X =
            body == "ee_body" ? std::optional(EeBody()) : script(stream, i);
        v1::PoseSample s;
        s.set_body(body);
        s.set_tracking_valid(X.has_value());
        if (X.has_value()) {
          *s.mutable_x_world_body() = geometry::ToProto(noisy(*X), "world", body);
        }
        s.mutable_time()->set_source_sequence(frame);
        s.mutable_time()->set_receive_monotonic_s(frame / kRate);
        const int64_t now_us = absl::ToUnixMicros(absl::Now());
        s.mutable_time()->mutable_wall_time()->set_seconds(now_us / 1000000);
        s.mutable_time()->mutable_wall_time()->set_nanos(now_us % 1000000 * 1000);
        if (!writer->Write(s)) return grpc::Status::OK;
      }
    }
    return grpc::Status::OK;
  }

 private:
  absl::Mutex mu_;
  Script script_ ABSL_GUARDED_BY(mu_);
  int streams_ ABSL_GUARDED_BY(mu_) = 0;
  std::atomic<int64_t> frame_{0};
};

// A pivot about `pivot`: a 25 deg cone swept every 2 s.
std::optional<Eigen::Isometry3d> Pivoting(const Eigen::Vector3d& pivot, int i) {
  const double phi = 2 * M_PI * i / (2 * kRate);
  return ProbeAt(pivot, Rot(25 * kDeg * Eigen::Vector3d(std::cos(phi), std::sin(phi), 0)));
}

std::string TempPath(const std::string& name) {
  return absl::StrCat(::testing::TempDir(), "/metrology_", name, "_", getpid(),
                      ".db");
}

class MetrologyServiceTest : public ::testing::Test {
 protected:
  void SetUp() override {
    tracking_host_.AddService(&tracking_, v1::TrackingService::service_full_name());
    ASSERT_TRUE(tracking_host_.Start("127.0.0.1:0", "127.0.0.1:0").ok());
    calibration::CalibrationOptions copt = calibration::DefaultOptions();
    unlink(TempPath("calibration").c_str());
    copt.set_database_path(TempPath("calibration"));
    auto parsed = calibration::ValidateOptions(copt);
    ASSERT_TRUE(parsed.ok()) << parsed.status();
    auto cal = calibration::Create(copt, *parsed, calibration_host_);
    ASSERT_TRUE(cal.ok()) << cal.status();
    calibration_ = *std::move(cal);
    ASSERT_TRUE(calibration_host_.Start("127.0.0.1:0", "127.0.0.1:0").ok());
    unlink(TempPath("points").c_str());
    StartMetrology();
  }
  void TearDown() override {
    StopMetrology();
    calibration_host_.Shutdown(absl::ZeroDuration());
    tracking_host_.Shutdown(absl::ZeroDuration());
  }

  void StartMetrology() {
    MetrologyOptions o = DefaultOptions();
    o.set_tracking_address(absl::StrCat("127.0.0.1:", tracking_host_.port()));
    o.set_calibration_address(
        absl::StrCat("127.0.0.1:", calibration_host_.port()));
    o.set_database_path(TempPath("points"));
    ASSERT_TRUE(ValidateOptions(o).ok());
    host_ = std::make_unique<service_kit::ServiceHost>("metrology");
    auto m = Create(o, *host_);
    ASSERT_TRUE(m.ok()) << m.status();
    metrology_ = *std::move(m);
    ASSERT_TRUE(host_->Start("127.0.0.1:0", "127.0.0.1:0").ok());
    stub_ = v1::MetrologyService::NewStub(service_kit::CreateClientChannel(
        absl::StrCat("127.0.0.1:", host_->port())));
  }
  void StopMetrology() {
    host_->Shutdown(absl::ZeroDuration());
    metrology_.reset();
    host_.reset();
  }

  grpc::Status Calibrate(const v1::CalibrateProbeRequest& request,
                         v1::SolvePivotResponse* response) {
    grpc::ClientContext c;
    return stub_->CalibrateProbe(&c, request, response);
  }
  // A stored, active tip calibration from a clean pivot.
  v1::SolvePivotResponse CalibrateActive() {
    tracking_.SetScript([](int, int i) { return Pivoting({1.2, 0.1, 0.8}, i); });
    v1::CalibrateProbeRequest request;
    request.mutable_solver()->set_store(true);
    request.mutable_solver()->set_activate(true);
    v1::SolvePivotResponse response;
    const grpc::Status s = Calibrate(request, &response);
    EXPECT_TRUE(s.ok()) << s.error_message();
    return response;
  }
  grpc::Status Measure(const v1::MeasurePointRequest& request,
                       v1::MeasurePointResponse* response) {
    grpc::ClientContext c;
    return stub_->MeasurePoint(&c, request, response);
  }
  std::string Metrics() {
    auto body = service_kit::client::HttpGet("127.0.0.1", host_->metrics_port(),
                                             "/metrics");
    EXPECT_TRUE(body.ok()) << body.status();
    return body.ok() ? *body : "";
  }

  ScriptedTracking tracking_;
  service_kit::ServiceHost tracking_host_{"tracking"};
  service_kit::ServiceHost calibration_host_{"calibration"};
  std::unique_ptr<service_kit::ServiceInstance> calibration_;
  std::unique_ptr<service_kit::ServiceHost> host_;
  std::unique_ptr<service_kit::ServiceInstance> metrology_;
  std::unique_ptr<v1::MetrologyService::Stub> stub_;
};

TEST_F(MetrologyServiceTest, CalibrateProbeRecordsAPivotAndStoresTheTip) {
  const v1::SolvePivotResponse r = CalibrateActive();
  const Eigen::Vector3d tip = *geometry::FromProto(r.result().p_probebody_tip(), "");
  // The recording stops at a predicted 0.03 mm on the worst axis.
  EXPECT_LT((tip - kTip).norm(), 0.1 * kMm);
  EXPECT_EQ(r.result().probe_body(), "probe_body");
  // Stopped once the predicted tip sigma reached 0.03 mm: hundreds of
  // frames, not the whole 20 s.
  EXPECT_GT(r.result().samples_used(), 200u);
  EXPECT_LT(r.result().samples_used(), 20 * kRate);
  EXPECT_GT(r.result().rotation_range_rad(), 45 * kDeg);
  EXPECT_TRUE(r.record().active());
  EXPECT_THAT(r.record().id(), HasSubstr("probe_tip-"));
  EXPECT_EQ(tracking_.streams(), 1);
}

TEST_F(MetrologyServiceTest, CalibrateProbeSaysWhatTheRecordingLacked) {
  v1::CalibrateProbeRequest request;
  request.mutable_duration()->set_seconds(1);
  v1::SolvePivotResponse response;
  // Never visible.
  tracking_.SetScript([](int, int) { return std::nullopt; });
  grpc::Status s = Calibrate(request, &response);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_THAT(s.error_message(),
              HasSubstr("probe_body \"probe_body\" was not tracked in any of the"));
  // Rocked in one plane.
  tracking_.SetScript([](int, int i) {
    return std::optional(ProbeAt({1, 0, 1}, Rot(Eigen::Vector3d(
                                                25 * kDeg * std::sin(i / kRate * 3), 0, 0))));
  });
  s = Calibrate(request, &response);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_THAT(s.error_message(), AllOf(HasSubstr("axis spread"),
                                       HasSubstr("one axis only")));
  EXPECT_THAT(Metrics(),
              HasSubstr("visforce_metrology_failures_total{reason=\"pivot_coverage\"} 2"));
}

TEST_F(MetrologyServiceTest, CalibrateProbeRefusesBadFieldsBeforeRecording) {
  v1::SolvePivotResponse response;
  v1::CalibrateProbeRequest request;
  request.set_probe_body("wand");
  grpc::Status s = Calibrate(request, &response);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(s.error_message(),
              AllOf(HasSubstr("probe_body: tracking at"),
                    HasSubstr("has no rigid body \"wand\"; it has \"ee_body\", "
                              "\"probe_body\"")));
  request.Clear();
  request.mutable_solver()->set_activate(true);
  s = Calibrate(request, &response);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(s.error_message(), HasSubstr("solver.activate"));
  request.Clear();
  *request.mutable_solver()->add_samples() = geometry::ToProto(ProbeAt({}), "world", "probe_body");
  s = Calibrate(request, &response);
  EXPECT_THAT(s.error_message(), HasSubstr("solver.samples: 1 given"));
  request.Clear();
  request.mutable_duration()->set_seconds(600);
  s = Calibrate(request, &response);
  EXPECT_THAT(s.error_message(), HasSubstr("duration: 600 s is more than the 120 s"));
  EXPECT_EQ(tracking_.streams(), 0);  // nothing recorded for any of them
}

TEST_F(MetrologyServiceTest, MeasurePointNeedsAnActiveProbeCalibration) {
  v1::MeasurePointRequest request;
  request.set_name("hole_01");
  v1::MeasurePointResponse response;
  const grpc::Status s = Measure(request, &response);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_THAT(s.error_message(),
              AllOf(HasSubstr("no active probe tip calibration"),
                    HasSubstr("CalibrateProbe with solver.store and "
                              "solver.activate")));
  request.set_probe_calibration_id("probe_tip-000042");
  EXPECT_EQ(Measure(request, &response).error_code(), grpc::StatusCode::NOT_FOUND);
  EXPECT_THAT(Metrics(), HasSubstr("visforce_metrology_failures_total{reason="
                                   "\"no_probe_calibration\"} 2"));
}

TEST_F(MetrologyServiceTest, MeasurePointInWorldAndInTheBodyThatHoldsTheHole) {
  CalibrateActive();
  const Eigen::Vector3d p_body_hole(0.2, -0.21, 0.3);
  const Eigen::Vector3d p_world_hole = EeBody() * p_body_hole;
  tracking_.SetScript([&](int, int) { return std::optional(ProbeAt(p_world_hole)); });
  v1::MeasurePointRequest request;
  request.set_name("workpiece_hole_01");
  request.set_relative_to_body("ee_body");
  v1::MeasurePointResponse r;
  const grpc::Status s = Measure(request, &r);
  ASSERT_TRUE(s.ok()) << s.error_message();
  EXPECT_EQ(r.point_world().frame(), "world");
  EXPECT_EQ(r.point_body().frame(), "ee_body");
  EXPECT_EQ(r.point_world().name(), "workpiece_hole_01");
  EXPECT_NEAR(r.point_world().samples(), kRate + 1, 1);
  EXPECT_THAT(r.probe_calibration_id(), HasSubstr("probe_tip-"));
  for (const auto& [point, truth] :
       {std::pair{r.point_world(), p_world_hole}, std::pair{r.point_body(), p_body_hole}}) {
    const Eigen::Vector3d p = *geometry::FromProto(point.position(), "");
    const Eigen::Vector3d sigma = *geometry::FromProto(point.stddev_m(), "");
    const Eigen::Matrix3d cov = *geometry::FromProto(point.covariance(), "");
    EXPECT_TRUE(sigma.isApprox(cov.diagonal().cwiseSqrt()));
    for (int axis = 0; axis < 3; ++axis) {
      EXPECT_LE(std::abs(p[axis] - truth[axis]), 3.5 * sigma[axis]) << point.frame();
      // The tracker's noise on 241 frames plus the tip's: tens of microns.
      EXPECT_GT(sigma[axis], 0.005 * kMm);
      EXPECT_LT(sigma[axis], 0.2 * kMm);
    }
  }
  EXPECT_GT(r.noise_m(), 0);
  EXPECT_LE(r.drift_m(), 0.2 * kMm + 3 * r.noise_m());
  const std::string metrics = Metrics();
  EXPECT_THAT(metrics, HasSubstr("visforce_metrology_points_measured_total 1"));
  EXPECT_THAT(metrics, HasSubstr("visforce_metrology_dwell_seconds_count 1"));
}

TEST_F(MetrologyServiceTest, MeasurePointNeverAveragesALostProbeOrAnUnsettledOne) {
  CalibrateActive();
  v1::MeasurePointRequest request;
  request.set_name("hole_01");
  v1::MeasurePointResponse r;
  // Seen for 0.5 s, then occluded.
  tracking_.SetScript([](int, int i) {
    return i < kRate / 2 ? std::optional(ProbeAt({1, 0, 1})) : std::nullopt;
  });
  grpc::Status s = Measure(request, &r);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_THAT(s.error_message(), HasSubstr("probe_body \"probe_body\" lost"));
  // Never seen: waited for (the operator may still be on the way), then
  // said so.
  tracking_.SetScript([](int, int) { return std::nullopt; });
  request.mutable_dwell()->mutable_timeout()->set_seconds(3);
  s = Measure(request, &r);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::DEADLINE_EXCEEDED);
  EXPECT_THAT(s.error_message(), HasSubstr("no unbroken 1.0 s of tracked frames"));
  // Drifting 5 mm/s.
  tracking_.SetScript([](int, int i) {
    return std::optional(ProbeAt(Eigen::Vector3d(1 + 5 * kMm * i / kRate, 0, 1)));
  });
  s = Measure(request, &r);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::DEADLINE_EXCEEDED);
  EXPECT_THAT(s.error_message(), AllOf(HasSubstr("not still for 1.0 s within 0.20 mm"),
                                       HasSubstr("the stillest window drifted")));
  // Bad requests name their field.
  request.set_relative_to_body("probe_body");
  EXPECT_THAT(Measure(request, &r).error_message(),
              HasSubstr("relative_to_body: \"probe_body\" is the probe itself"));
  request.set_relative_to_body("robot");
  EXPECT_THAT(Measure(request, &r).error_message(),
              HasSubstr("relative_to_body: tracking at"));
  request.clear_relative_to_body();
  request.set_name("");
  EXPECT_EQ(Measure(request, &r).error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  request.set_name("hole 1");
  EXPECT_THAT(Measure(request, &r).error_message(), HasSubstr("name: \"hole 1\" has ' '"));
  const std::string metrics = Metrics();
  EXPECT_THAT(metrics, HasSubstr("visforce_metrology_failures_total{reason=\"body_lost\"} 1"));
  EXPECT_THAT(metrics, HasSubstr("visforce_metrology_failures_total{reason=\"not_still\"} 2"));
}

// Three holes: the probe is in hole k for stream k (MeasurePointSet opens
// one stream per point).
const std::vector<Eigen::Vector3d> kHoles = {
    {1.0, 0.1, 0.9}, {1.13, 0.1, 0.9}, {1.26, 0.1, 0.9}};

std::vector<v1::MeasurePointSetEvent> RunSet(v1::MetrologyService::Stub& stub,
                                             const v1::MeasurePointSetRequest& request,
                                             grpc::Status* status,
                                             int cancel_after_points = -1) {
  grpc::ClientContext c;
  auto reader = stub.MeasurePointSet(&c, request);
  std::vector<v1::MeasurePointSetEvent> events;
  v1::MeasurePointSetEvent e;
  int points = 0;
  while (reader->Read(&e)) {
    events.push_back(e);
    if (e.has_point() && ++points == cancel_after_points) c.TryCancel();
  }
  *status = reader->Finish();
  return events;
}

TEST_F(MetrologyServiceTest, MeasurePointSetPromptsMeasuresAndStores) {
  CalibrateActive();
  tracking_.SetScript([](int stream, int) {
    return std::optional(ProbeAt(kHoles[std::min<int>(stream, 2)]));
  });
  v1::MeasurePointSetRequest request;
  request.set_set_name("mount");
  for (const char* n : {"mount_hole_01", "mount_hole_02", "mount_hole_03"}) {
    request.add_point_names(n);
  }
  grpc::Status s;
  const auto events = RunSet(*stub_, request, &s);
  ASSERT_TRUE(s.ok()) << s.error_message();
  ASSERT_EQ(events.size(), 7u);
  for (int i = 0; i < 3; ++i) {
    EXPECT_EQ(events[2 * i].prompt(),
              absl::StrCat("put the probe tip into mount_hole_0", i + 1,
                           " and hold it still (point ", i + 1, " of 3)"));
    const Eigen::Vector3d p =
        *geometry::FromProto(events[2 * i + 1].point().point_world().position(), "");
    EXPECT_LT((p - kHoles[i]).norm(), 0.3 * kMm) << i;
  }
  const v1::PointSet& set = events[6].completed();
  EXPECT_EQ(set.name(), "mount");
  ASSERT_EQ(set.points_world_size(), 3);
  EXPECT_EQ(set.points_body_size(), 0);
  EXPECT_THAT(set.probe_calibration_id(), HasSubstr("probe_tip-"));
  EXPECT_GT(set.created_at().seconds(), 0);

  // Read back, also after a restart.
  StopMetrology();
  StartMetrology();
  grpc::ClientContext gc;
  v1::GetPointSetRequest get;
  get.set_name("mount");
  v1::PointSet stored;
  ASSERT_TRUE(stub_->GetPointSet(&gc, get, &stored).ok());
  EXPECT_EQ(stored.SerializeAsString(), set.SerializeAsString());
  grpc::ClientContext lc;
  v1::ListPointSetsResponse list;
  ASSERT_TRUE(stub_->ListPointSets(&lc, {}, &list).ok());
  ASSERT_EQ(list.point_sets_size(), 1);
  EXPECT_EQ(list.point_sets(0).name(), "mount");
  EXPECT_THAT(Metrics(), HasSubstr("visforce_metrology_point_sets 1"));

  // The name is taken: refused before any prompt, the stored set intact.
  const int streams = tracking_.streams();
  const auto again = RunSet(*stub_, request, &s);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::ALREADY_EXISTS);
  EXPECT_THAT(s.error_message(), HasSubstr("set_name: a point set \"mount\" exists"));
  EXPECT_TRUE(again.empty());
  EXPECT_EQ(tracking_.streams(), streams);
  // overwrite replaces it.
  tracking_.SetScript([](int stream, int) {
    return std::optional(ProbeAt(kHoles[2 - std::min<int>(stream, 2)]));
  });
  request.set_overwrite(true);
  const auto replaced = RunSet(*stub_, request, &s);
  ASSERT_TRUE(s.ok()) << s.error_message();
  grpc::ClientContext gc2;
  ASSERT_TRUE(stub_->GetPointSet(&gc2, get, &stored).ok());
  EXPECT_LT((*geometry::FromProto(stored.points_world(0).position(), "") - kHoles[2]).norm(),
            0.3 * kMm);
  // Delete.
  grpc::ClientContext dc;
  v1::DeletePointSetRequest del;
  del.set_name("mount");
  v1::DeletePointSetResponse deleted;
  ASSERT_TRUE(stub_->DeletePointSet(&dc, del, &deleted).ok());
  grpc::ClientContext gc3;
  EXPECT_EQ(stub_->GetPointSet(&gc3, get, &stored).error_code(),
            grpc::StatusCode::NOT_FOUND);
}

TEST_F(MetrologyServiceTest, MeasurePointSetStoresNothingUnlessItCompletes) {
  CalibrateActive();
  v1::MeasurePointSetRequest request;
  request.set_set_name("workpiece");
  for (const char* n : {"hole_01", "hole_02", "hole_03"}) request.add_point_names(n);
  request.set_relative_to_body("ee_body");
  grpc::Status s;
  // Cancelled by the operator after the first point.
  tracking_.SetScript([](int stream, int) {
    return std::optional(ProbeAt(kHoles[std::min<int>(stream, 2)]));
  });
  RunSet(*stub_, request, &s, /*cancel_after_points=*/1);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::CANCELLED);
  // The handler has seen it (before the next script counts streams anew).
  const absl::Time until = absl::Now() + absl::Seconds(10);
  while (!absl::StrContains(
             Metrics(), "visforce_metrology_failures_total{reason=\"cancelled\"} 1") &&
         absl::Now() < until) {
    absl::SleepFor(absl::Milliseconds(10));
  }
  // The probe lost at the second point (seen there for 0.5 s).
  tracking_.SetScript([](int stream, int i) -> std::optional<Eigen::Isometry3d> {
    if (stream == 1 && i > kRate / 2) return std::nullopt;
    return ProbeAt(kHoles[std::min<int>(stream, 2)]);
  });
  RunSet(*stub_, request, &s);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_THAT(s.error_message(),
              AllOf(HasSubstr("point hole_02 (2 of 3)"), HasSubstr("lost"),
                    HasSubstr("nothing stored")));
  // The probe left in the first hole: the second is not taken from it.
  tracking_.SetScript([](int, int) { return std::optional(ProbeAt(kHoles[0])); });
  request.mutable_dwell()->mutable_timeout()->set_seconds(2);
  RunSet(*stub_, request, &s);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::DEADLINE_EXCEEDED);
  EXPECT_THAT(s.error_message(), HasSubstr("never left the previous point"));
  grpc::ClientContext lc;
  v1::ListPointSetsResponse list;
  ASSERT_TRUE(stub_->ListPointSets(&lc, {}, &list).ok());
  EXPECT_EQ(list.point_sets_size(), 0);

  // Names: empty, duplicate, too many.
  request.set_set_name("");
  RunSet(*stub_, request, &s);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(s.error_message(), HasSubstr("set_name: \"\" has 0 characters"));
  request.set_set_name("workpiece");
  request.add_point_names("hole_02");
  RunSet(*stub_, request, &s);
  EXPECT_THAT(s.error_message(),
              HasSubstr("point_names[3]: \"hole_02\" is point_names[1] too"));
  request.clear_point_names();
  RunSet(*stub_, request, &s);
  EXPECT_THAT(s.error_message(), HasSubstr("point_names: 0 given; a set has 1-256"));
  request.add_point_names("");
  RunSet(*stub_, request, &s);
  EXPECT_THAT(s.error_message(), HasSubstr("point_names[0]: \"\" has 0 characters"));
}

TEST(MetrologyOptionsTest, ValidateNamesTheField) {
  MetrologyOptions o = DefaultOptions();
  EXPECT_TRUE(ValidateOptions(o).ok());
  o.set_database_path("");
  EXPECT_THAT(std::string(ValidateOptions(o).message()), HasSubstr("database_path"));
  o = DefaultOptions();
  o.set_lost_timeout_s(-1);
  EXPECT_THAT(std::string(ValidateOptions(o).message()), HasSubstr("lost_timeout_s"));
  o = DefaultOptions();
  o.mutable_tracker_systematic_stddev_m()->set_z(-1e-3);
  EXPECT_THAT(std::string(ValidateOptions(o).message()),
              HasSubstr("tracker_systematic_stddev_m"));
  o = DefaultOptions();
  o.mutable_tracker_noise_correlation()->set_fraction(1.5);
  EXPECT_THAT(std::string(ValidateOptions(o).message()),
              HasSubstr("tracker_noise_correlation.fraction"));
  o = DefaultOptions();
  o.mutable_tracker_noise_correlation()->set_frame_rate_hz(-240);
  EXPECT_THAT(std::string(ValidateOptions(o).message()),
              HasSubstr("tracker_noise_correlation.frame_rate_hz"));
  o = DefaultOptions();
  o.set_tracking_address("nowhere");
  EXPECT_THAT(std::string(ValidateOptions(o).message()), HasSubstr("tracking_address"));
}

}  // namespace
}  // namespace visforce::metrology
