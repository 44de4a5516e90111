// In-process: a host with a service that implements nothing yet, on port 0.
#include "libs/service_kit/service_host.h"

#include <chrono>
#include <thread>

#include <gmock/gmock.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include "grpc/health/v1/health.grpc.pb.h"
#include "libs/service_kit/client/http_get.h"
#include "libs/service_kit/client/reflection_client.h"
#include "libs/service_kit/grpc_client_env.h"
#include "visforce/v1/planning.grpc.pb.h"

namespace visforce::service_kit {
namespace {

using ::testing::Contains;
using ::testing::HasSubstr;

class EmptyPlanning : public visforce::v1::PlanningService::Service {};

class ServiceHostTest : public ::testing::Test {
 protected:
  void SetUp() override {
    host_.AddService(&planning_, visforce::v1::PlanningService::service_full_name(),
                     {{"/visforce.v1.PlanningService/PlanApproach",
                       "PlanApproach needs the KR210 trajectory planner"}});
    ASSERT_TRUE(host_.Start("127.0.0.1:0", "127.0.0.1:0").ok());
    channel_ = service_kit::CreateClientChannel("127.0.0.1:" +
                                                std::to_string(host_.port()));
  }
  void TearDown() override { host_.Shutdown(absl::Seconds(1)); }

  EmptyPlanning planning_;
  ServiceHost host_{"planning"};
  std::shared_ptr<grpc::Channel> channel_;
};

// A request over the host's limit never reaches a handler.
TEST(ServiceHostLimits, RequestOverTheMessageLimitIsResourceExhausted) {
  EmptyPlanning planning;
  ServiceHost host("planning");
  host.AddService(&planning,
                  visforce::v1::PlanningService::service_full_name());
  host.SetMaxReceiveMessageBytes(64 << 10);
  ASSERT_TRUE(host.Start("127.0.0.1:0", "127.0.0.1:0").ok());
  auto stub = visforce::v1::PlanningService::NewStub(
      CreateClientChannel("127.0.0.1:" + std::to_string(host.port())));
  auto call = [&](int points) {
    visforce::v1::RegisterPointSetsRequest request;
    for (int i = 0; i < points; ++i) {
      request.add_workpiece_points()->set_name(std::string(40, 'h'));
    }
    grpc::ClientContext context;
    visforce::v1::RegisterPointSetsResponse response;
    return stub->RegisterPointSets(&context, request, &response);
  };
  // Under the limit: the (empty) service answers UNIMPLEMENTED.
  EXPECT_EQ(call(100).error_code(), grpc::StatusCode::UNIMPLEMENTED);
  const grpc::Status big = call(5000);  // ~210 kB
  EXPECT_EQ(big.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED)
      << big.error_message();
  host.Shutdown(absl::Seconds(1));
}

TEST_F(ServiceHostTest, HealthServingForServerAndService) {
  auto stub = grpc::health::v1::Health::NewStub(channel_);
  for (const std::string name : {"", "visforce.v1.PlanningService"}) {
    grpc::ClientContext context;
    grpc::health::v1::HealthCheckRequest request;
    request.set_service(name);
    grpc::health::v1::HealthCheckResponse response;
    ASSERT_TRUE(stub->Check(&context, request, &response).ok()) << name;
    EXPECT_EQ(response.status(), grpc::health::v1::HealthCheckResponse::SERVING);
  }
  grpc::ClientContext context;
  grpc::health::v1::HealthCheckRequest request;
  request.set_service("visforce.v1.NoSuchService");
  grpc::health::v1::HealthCheckResponse response;
  EXPECT_EQ(stub->Check(&context, request, &response).error_code(),
            grpc::StatusCode::NOT_FOUND);
}

TEST_F(ServiceHostTest, ReflectionListsAndResolvesEveryService) {
  client::ReflectionClient reflection(channel_);
  auto services = reflection.ListServices();
  ASSERT_TRUE(services.ok()) << services.status();
  EXPECT_THAT(*services, Contains("grpc.health.v1.Health"));
  EXPECT_THAT(*services, Contains("visforce.v1.PlanningService"));
  EXPECT_THAT(*services, Contains("grpc.reflection.v1alpha.ServerReflection"));
  auto health = reflection.DescribeService("grpc.health.v1.Health");
  ASSERT_TRUE(health.ok()) << health.status();
  EXPECT_THAT(*health, Contains("Check(grpc.health.v1.HealthCheckRequest) "
                                "returns (grpc.health.v1.HealthCheckResponse)"));
  auto planning = reflection.DescribeService("visforce.v1.PlanningService");
  ASSERT_TRUE(planning.ok()) << planning.status();
  EXPECT_THAT(*planning,
              Contains("PlanApproach(visforce.v1.PlanApproachRequest) returns "
                       "(visforce.v1.ApproachPlan)"));
}

TEST_F(ServiceHostTest, UnimplementedSaysWhatIsMissingAndIsCounted) {
  auto stub = visforce::v1::PlanningService::NewStub(channel_);
  {
    grpc::ClientContext context;
    visforce::v1::ApproachPlan reply;
    const grpc::Status s =
        stub->PlanApproach(&context, visforce::v1::PlanApproachRequest(), &reply);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::UNIMPLEMENTED);
    EXPECT_EQ(s.error_message(), "PlanApproach needs the KR210 trajectory planner");
  }
  {
    // No registered reason: the generic message still names the method.
    grpc::ClientContext context;
    visforce::v1::TargetPose reply;
    const grpc::Status s = stub->ComputeTargetPose(
        &context, visforce::v1::ComputeTargetPoseRequest(), &reply);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::UNIMPLEMENTED);
    EXPECT_THAT(s.error_message(),
                HasSubstr("visforce.v1.PlanningService/ComputeTargetPose"));
  }
  auto body = client::HttpGet("127.0.0.1", host_.metrics_port(), "/metrics");
  ASSERT_TRUE(body.ok()) << body.status();
  EXPECT_THAT(*body, HasSubstr("visforce_planning_grpc_requests_total{code=\"UNIMPLEMENTED\","
                               "method=\"PlanApproach\",service=\"visforce.v1.PlanningService\"} 1"));
  EXPECT_THAT(*body, HasSubstr("visforce_planning_grpc_request_duration_seconds_count{"
                               "method=\"PlanApproach\",service=\"visforce.v1.PlanningService\"} 1"));
}

TEST_F(ServiceHostTest, SecondHostOnSamePortFails) {
  EmptyPlanning other;
  ServiceHost second("planning");
  second.AddService(&other, visforce::v1::PlanningService::service_full_name());
  const absl::Status s =
      second.Start("127.0.0.1:" + std::to_string(host_.port()), "127.0.0.1:0");
  EXPECT_EQ(s.code(), absl::StatusCode::kUnavailable);
  EXPECT_THAT(std::string(s.message()), HasSubstr("port in use"));
  const absl::Status m = second.Start(
      "127.0.0.1:0", "127.0.0.1:" + std::to_string(host_.metrics_port()));
  EXPECT_EQ(m.code(), absl::StatusCode::kUnavailable);
  EXPECT_THAT(std::string(m.message()), HasSubstr("metrics"));
}

TEST_F(ServiceHostTest, OnStartedRunsOnlyOnceBothPortsAreBound) {
  EmptyPlanning other;
  ServiceHost second("planning");
  second.AddService(&other, visforce::v1::PlanningService::service_full_name());
  int started = 0;
  second.OnStarted([&] { ++started; });
  const std::string taken = "127.0.0.1:" + std::to_string(host_.port());
  EXPECT_FALSE(second.Start(taken, "127.0.0.1:0").ok());
  EXPECT_FALSE(second
                   .Start("127.0.0.1:0", "127.0.0.1:" +
                                             std::to_string(
                                                 host_.metrics_port()))
                   .ok());
  EXPECT_EQ(started, 0);
  ASSERT_TRUE(second.Start("127.0.0.1:0", "127.0.0.1:0").ok());
  EXPECT_EQ(started, 1);
  second.Shutdown(absl::Seconds(1));
}

TEST_F(ServiceHostTest, ShutdownEndsHealthWatch) {
  auto stub = grpc::health::v1::Health::NewStub(channel_);
  grpc::ClientContext context;
  grpc::health::v1::HealthCheckRequest request;
  auto reader = stub->Watch(&context, request);
  grpc::health::v1::HealthCheckResponse response;
  ASSERT_TRUE(reader->Read(&response));
  EXPECT_EQ(response.status(), grpc::health::v1::HealthCheckResponse::SERVING);
  std::thread stopper([&] { host_.Shutdown(absl::Seconds(2)); });
  ASSERT_TRUE(reader->Read(&response));
  EXPECT_EQ(response.status(), grpc::health::v1::HealthCheckResponse::NOT_SERVING);
  EXPECT_FALSE(reader->Read(&response));
  stopper.join();
}

}  // namespace
}  // namespace visforce::service_kit
