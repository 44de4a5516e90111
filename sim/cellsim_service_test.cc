#include "sim/cellsim_service.h"

#include <gmock/gmock.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <fstream>
#include <iostream>
#include <sstream>
#include <thread>

#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "libs/drivers/rsi/rsi_codec.h"
#include "libs/drivers/udp/udp_socket.h"
#include "libs/geometry/proto_conversions.h"
#include "libs/service_kit/client/captured_log.h"
#include "libs/service_kit/grpc_client_env.h"
#include "sim/devices/robot_controller.h"
#include "sim/scenario_loader.h"

namespace visforce::cellsim {
namespace {

using ::testing::HasSubstr;

Eigen::Isometry3d Pose(const v1::Pose& p) {
  auto X = geometry::FromProto(p, "pose");
  EXPECT_TRUE(X.ok()) << X.status();
  return X.value_or(Eigen::Isometry3d::Identity());
}

Eigen::Vector3d Vec(const v1::Vector3& v) {
  return Eigen::Vector3d(v.x(), v.y(), v.z());
}

class CellSimServiceTest : public ::testing::Test {
 protected:
  void SetUp() override {
    auto sink = drivers::udp::UdpSocket::Bind("127.0.0.1", 0);
    ASSERT_TRUE(sink.ok()) << sink.status();
    rsi_sink_ = std::make_unique<drivers::udp::UdpSocket>(*std::move(sink));
    StartRsiEcho();
    CellSimOptions options = DefaultOptions();
    options.set_rsi_target(
        absl::StrCat("127.0.0.1:", rsi_sink_->local_port()));
    options.set_netft_listen("127.0.0.1:0");
    options.set_natnet_listen("127.0.0.1:0");
    ASSERT_TRUE(ValidateOptions(options).ok());
    auto instance = Create(options, host_);
    ASSERT_TRUE(instance.ok()) << instance.status();
    instance_ = *std::move(instance);
    ASSERT_TRUE(host_.Start("127.0.0.1:0", "127.0.0.1:0").ok());
    stub_ = v1::CellSimService::NewStub(service_kit::CreateClientChannel(
        absl::StrCat("127.0.0.1:", host_.port())));
    auto scenario = sim::LoadScenarioFile(kDefaultScenarioPath);
    ASSERT_TRUE(scenario.ok()) << scenario.status();
    scenario_ = *scenario;
  }
  void TearDown() override {
    host_.Shutdown(absl::Seconds(2));
    stop_echo_ = true;
    if (echo_.joinable()) echo_.join();
  }

  // Plays visforce-motion: answers every RSI telegram in time (no
  // correction), so RSI only stops when told to.
  void StartRsiEcho() {
    echo_ = std::thread([this] {
      while (!stop_echo_) {
        auto d = rsi_sink_->Receive(absl::Milliseconds(20));
        if (!d.ok()) continue;
        auto state = drivers::rsi::DecodeRobotState(absl::string_view(
            reinterpret_cast<const char*>(d->data.data()), d->data.size()));
        if (!state.ok()) continue;
        drivers::rsi::SensorReply reply;
        reply.ipoc = state->ipoc;
        auto xml = drivers::rsi::EncodeSensorReply(reply);
        if (xml.ok()) rsi_sink_->SendTo(*xml, d->from).IgnoreError();
      }
    });
  }

  v1::SimStatus Status() {
    grpc::ClientContext c;
    v1::SimStatus s;
    EXPECT_TRUE(stub_->GetSimStatus(&c, {}, &s).ok());
    return s;
  }
  v1::GroundTruth Truth() {
    grpc::ClientContext c;
    v1::GroundTruth t;
    const grpc::Status s = stub_->GetGroundTruth(&c, {}, &t);
    EXPECT_TRUE(s.ok()) << s.error_message();
    return t;
  }

  std::unique_ptr<drivers::udp::UdpSocket> rsi_sink_;
  std::atomic<bool> stop_echo_{false};
  std::thread echo_;
  service_kit::ServiceHost host_{"cellsim"};
  std::unique_ptr<service_kit::ServiceInstance> instance_;
  std::unique_ptr<v1::CellSimService::Stub> stub_;
  sim::Scenario scenario_;
};

TEST_F(CellSimServiceTest, GroundTruthIsTheScenarioAndFkOfTheInitialJoints) {
  const v1::GroundTruth truth = Truth();
  const Eigen::Isometry3d X_world_base = Pose(scenario_.x_world_base());
  EXPECT_TRUE(Pose(truth.x_world_base()).isApprox(X_world_base, 1e-15));
  EXPECT_EQ(truth.x_world_base().position().x(),
            scenario_.x_world_base().position().x());
  EXPECT_EQ(truth.x_world_base().position().z(),
            scenario_.x_world_base().position().z());

  auto robot = sim::devices::RobotController::Create(scenario_.robot(), 1);
  ASSERT_TRUE(robot.ok());
  auto q0 = geometry::FromProto(scenario_.robot().initial_joints(), "q0");
  ASSERT_TRUE(q0.ok());
  auto frames = sim::GetFrames(scenario_);
  ASSERT_TRUE(frames.ok());
  // The KR C4 reports its nominal FK of the axes; the tool is really
  // elsewhere by the robot's absolute error (~1 mm), the workpiece in it
  // at the drawn grasp.
  const Eigen::Isometry3d X_reported = Pose(truth.x_base_tool_reported());
  EXPECT_TRUE(X_reported.isApprox(robot->X_base_tool(*q0), 1e-9));
  const Eigen::Isometry3d X_base_tool = Pose(truth.x_base_tool());
  const double miss =
      (X_base_tool.translation() - X_reported.translation()).norm();
  EXPECT_NEAR(truth.robot_position_error_m(), miss, 1e-9);
  EXPECT_GT(miss, 0.2e-3);
  EXPECT_LT(miss, 3e-3);
  EXPECT_GT(truth.robot_rotation_error_rad(), 0);
  const Eigen::Isometry3d X_tool_wp = Pose(truth.x_tool_workpiece());
  EXPECT_TRUE(X_tool_wp.isApprox(
      frames->X_tool_workpiece * Pose(truth.grasp_offset()), 1e-9));
  EXPECT_GT(Pose(truth.grasp_offset()).translation().norm(), 1e-4);
  const Eigen::Isometry3d expected = X_world_base * X_base_tool * X_tool_wp;
  const Eigen::Isometry3d got = Pose(truth.x_world_workpiece());
  EXPECT_LT((got.translation() - expected.translation()).norm(), 1e-6);
  EXPECT_LT(Eigen::AngleAxisd(got.linear() * expected.linear().transpose())
                .angle(),
            1e-6);
  // The tracker's bias at ee_body: tenths of a millimetre.
  const Eigen::Vector3d bias(truth.tracker_bias_eebody().x(),
                             truth.tracker_bias_eebody().y(),
                             truth.tracker_bias_eebody().z());
  EXPECT_GT(bias.norm(), 1e-5);
  EXPECT_LT(bias.norm(), 2e-3);
  EXPECT_EQ(truth.mount_holes_size(), scenario_.mount().holes_size());
  EXPECT_EQ(truth.workpiece_holes_size(), scenario_.workpiece().holes_size());
  EXPECT_EQ(truth.pins_size(), scenario_.mount().pins_size());
  ASSERT_EQ(truth.joints().positions_size(), 6);
}

TEST_F(CellSimServiceTest, SimTimeAdvancesAndRsiIsSent) {
  const v1::SimStatus first = Status();
  v1::SimStatus later = first;
  const absl::Time deadline = absl::Now() + absl::Seconds(5);
  while (absl::Now() < deadline &&
         (later.sim_time_s() < first.sim_time_s() + 0.2 ||
          later.rsi_packets_sent() == 0)) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
    later = Status();
  }
  EXPECT_GT(later.sim_time_s(), first.sim_time_s() + 0.2);
  EXPECT_GT(later.rsi_packets_sent(), 0u);
  // Over a full one-second window the factor is measured (reported, not
  // asserted: the machine may be loaded).
  std::this_thread::sleep_for(std::chrono::milliseconds(1100));
  later = Status();
  EXPECT_GT(later.real_time_factor(), 0);
  std::cout << "real-time factor " << later.real_time_factor() << " at sim t "
            << later.sim_time_s() << " s\n";
  EXPECT_THAT(later.netft_listen(), HasSubstr("127.0.0.1:"));
  EXPECT_NE(later.netft_listen(), "127.0.0.1:0");
}

TEST_F(CellSimServiceTest, PlaceProbePutsTheTipInTheMountHole) {
  const v1::GroundTruth truth = Truth();
  Eigen::Vector3d hole = Eigen::Vector3d::Constant(NAN);
  for (const auto& h : truth.mount_holes()) {
    if (h.name() == "hole_03") hole = Vec(h.position());
  }
  ASSERT_TRUE(hole.allFinite());
  grpc::ClientContext c;
  v1::PlaceProbeRequest request;
  request.set_hole("mount/hole_03");
  request.set_tremor_m(1e-4);
  v1::ProbeState state;
  ASSERT_TRUE(stub_->PlaceProbe(&c, request, &state).ok());
  EXPECT_EQ(state.state(), "in_hole");
  // The ball still settling into the hole: 5 sigma of tremor, decaying
  // with 0.2 s (sim/probe_motion.h), plus the sway.
  EXPECT_LT((Vec(state.p_world_tip()) - hole).norm(), 8 * 1e-4);
  EXPECT_GT((Vec(state.p_world_tip()) - hole).norm(), 0);

  grpc::ClientContext c2;
  request.set_hole("mount/hole_99");
  EXPECT_EQ(stub_->PlaceProbe(&c2, request, &state).error_code(),
            grpc::StatusCode::NOT_FOUND);

  grpc::ClientContext c3;
  ASSERT_TRUE(stub_->RemoveProbe(&c3, {}, &state).ok());
  EXPECT_EQ(state.state(), "away");
  EXPECT_GT((Vec(state.p_world_tip()) - hole).norm(), 10);
}

// Issue 12: {"path": "/etc/shadow"} read the file (as root) and echoed its
// first token. Now only the scenarios directory is read.
TEST_F(CellSimServiceTest, ScenarioPathsStayInTheScenariosDirectory) {
  v1::ScenarioSummary summary;
  for (const char* path : {"/etc/shadow", "../../../../etc/passwd"}) {
    grpc::ClientContext c;
    v1::LoadScenarioRequest request;
    request.set_path(path);
    const grpc::Status s = stub_->LoadScenario(&c, request, &summary);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << path;
    EXPECT_EQ(s.error_message(),
              std::string("path: \"") + path +
                  "\" is outside the scenarios directory " +
                  kDefaultScenariosDir + "; give the name of a file in it");
  }
  grpc::ClientContext c;
  v1::LoadScenarioRequest request;
  request.set_path("paper_default.textproto");
  const grpc::Status s = stub_->LoadScenario(&c, request, &summary);
  ASSERT_TRUE(s.ok()) << s.error_message();
  EXPECT_EQ(summary.name(), scenario_.name());
}

TEST_F(CellSimServiceTest, BadScenarioIsInvalidArgumentAndTheOldOneRuns) {
  grpc::ClientContext c;
  v1::LoadScenarioRequest request;
  request.set_text("name: \"broken\" workpiece { mass_kg: -2 }");
  v1::ScenarioSummary summary;
  const grpc::Status s = stub_->LoadScenario(&c, request, &summary);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_FALSE(s.error_message().empty());
  const v1::GroundTruth truth = Truth();
  EXPECT_TRUE(Pose(truth.x_world_base())
                  .isApprox(Pose(scenario_.x_world_base()), 1e-15));

  grpc::ClientContext c2;
  EXPECT_EQ(stub_->LoadScenario(&c2, {}, &summary).error_code(),
            grpc::StatusCode::INVALID_ARGUMENT);
}

// What a request makes the twin loop over, echo or keep is bounded; each
// refusal names the field and the bound.
TEST_F(CellSimServiceTest, UnboundedRequestsAreRefusedNamingTheLimit) {
  {
    grpc::ClientContext c;
    v1::LoadScenarioRequest request;
    request.set_text(std::string((1 << 20) + 1, ' '));
    v1::ScenarioSummary summary;
    const grpc::Status s = stub_->LoadScenario(&c, request, &summary);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_EQ(s.error_message(),
              "text: 1048577 bytes, at most 1048576 are accepted");
  }
  {
    grpc::ClientContext c;
    v1::PlaceProbeRequest request;
    request.set_hole(std::string(8000, 'h'));
    v1::ProbeState state;
    const grpc::Status s = stub_->PlaceProbe(&c, request, &state);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_THAT(s.error_message(), HasSubstr("...(8000 bytes)"));
    EXPECT_LT(s.error_message().size(), 200u);
  }
  {
    grpc::ClientContext c;
    v1::PivotProbeRequest request;
    request.mutable_period()->set_seconds(-4);
    v1::ProbeState state;
    const grpc::Status s = stub_->PivotProbe(&c, request, &state);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_THAT(s.error_message(),
                HasSubstr("period: -4 s is outside [0.5, 600]"));
  }
  v1::ScheduleFaultRequest loss;
  loss.mutable_fault()->set_kind(v1::FAULT_KIND_PACKET_LOSS);
  loss.mutable_fault()->set_target("natnet");
  loss.mutable_fault()->set_probability(0);
  loss.mutable_fault()->mutable_start_after()->set_seconds(3600);
  for (int i = 0; i < 64; ++i) {
    grpc::ClientContext c;
    v1::FaultSchedule schedule;
    ASSERT_TRUE(stub_->ScheduleFault(&c, loss, &schedule).ok()) << i;
  }
  grpc::ClientContext c;
  v1::FaultSchedule schedule;
  const grpc::Status s = stub_->ScheduleFault(&c, loss, &schedule);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_THAT(s.error_message(), HasSubstr("64 faults are scheduled"));
  grpc::ClientContext cc;
  ASSERT_TRUE(stub_->ClearFaults(&cc, {}, &schedule).ok());
}

TEST_F(CellSimServiceTest, LoadScenarioWithSeedRestarts) {
  std::ifstream in(kDefaultScenarioPath);
  std::stringstream text;
  text << in.rdbuf();
  grpc::ClientContext c;
  v1::LoadScenarioRequest request;
  request.set_text(text.str());
  request.set_seed(7);
  v1::ScenarioSummary summary;
  const grpc::Status s = stub_->LoadScenario(&c, request, &summary);
  ASSERT_TRUE(s.ok()) << s.error_message();
  EXPECT_EQ(summary.name(), scenario_.name());
  EXPECT_EQ(summary.hole_names_size(), scenario_.workpiece().holes_size());
  EXPECT_DOUBLE_EQ(summary.workpiece_mass_kg(),
                   scenario_.workpiece().mass_kg());
  EXPECT_LT(Status().sim_time_s(), 1.0);
}

TEST_F(CellSimServiceTest, FaultScheduleRoundTrip) {
  // Answered in time, RSI keeps running.
  std::this_thread::sleep_for(std::chrono::milliseconds(200));
  ASSERT_FALSE(Status().rsi_stopped());
  v1::FaultSchedule schedule;
  {
    grpc::ClientContext c;
    v1::ScheduleFaultRequest request;
    request.mutable_fault()->set_kind(v1::FAULT_KIND_PACKET_LOSS);
    request.mutable_fault()->set_target("profibus");
    request.mutable_fault()->set_probability(0.5);
    const grpc::Status s = stub_->ScheduleFault(&c, request, &schedule);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_THAT(s.error_message(), HasSubstr("\"rsi\" or \"natnet\""));
  }
  {
    // Packet loss on RSI: the controller counts the lost cycles late.
    const uint64_t late = Status().rsi_late_replies();
    grpc::ClientContext c;
    v1::ScheduleFaultRequest request;
    request.mutable_fault()->set_kind(v1::FAULT_KIND_PACKET_LOSS);
    request.mutable_fault()->set_target("rsi");
    request.mutable_fault()->set_probability(0.05);
    request.mutable_fault()->mutable_duration()->set_seconds(1);
    ASSERT_TRUE(stub_->ScheduleFault(&c, request, &schedule).ok());
    const absl::Time until = absl::Now() + absl::Seconds(5);
    while (absl::Now() < until && Status().rsi_late_replies() < late + 3) {
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    EXPECT_GE(Status().rsi_late_replies(), late + 3);
    grpc::ClientContext cc;
    ASSERT_TRUE(stub_->ClearFaults(&cc, {}, &schedule).ok());
  }
  {
    grpc::ClientContext c;
    v1::ScheduleFaultRequest request;
    EXPECT_EQ(stub_->ScheduleFault(&c, request, &schedule).error_code(),
              grpc::StatusCode::INVALID_ARGUMENT);
  }
  {
    grpc::ClientContext c;
    v1::ScheduleFaultRequest request;
    request.mutable_fault()->set_kind(v1::FAULT_KIND_ROBOT_STOP);
    request.mutable_fault()->mutable_duration()->set_nanos(20'000'000);
    const grpc::Status s = stub_->ScheduleFault(&c, request, &schedule);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_THAT(s.error_message(), HasSubstr("at least 1 s"));
  }
  {
    grpc::ClientContext c;
    v1::ScheduleFaultRequest request;
    request.mutable_fault()->set_kind(v1::FAULT_KIND_ROBOT_STOP);
    request.mutable_fault()->mutable_start_after()->set_nanos(50'000'000);
    ASSERT_TRUE(stub_->ScheduleFault(&c, request, &schedule).ok());
    ASSERT_EQ(schedule.faults_size(), 1);
    EXPECT_EQ(schedule.faults(0).kind(), v1::FAULT_KIND_ROBOT_STOP);
  }
  {
    grpc::ClientContext c;
    v1::ScheduleFaultRequest request;
    request.mutable_fault()->set_kind(v1::FAULT_KIND_TRACKER_DROPOUT);
    request.mutable_fault()->set_target("ee_body");
    request.mutable_fault()->mutable_duration()->set_seconds(60);
    ASSERT_TRUE(stub_->ScheduleFault(&c, request, &schedule).ok());
    EXPECT_EQ(schedule.faults_size(), 2);
  }
  // The robot stop takes effect after start_after.
  bool stopped = false;
  const absl::Time deadline = absl::Now() + absl::Seconds(5);
  while (absl::Now() < deadline && !stopped) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
    stopped = Status().rsi_stopped();
  }
  EXPECT_TRUE(stopped);
  grpc::ClientContext c;
  ASSERT_TRUE(stub_->ClearFaults(&c, {}, &schedule).ok());
  EXPECT_EQ(schedule.faults_size(), 0);
}

TEST_F(CellSimServiceTest, RestartRsiAfterAStop) {
  service_kit::client::CapturedLog log;
  v1::SimStatus status;
  {
    grpc::ClientContext c;
    const grpc::Status s = stub_->RestartRsi(&c, {}, &status);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
    EXPECT_THAT(s.error_message(), HasSubstr("RSI is running"));
  }
  {
    grpc::ClientContext c;
    v1::ScheduleFaultRequest request;
    request.mutable_fault()->set_kind(v1::FAULT_KIND_ROBOT_STOP);
    request.mutable_fault()->mutable_duration()->set_seconds(600);
    v1::FaultSchedule schedule;
    ASSERT_TRUE(stub_->ScheduleFault(&c, request, &schedule).ok());
  }
  const absl::Time deadline = absl::Now() + absl::Seconds(5);
  while (absl::Now() < deadline && !Status().rsi_stopped()) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  ASSERT_TRUE(Status().rsi_stopped());
  EXPECT_THAT(Status().rsi_stop_message(), HasSubstr("ROBOT_STOP"));
  // Logged once, with the reason (the scheduler looks every 20 ms).
  const absl::Time logged = absl::Now() + absl::Seconds(5);
  while (absl::Now() < logged && log.Count("RSI stopped") == 0) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  EXPECT_EQ(log.Count("RSI stopped"), 1);
  EXPECT_EQ(log.Count("ROBOT_STOP"), 1);
  const uint64_t sent = Status().rsi_packets_sent();
  grpc::ClientContext c;
  ASSERT_TRUE(stub_->RestartRsi(&c, {}, &status).ok());
  EXPECT_FALSE(status.rsi_stopped());
  EXPECT_EQ(status.rsi_stop_message(), "");
  // Telegrams flow again.
  const absl::Time again = absl::Now() + absl::Seconds(5);
  while (absl::Now() < again && Status().rsi_packets_sent() < sent + 10) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  EXPECT_GE(Status().rsi_packets_sent(), sent + 10);
  while (absl::Now() < again && log.Count("RSI restarted") == 0) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  EXPECT_EQ(log.Count("RSI restarted"), 1);
  EXPECT_EQ(log.Count("RSI stopped"), 1);
}

}  // namespace
}  // namespace visforce::cellsim
