// The tracking service in-process on port 0 against a fake Motive speaking
// NatNet 4.1 over loopback UDP (encoded with our codec's encoder; the codec
// itself is tested against hand-written packets in libs/drivers).
#include "services/tracking/tracking_service.h"

#include <gmock/gmock.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include <atomic>
#include <cmath>
#include <functional>
#include <random>
#include <thread>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "libs/drivers/natnet/natnet_codec.h"
#include "libs/drivers/udp/udp_socket.h"
#include "libs/geometry/proto_conversions.h"
#include "libs/service_kit/client/http_get.h"
#include "libs/service_kit/clock.h"

namespace visforce::tracking {
namespace {

using ::testing::HasSubstr;
namespace natnet = drivers::natnet;
namespace udp = drivers::udp;

const Eigen::Vector3d kTruePosition(0.8, -0.3, 1.2);
const Eigen::Quaterniond kTrueRotation(
    Eigen::AngleAxisd(0.4, Eigen::Vector3d(1, 2, 3).normalized()));

// Answers connect and model requests; streams body id 7 at 240 Hz to the
// client, with seeded position noise (0.2 mm); `visible` hides it.
class FakeMotive {
 public:
  FakeMotive() {
    codec_.version = natnet::NatNetVersion{4, 1, 0, 0};
    codec_.up_axis = natnet::UpAxis::kYUp;  // as Motive streams by default
    command_ = std::thread([this] { CommandLoop(); });
    stream_ = std::thread([this] { StreamLoop(); });
  }
  ~FakeMotive() {
    stop_ = true;
    command_.join();
    stream_.join();
  }
  uint16_t port() const { return socket_.local().port; }
  std::atomic<bool> visible{true};

 private:
  void CommandLoop() {
    while (!stop_) {
      auto d = socket_.Receive(absl::Milliseconds(20));
      if (!d.ok()) continue;
      auto v = natnet::SplitPacket(d->data);
      if (!v.ok()) continue;
      const auto id = static_cast<natnet::MessageId>(v->message_id);
      if (id == natnet::MessageId::kConnect) {
        natnet::ServerInfo info;
        info.sender.app_name = "Motive";
        info.sender.app_version = {3, 0, 1, 0};
        info.sender.natnet_version = codec_.version;
        info.has_connection_info = true;
        info.high_res_clock_frequency = 10000000;
        (void)socket_.SendTo(*natnet::EncodeServerInfo(info), d->from);
        absl::MutexLock lock(&mu_);
        client_ = d->from;
      } else if (id == natnet::MessageId::kRequestModelDef) {
        natnet::ModelDefinitions defs;
        natnet::RigidBodyDescription rb;
        rb.name = "ee_body";
        rb.id = 7;
        defs.rigid_bodies.push_back(rb);
        (void)socket_.SendTo(*natnet::EncodeModelDefinitions(defs, codec_),
                             d->from);
      }
    }
  }
  void StreamLoop() {
    std::mt19937 rng(42);
    std::normal_distribution<double> noise(0, 0.2e-3);
    int32_t frame = 0;
    while (!stop_) {
      std::this_thread::sleep_for(std::chrono::microseconds(4167));
      std::optional<udp::Endpoint> to;
      {
        absl::MutexLock lock(&mu_);
        to = client_;
      }
      if (!to) continue;
      natnet::FrameOfData f;
      f.frame_number = ++frame;
      natnet::RigidBody rb;
      rb.id = 7;
      rb.p_world = kTruePosition +
                   Eigen::Vector3d(noise(rng), noise(rng), noise(rng));
      rb.q_world_body = kTrueRotation;
      rb.mean_marker_error = 0.15e-3;
      rb.tracking_valid = visible;
      f.rigid_bodies.push_back(rb);
      f.camera_mid_exposure_ticks = 1000000 + 41670ull * frame;
      f.transmit_ticks = f.camera_mid_exposure_ticks + 50000;  // 5 ms
      (void)socket_.SendTo(*natnet::EncodeFrameOfData(f, codec_), *to);
    }
  }

  natnet::CodecOptions codec_;
  udp::UdpSocket socket_ = *udp::UdpSocket::Bind("127.0.0.1", 0);
  std::atomic<bool> stop_{false};
  absl::Mutex mu_;
  std::optional<udp::Endpoint> client_ ABSL_GUARDED_BY(mu_);
  std::thread command_, stream_;
};

v1::RigidBodyDefinition EeBody() {
  v1::RigidBodyDefinition body;
  body.set_name("ee_body");
  body.set_streaming_id(7);
  for (const Eigen::Vector3d& m :
       {Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(0.08, 0, 0),
        Eigen::Vector3d(0, 0.11, 0), Eigen::Vector3d(0.025, 0.03, 0.06)}) {
    *body.add_markers() = geometry::ToProto(m);
  }
  return body;
}

class TrackingServiceTest : public ::testing::Test {
 protected:
  void Start(uint16_t tracker_port) {
    TrackingOptions options = DefaultOptions();
    options.mutable_natnet()->set_command_port(tracker_port);
    options.mutable_natnet()->set_data_port(0);
    *options.add_rigid_bodies() = EeBody();
    ASSERT_TRUE(ValidateOptions(options).ok()) << ValidateOptions(options);
    auto instance = Create(options, host_);
    ASSERT_TRUE(instance.ok()) << instance.status();
    instance_ = std::move(*instance);
    ASSERT_TRUE(host_.Start("127.0.0.1:0", "127.0.0.1:0").ok());
    stub_ = v1::TrackingService::NewStub(grpc::CreateChannel(
        "127.0.0.1:" + std::to_string(host_.port()),
        grpc::InsecureChannelCredentials()));
  }
  void TearDown() override { host_.Shutdown(absl::Seconds(2)); }

  // Polls GetStatus until frames flow (the link connects in the background).
  void WaitConnected() {
    for (int i = 0; i < 500; ++i) {
      grpc::ClientContext c;
      v1::TrackingStatus status;
      ASSERT_TRUE(stub_->GetStatus(&c, {}, &status).ok());
      if (status.connected() && status.frames_received() > 20) return;
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    FAIL() << "tracking never connected to the fake Motive";
  }

  service_kit::ServiceHost host_{"tracking"};
  std::unique_ptr<service_kit::ServiceInstance> instance_;
  std::unique_ptr<v1::TrackingService::Stub> stub_;
};

TEST_F(TrackingServiceTest, GetPoseAveragesTheStreamWithinItsNoise) {
  FakeMotive motive;
  Start(motive.port());
  WaitConnected();
  grpc::ClientContext context;
  v1::GetPoseRequest request;
  request.set_body("ee_body");
  request.mutable_window()->set_nanos(500000000);  // 0.5 s
  request.set_min_samples(20);  // the fake's rate depends on the load
  v1::GetPoseResponse response;
  const grpc::Status s = stub_->GetPose(&context, request, &response);
  ASSERT_TRUE(s.ok()) << s.error_message();
  auto X = geometry::FromProto(response.x_world_body(), "X", "world", "ee_body");
  ASSERT_TRUE(X.ok()) << X.status();
  // 0.2 mm per axis over >= 20 frames: the mean is within 0.2 mm (> 4
  // standard errors).
  EXPECT_LT((X->translation() - kTruePosition).norm(), 0.2e-3);
  EXPECT_LT(Eigen::AngleAxisd(X->linear().transpose() *
                              kTrueRotation.toRotationMatrix())
                .angle(),
            1e-6);
  const auto& st = response.stability();
  EXPECT_GE(st.samples(), 20u);
  EXPECT_EQ(st.invalid_frames(), 0u);
  EXPECT_NEAR(st.position_stddev_m().x(), 0.2e-3, 0.1e-3);
  EXPECT_NEAR(st.mean_marker_error_m(), 0.15e-3, 1e-6);
  EXPECT_GT(response.time().source_sequence(), 0u);

  grpc::ClientContext sc;
  v1::TrackingStatus status;
  ASSERT_TRUE(stub_->GetStatus(&sc, {}, &status).ok());
  EXPECT_EQ(status.natnet_version(), "4.1.0.0");
  EXPECT_EQ(status.server_application(), "Motive 3.0.1.0");
  EXPECT_GT(status.frame_rate_hz(), 20);
  EXPECT_NEAR(status.latency_s(), 0.005, 1e-6);

  grpc::ClientContext lc;
  v1::ListRigidBodiesResponse list;
  ASSERT_TRUE(stub_->ListRigidBodies(&lc, {}, &list).ok());
  ASSERT_EQ(list.bodies_size(), 1);
  EXPECT_TRUE(list.bodies(0).tracked());
}

TEST_F(TrackingServiceTest, StreamPosesDeliversFramesAndHiddenBodyIsRefused) {
  FakeMotive motive;
  Start(motive.port());
  WaitConnected();
  {
    grpc::ClientContext context;
    v1::StreamPosesRequest request;
    request.add_bodies("ee_body");
    const double called_s = service_kit::MonotonicSeconds();
    auto reader = stub_->StreamPoses(&context, request);
    v1::PoseSample sample;
    int64_t last = -1;
    for (int i = 0; i < 10; ++i) {
      ASSERT_TRUE(reader->Read(&sample));
      // Live from the first: no frame from before the call.
      if (i == 0) EXPECT_GE(sample.time().receive_monotonic_s(), called_s);
      EXPECT_EQ(sample.body(), "ee_body");
      EXPECT_TRUE(sample.tracking_valid());
      EXPECT_GT(static_cast<int64_t>(sample.time().source_sequence()), last);
      last = static_cast<int64_t>(sample.time().source_sequence());
      auto p = geometry::FromProto(sample.x_world_body().position(), "p");
      ASSERT_TRUE(p.ok());
      EXPECT_LT((*p - kTruePosition).norm(), 2e-3);
    }
    context.TryCancel();
  }
  {
    // With history: the kept frames first (WaitConnected saw some).
    grpc::ClientContext context;
    v1::StreamPosesRequest request;
    request.add_bodies("ee_body");
    request.set_include_history(true);
    const double called_s = service_kit::MonotonicSeconds();
    auto reader = stub_->StreamPoses(&context, request);
    v1::PoseSample sample;
    ASSERT_TRUE(reader->Read(&sample));
    EXPECT_LT(sample.time().receive_monotonic_s(), called_s);
    context.TryCancel();
  }
  motive.visible = false;
  grpc::ClientContext context;
  v1::GetPoseRequest request;
  request.set_body("ee_body");
  request.mutable_window()->set_nanos(200000000);
  v1::GetPoseResponse response;
  const grpc::Status s = stub_->GetPose(&context, request, &response);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_THAT(s.error_message(), HasSubstr("body ee_body: 0 valid frames"));
}

TEST_F(TrackingServiceTest, BadRequestsAreRefusedWithTheFieldNamed) {
  FakeMotive motive;
  Start(motive.port());
  {
    grpc::ClientContext context;
    v1::GetPoseRequest request;
    request.set_body("nobody");
    v1::GetPoseResponse response;
    const grpc::Status s = stub_->GetPose(&context, request, &response);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::NOT_FOUND);
    EXPECT_THAT(s.error_message(), HasSubstr("\"nobody\""));
  }
  {
    // A negative window was the default before (issue 13).
    grpc::ClientContext context;
    v1::GetPoseRequest request;
    request.set_body("ee_body");
    request.mutable_window()->set_seconds(-1);
    v1::GetPoseResponse response;
    const grpc::Status s = stub_->GetPose(&context, request, &response);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_THAT(s.error_message(),
                HasSubstr("window: -1 s is outside [0.02, 10]"));
  }
  {
    grpc::ClientContext context;
    v1::DefineRigidBodyRequest request;
    *request.mutable_body() = EeBody();
    request.mutable_body()->set_name("Probe!");
    v1::RigidBodyDefinition response;
    const grpc::Status s = stub_->DefineRigidBody(&context, request, &response);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_THAT(s.error_message(), HasSubstr("body.name"));
  }
  {
    grpc::ClientContext context;
    v1::DefineRigidBodyRequest request;
    auto* body = request.mutable_body();
    body->set_name("probe");
    body->set_streaming_id(8);
    // Isosceles: two equal inter-marker distances.
    for (const Eigen::Vector3d& m :
         {Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(0.1, 0, 0),
          Eigen::Vector3d(0.05, 0.12, 0)}) {
      *body->add_markers() = geometry::ToProto(m);
    }
    v1::RigidBodyDefinition response;
    const grpc::Status s = stub_->DefineRigidBody(&context, request, &response);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
    EXPECT_THAT(s.error_message(), HasSubstr("body probe: markers: distances"));
  }
  {
    grpc::ClientContext context;
    v1::DefineRigidBodyRequest request;
    *request.mutable_body() = EeBody();
    request.mutable_body()->set_name("other");  // same streaming id 7
    v1::RigidBodyDefinition response;
    const grpc::Status s = stub_->DefineRigidBody(&context, request, &response);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
    EXPECT_THAT(s.error_message(), HasSubstr("already \"ee_body\""));
  }
  // The definitions already stored are untouched by the refusals.
  grpc::ClientContext context;
  v1::ListRigidBodiesResponse list;
  ASSERT_TRUE(stub_->ListRigidBodies(&context, {}, &list).ok());
  ASSERT_EQ(list.bodies_size(), 1);
  EXPECT_EQ(list.bodies(0).definition().name(), "ee_body");
}

// A definition's cost is bounded and paid outside the lock the NatNet data
// thread needs: defining bodies (the largest accepted, and refused ones of
// 5,000 and 10,000 markers) while frames stream loses no frame.
TEST_F(TrackingServiceTest, DefiningBodiesWhileStreamingLosesNoFrame) {
  FakeMotive motive;
  Start(motive.port());
  WaitConnected();
  auto status = [&] {
    grpc::ClientContext c;
    v1::TrackingStatus st;
    EXPECT_TRUE(stub_->GetStatus(&c, {}, &st).ok());
    return st;
  };
  const v1::TrackingStatus before = status();
  auto define = [&](int markers, const std::string& name, int id) {
    grpc::ClientContext context;
    v1::DefineRigidBodyRequest request;
    auto* body = request.mutable_body();
    body->set_name(name);
    body->set_streaming_id(id);
    // A spiral of markers, every distance distinct when few.
    for (int i = 0; i < markers; ++i) {
      const double t = 0.1 + 0.37 * i;
      *body->add_markers() = geometry::ToProto(Eigen::Vector3d(
          0.4 * std::cos(t) * i / markers, 0.4 * std::sin(t) * i / markers,
          0.3 * i * i / (double(markers) * markers)));
    }
    v1::RigidBodyDefinition response;
    return stub_->DefineRigidBody(&context, request, &response);
  };
  for (int n : {5000, 10000}) {
    const grpc::Status s = define(n, "big", 20);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_EQ(
        s.error_message(),
        absl::StrCat("body.markers: ", n, " given, at most 64 are accepted"));
  }
  // 64 markers: accepted or refused as ambiguous, either way quickly.
  const grpc::Status largest = define(64, "largest", 21);
  EXPECT_TRUE(largest.ok() ||
              largest.error_code() == grpc::StatusCode::FAILED_PRECONDITION)
      << largest.error_message();
  // Frames keep coming, none missing.
  uint64_t received = before.frames_received();
  for (int i = 0; i < 500 && received < before.frames_received() + 50; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
    received = status().frames_received();
  }
  const v1::TrackingStatus after = status();
  EXPECT_GE(after.frames_received(), before.frames_received() + 50);
  EXPECT_EQ(after.frames_missing(), before.frames_missing());
}

TEST_F(TrackingServiceTest, PhysicalBoundsOfADefinitionNameTheField) {
  FakeMotive motive;
  Start(motive.port());
  struct Case {
    std::string what;
    std::function<void(v1::RigidBodyDefinition*)> edit;
    std::string message;
  };
  const std::vector<Case> cases = {
      {"far marker", [](auto* b) { b->mutable_markers(1)->set_x(1e308); },
       "body.markers[1]: "},
      {"streaming id", [](auto* b) { b->set_streaming_id(-5); },
       "body.streaming_id: -5 is not a Motive streaming id (>= 1)"},
      {"two markers",
       [](auto* b) { b->mutable_markers()->DeleteSubrange(2, 2); },
       "body.markers: 2 given, at least 3 are needed"},
      {"marker error", [](auto* b) { b->set_max_mean_marker_error_m(-1); },
       "body.max_mean_marker_error_m: -1 m is outside [0, 0.01] m"},
      {"long name", [](auto* b) { b->set_name(std::string(8000, 'a')); },
       "...(8000 bytes)\" must be 1-64 of [a-z0-9_]"},
  };
  for (const Case& c : cases) {
    grpc::ClientContext context;
    v1::DefineRigidBodyRequest request;
    *request.mutable_body() = EeBody();
    request.mutable_body()->set_name("other_body");
    request.mutable_body()->set_streaming_id(9);
    c.edit(request.mutable_body());
    v1::RigidBodyDefinition response;
    const grpc::Status s = stub_->DefineRigidBody(&context, request, &response);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << c.what;
    EXPECT_THAT(s.error_message(), HasSubstr(c.message)) << c.what;
    EXPECT_LT(s.error_message().size(), 200u) << c.what;
  }
}

// After a dropout last_valid_age_s is the age of the last valid pose (it
// read 1e9 s, issue 13); the gauge follows the link.
TEST_F(TrackingServiceTest, AgesMeanWhatTheySayAndTheGaugeFollowsTheLink) {
  FakeMotive motive;
  Start(motive.port());
  WaitConnected();
  auto metric = [&] {
    auto body = service_kit::client::HttpGet("127.0.0.1", host_.metrics_port(),
                                             "/metrics");
    EXPECT_TRUE(body.ok()) << body.status();
    return body.ok() ? *body : std::string();
  };
  // LinkLoop sets it every 200 ms.
  bool gauge = false;
  for (int i = 0; i < 500 && !gauge; ++i) {
    gauge =
        absl::StrContains(metric(), "\nvisforce_tracking_device_connected 1\n");
    if (!gauge) std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  EXPECT_TRUE(gauge);
  motive.visible = false;  // frames go on, the body is not tracked
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  grpc::ClientContext lc;
  v1::ListRigidBodiesResponse list;
  ASSERT_TRUE(stub_->ListRigidBodies(&lc, {}, &list).ok());
  ASSERT_EQ(list.bodies_size(), 1);
  EXPECT_FALSE(list.bodies(0).tracked());
  EXPECT_GE(list.bodies(0).last_valid_age_s(), 0.25);
  EXPECT_LT(list.bodies(0).last_valid_age_s(), 10);
  grpc::ClientContext sc;
  v1::TrackingStatus status;
  ASSERT_TRUE(stub_->GetStatus(&sc, {}, &status).ok());
  EXPECT_GE(status.last_frame_age_s(), 0);
  EXPECT_LT(status.last_frame_age_s(), 1);
}

TEST_F(TrackingServiceTest, NoTrackerIsUnavailableNotAnError) {
  udp::UdpSocket silent = *udp::UdpSocket::Bind("127.0.0.1", 0);
  Start(silent.local().port);
  grpc::ClientContext context;
  v1::GetPoseRequest request;
  request.set_body("ee_body");
  v1::GetPoseResponse response;
  const grpc::Status s = stub_->GetPose(&context, request, &response);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::UNAVAILABLE);
  EXPECT_THAT(s.error_message(), HasSubstr("tracker not connected"));
  // Nothing seen yet: -1, not a huge age.
  grpc::ClientContext lc;
  v1::ListRigidBodiesResponse list;
  ASSERT_TRUE(stub_->ListRigidBodies(&lc, {}, &list).ok());
  ASSERT_EQ(list.bodies_size(), 1);
  EXPECT_EQ(list.bodies(0).last_valid_age_s(), -1);
  grpc::ClientContext sc;
  v1::TrackingStatus status;
  ASSERT_TRUE(stub_->GetStatus(&sc, {}, &status).ok());
  EXPECT_EQ(status.last_frame_age_s(), -1);
}

}  // namespace
}  // namespace visforce::tracking
