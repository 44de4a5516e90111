// The sensor service in-process on port 0 against a fake Net F/T answering
// RDT on loopback (records built with our codec, which is tested against
// hand-written packets in libs/drivers).
#include "services/sensor/sensor_service.h"

#include <gmock/gmock.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include <atomic>
#include <functional>
#include <random>
#include <thread>

#include "absl/strings/match.h"
#include "libs/drivers/netft/rdt_codec.h"
#include "libs/drivers/udp/udp_socket.h"
#include "libs/geometry/proto_conversions.h"
#include "libs/service_kit/client/http_get.h"
#include "libs/service_kit/clock.h"

namespace visforce::sensor {
namespace {

using ::testing::HasSubstr;
namespace netft = drivers::netft;
namespace udp = drivers::udp;

// Streams a constant wrench plus seeded noise (0.1 N, 0.005 N·m) at ~1 kHz
// after a start request; `shaking` adds a 5 N swing.
class FakeNetFt {
 public:
  FakeNetFt() { thread_ = std::thread([this] { Run(); }); }
  ~FakeNetFt() {
    stop_ = true;
    thread_.join();
  }
  uint16_t port() const { return socket_.local().port; }
  std::atomic<bool> shaking{false};
  // False: the box goes silent (a pulled cable).
  std::atomic<bool> streaming{true};
  const Eigen::Vector3d force{2.0, -1.0, -294.0};
  const Eigen::Vector3d torque{0.3, 0.1, -0.05};

 private:
  void Run() {
    std::mt19937 rng(5);
    std::normal_distribution<double> nf(0, 0.1), nt(0, 0.005);
    std::optional<udp::Endpoint> client;
    uint32_t sequence = 0;
    while (!stop_) {
      auto d = socket_.Receive(client ? absl::Milliseconds(1)
                                      : absl::Milliseconds(20));
      if (d.ok()) {
        auto request = netft::DecodeRequest(d->data);
        if (request.ok() &&
            request->command == netft::RdtCommand::kStartRealtime) {
          client = d->from;
        }
      }
      if (!client || !streaming) continue;
      netft::Wrench w;
      w.F_sensor = force + Eigen::Vector3d(nf(rng), nf(rng), nf(rng));
      if (shaking) w.F_sensor.z() += 5.0 * ((sequence / 20) % 2 ? 1 : -1);
      w.T_sensor = torque + Eigen::Vector3d(nt(rng), nt(rng), nt(rng));
      netft::RdtRecord r;
      r.rdt_sequence = ++sequence;
      r.ft_sequence = sequence;
      r.counts = *netft::ToCounts(w, netft::CountsConversion{});
      (void)socket_.SendTo(absl::MakeConstSpan(netft::EncodeRecord(r)),
                           *client);
    }
  }
  udp::UdpSocket socket_ = *udp::UdpSocket::Bind("127.0.0.1", 0);
  std::atomic<bool> stop_{false};
  std::thread thread_;
};

class SensorServiceTest : public ::testing::Test {
 protected:
  void Start(uint16_t sensor_port) {
    SensorOptions options = DefaultOptions();
    options.mutable_netft()->set_address("127.0.0.1:" +
                                         std::to_string(sensor_port));
    ASSERT_TRUE(ValidateOptions(options).ok());
    auto instance = Create(options, host_);
    ASSERT_TRUE(instance.ok()) << instance.status();
    instance_ = std::move(*instance);
    ASSERT_TRUE(host_.Start("127.0.0.1:0", "127.0.0.1:0").ok());
    stub_ = v1::SensorService::NewStub(grpc::CreateChannel(
        "127.0.0.1:" + std::to_string(host_.port()),
        grpc::InsecureChannelCredentials()));
  }
  void TearDown() override { host_.Shutdown(absl::Seconds(2)); }

  service_kit::ServiceHost host_{"sensor"};
  std::unique_ptr<service_kit::ServiceInstance> instance_;
  std::unique_ptr<v1::SensorService::Stub> stub_;
};

TEST_F(SensorServiceTest, GetWrenchAveragesTareRemovesBiasStreamDelivers) {
  FakeNetFt box;
  Start(box.port());
  {
    grpc::ClientContext context;
    v1::GetWrenchRequest request;
    request.mutable_window()->set_nanos(200000000);
    v1::GetWrenchResponse response;
    const grpc::Status s = stub_->GetWrench(&context, request, &response);
    ASSERT_TRUE(s.ok()) << s.error_message();
    auto w = geometry::FromProto(response.mean().f_sensor(), "F", "sensor");
    ASSERT_TRUE(w.ok()) << w.status();
    ASSERT_GE(response.samples(), 20u);
    // 0.1 N noise over >= 20 samples: the mean is within 0.1 N (> 4 sigma).
    EXPECT_LT((w->force - box.force).norm(), 0.1);
    EXPECT_LT((w->torque - box.torque).norm(), 0.005);
    EXPECT_NEAR(response.force_stddev_n().x(), 0.1, 0.05);
  }
  {
    grpc::ClientContext context;
    v1::TareRequest request;
    request.mutable_window()->set_nanos(200000000);
    v1::TareResponse response;
    ASSERT_TRUE(stub_->Tare(&context, request, &response).ok());
    EXPECT_NEAR(response.bias().force().z(), -294.0, 0.1);
  }
  {
    // Starts live: the service holds samples of the last 2 s (GetWrench
    // and Tare above took 0.4 s of them), none of which may come first.
    grpc::ClientContext context;
    v1::StreamWrenchRequest request;
    const double called_s = service_kit::MonotonicSeconds();
    auto reader = stub_->StreamWrench(&context, request);
    v1::WrenchSample sample;
    uint64_t last = 0;
    for (int i = 0; i < 50; ++i) {
      ASSERT_TRUE(reader->Read(&sample));
      if (i == 0) EXPECT_GE(sample.time().receive_monotonic_s(), called_s);
      EXPECT_GT(sample.time().source_sequence(), last);
      last = sample.time().source_sequence();
      // Tared: only noise is left (5 sigma).
      EXPECT_LT(std::abs(sample.f_sensor().force().z()), 0.5);
      EXPECT_EQ(sample.f_sensor().frame(), "sensor");
    }
    context.TryCancel();
  }
  {
    // With history: the kept samples first, oldest more than 0.3 s old.
    grpc::ClientContext context;
    v1::StreamWrenchRequest request;
    request.set_include_history(true);
    const double called_s = service_kit::MonotonicSeconds();
    auto reader = stub_->StreamWrench(&context, request);
    v1::WrenchSample sample;
    ASSERT_TRUE(reader->Read(&sample));
    EXPECT_LT(sample.time().receive_monotonic_s(), called_s - 0.3);
    context.TryCancel();
  }
  grpc::ClientContext context;
  v1::SensorStatus status;
  ASSERT_TRUE(stub_->GetStatus(&context, {}, &status).ok());
  EXPECT_TRUE(status.connected());
  EXPECT_GT(status.samples_received(), 100u);
  EXPECT_EQ(status.samples_lost(), 0u);
  EXPECT_EQ(status.counts_per_force(), 1e6);
}

TEST_F(SensorServiceTest, TareRefusesAMovingSensorAndPayloadNeedsOrientations) {
  FakeNetFt box;
  Start(box.port());
  box.shaking = true;
  {
    grpc::ClientContext context;
    v1::TareRequest request;
    request.mutable_window()->set_nanos(200000000);
    v1::TareResponse response;
    const grpc::Status s = stub_->Tare(&context, request, &response);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
    EXPECT_THAT(s.error_message(), HasSubstr("not still"));
  }
  {
    grpc::ClientContext context;
    v1::PayloadModel response;
    EXPECT_EQ(stub_->GetPayload(&context, {}, &response).error_code(),
              grpc::StatusCode::NOT_FOUND);
  }
  {
    // Two poses only: refused, naming the field.
    grpc::ClientContext context;
    v1::IdentifyPayloadRequest request;
    for (int i = 0; i < 2; ++i) {
      auto* s = request.add_samples();
      *s->mutable_r_gravity_sensor() =
          geometry::ToProto(Eigen::Quaterniond::Identity());
      *s->mutable_f_sensor() = geometry::ToProto(geometry::Wrench{}, "sensor");
    }
    v1::IdentifyPayloadResponse response;
    const grpc::Status s = stub_->IdentifyPayload(&context, request, &response);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_THAT(s.error_message(), HasSubstr("at least 3"));
  }
  {
    // Three poses of a 30 kg load, exact: fitted and applied.
    grpc::ClientContext context;
    v1::IdentifyPayloadRequest request;
    request.set_apply(true);
    const Eigen::Vector3d com(0, 0, 0.1);
    for (const auto& R :
         {Eigen::Quaterniond::Identity(),
          Eigen::Quaterniond(Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitX())),
          Eigen::Quaterniond(Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitY()))}) {
      const Eigen::Vector3d weight = 30.0 * (R.conjugate() * Eigen::Vector3d(0, 0, -9.80665));
      auto* s = request.add_samples();
      *s->mutable_r_gravity_sensor() = geometry::ToProto(R);
      *s->mutable_f_sensor() =
          geometry::ToProto(geometry::Wrench{weight, com.cross(weight)}, "sensor");
    }
    v1::IdentifyPayloadResponse response;
    const grpc::Status s = stub_->IdentifyPayload(&context, request, &response);
    ASSERT_TRUE(s.ok()) << s.error_message();
    EXPECT_NEAR(response.payload().mass_kg(), 30.0, 1e-9);
    EXPECT_NEAR(response.payload().p_sensor_com().z(), 0.1, 1e-9);
  }
  grpc::ClientContext context;
  v1::PayloadModel payload;
  ASSERT_TRUE(stub_->GetPayload(&context, {}, &payload).ok());
  EXPECT_NEAR(payload.mass_kg(), 30.0, 1e-9);
  grpc::ClientContext sp;
  v1::SetPayloadRequest bad;
  bad.mutable_payload()->set_mass_kg(-1);
  v1::PayloadModel out;
  const grpc::Status s = stub_->SetPayload(&sp, bad, &out);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(s.error_message(), HasSubstr("payload.mass_kg"));
}

// Physical ranges of a payload, window bounds and the sample limit: each
// refusal names the field (and the bound).
TEST_F(SensorServiceTest, MeaninglessRequestsAreRefusedNamingTheField) {
  udp::UdpSocket silent = *udp::UdpSocket::Bind("127.0.0.1", 0);
  Start(silent.local().port);
  auto set_payload = [&](double mass, const Eigen::Vector3d& com) {
    grpc::ClientContext context;
    v1::SetPayloadRequest request;
    request.mutable_payload()->set_mass_kg(mass);
    *request.mutable_payload()->mutable_p_sensor_com() = geometry::ToProto(com);
    v1::PayloadModel out;
    return stub_->SetPayload(&context, request, &out);
  };
  {
    const grpc::Status s = set_payload(1e-300, Eigen::Vector3d(0, 0, 0.1));
    EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_THAT(s.error_message(),
                HasSubstr("payload.mass_kg: 1e-300 kg is outside [0.01, 180]"));
  }
  {
    const grpc::Status s = set_payload(30, Eigen::Vector3d(0, 0, 1e308));
    EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_THAT(s.error_message(), HasSubstr("payload.p_sensor_com: 1e+308 m"));
  }
  EXPECT_TRUE(set_payload(30, Eigen::Vector3d(0, 0, 0.1)).ok());
  {
    grpc::ClientContext context;
    v1::GetWrenchRequest request;
    request.mutable_window()->set_seconds(-1);
    v1::GetWrenchResponse response;
    const grpc::Status s = stub_->GetWrench(&context, request, &response);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_THAT(s.error_message(),
                HasSubstr("window: -1 s is outside [0.01, 2]"));
  }
  {
    grpc::ClientContext context;
    v1::TareRequest request;
    request.mutable_window()->set_seconds(3);
    v1::TareResponse response;
    const grpc::Status s = stub_->Tare(&context, request, &response);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_THAT(s.error_message(), HasSubstr("window: 3 s is outside"));
  }
  {
    grpc::ClientContext context;
    v1::IdentifyPayloadRequest request;
    for (int i = 0; i < 1001; ++i) request.add_samples();
    v1::IdentifyPayloadResponse response;
    const grpc::Status s = stub_->IdentifyPayload(&context, request, &response);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_EQ(s.error_message(),
              "samples: 1001 given, at most 1000 are accepted");
  }
  // Readings of a 300 kg load (beyond the sensor's rating) and of 1e299
  // kg: a "fit" that is no payload on this sensor, refused, not applied.
  for (const double mass : {300.0, 1e299}) {
    grpc::ClientContext context;
    v1::IdentifyPayloadRequest request;
    request.set_apply(true);
    for (const auto& R : {Eigen::Quaterniond::Identity(),
                          Eigen::Quaterniond(Eigen::AngleAxisd(
                              M_PI / 2, Eigen::Vector3d::UnitX())),
                          Eigen::Quaterniond(Eigen::AngleAxisd(
                              M_PI / 2, Eigen::Vector3d::UnitY()))}) {
      const Eigen::Vector3d weight =
          mass * (R.conjugate() * Eigen::Vector3d(0, 0, -9.80665));
      const Eigen::Vector3d com(0, 0, 0.1);
      auto* sample = request.add_samples();
      *sample->mutable_r_gravity_sensor() = geometry::ToProto(R);
      *sample->mutable_f_sensor() = geometry::ToProto(
          geometry::Wrench{weight, com.cross(weight)}, "sensor");
    }
    v1::IdentifyPayloadResponse response;
    const grpc::Status s = stub_->IdentifyPayload(&context, request, &response);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::FAILED_PRECONDITION) << mass;
    if (mass == 300.0) {
      EXPECT_THAT(s.error_message(),
                  HasSubstr("fitted payload.mass_kg: 300 kg is outside"));
    }
    grpc::ClientContext get;
    v1::PayloadModel kept;
    ASSERT_TRUE(stub_->GetPayload(&get, {}, &kept).ok());
    EXPECT_EQ(kept.mass_kg(), 30);  // the one set above, untouched
  }
}

// The gauge follows the device; ages are of the newest sample (-1 before).
TEST_F(SensorServiceTest, DeviceConnectedGaugeFollowsTheSensor) {
  FakeNetFt sensor;
  Start(sensor.port());
  auto gauge = [&] {
    auto body = service_kit::client::HttpGet("127.0.0.1", host_.metrics_port(),
                                             "/metrics");
    return body.ok() &&
           absl::StrContains(*body, "\nvisforce_sensor_device_connected 1\n");
  };
  auto wait_for = [](const std::function<bool()>& f) {
    for (int i = 0; i < 500; ++i) {
      if (f()) return true;
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    return false;
  };
  EXPECT_TRUE(wait_for(gauge));
  sensor.streaming = false;
  EXPECT_TRUE(wait_for([&] { return !gauge(); }));
  grpc::ClientContext context;
  v1::SensorStatus status;
  ASSERT_TRUE(stub_->GetStatus(&context, {}, &status).ok());
  EXPECT_FALSE(status.connected());
  EXPECT_GT(status.last_sample_age_s(), 0.09);
  EXPECT_LT(status.last_sample_age_s(), 10);
  sensor.streaming = true;  // the RDT client re-requests a stalled stream
  EXPECT_TRUE(wait_for(gauge));
}

TEST_F(SensorServiceTest, NoSensorIsUnavailable) {
  udp::UdpSocket silent = *udp::UdpSocket::Bind("127.0.0.1", 0);
  Start(silent.local().port);
  grpc::ClientContext context;
  v1::GetWrenchRequest request;
  v1::GetWrenchResponse response;
  const grpc::Status s = stub_->GetWrench(&context, request, &response);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::UNAVAILABLE);
  EXPECT_THAT(s.error_message(), HasSubstr("no F/T sample"));
  grpc::ClientContext sc;
  v1::SensorStatus status;
  ASSERT_TRUE(stub_->GetStatus(&sc, {}, &status).ok());
  EXPECT_EQ(status.last_sample_age_s(), -1);  // read 1e9 s before
}

}  // namespace
}  // namespace visforce::sensor
