// The tracking service in-process on port 0 against a fake Motive speaking
// NatNet 4.1 over loopback UDP (encoded with our codec's encoder; the codec
// itself is tested against hand-written packets in libs/drivers).
#include "services/tracking/tracking_service.h"

#include <atomic>
#include <random>
#include <thread>

#include <gmock/gmock.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include "libs/drivers/natnet/natnet_codec.h"
#include "libs/drivers/udp/udp_socket.h"
#include "libs/geometry/proto_conversions.h"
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
}

}  // namespace
}  // namespace visforce::tracking
