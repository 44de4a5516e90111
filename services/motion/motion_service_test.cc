// visforce-motion's handlers in process, with the twin's KR C4 emulator
// (sim/wire KukaRsiEmulator: RSI over UDP every 4 ms, servo, stop after 10
// late replies) as the controller. The emulator's true axes are the truth.
#include "services/motion/motion_service.h"

#include <gmock/gmock.h>
#include <google/protobuf/util/time_util.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include <chrono>
#include <future>
#include <thread>

#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "absl/time/time.h"
#include "libs/geometry/proto_conversions.h"
#include "libs/service_kit/client/captured_log.h"
#include "libs/service_kit/grpc_client_env.h"
#include "sim/scenario_loader.h"
#include "sim/wire/kuka_rsi_emulator.h"

namespace visforce::motion {
namespace {

using ::testing::HasSubstr;

constexpr double kDeg = M_PI / 180;
// The scenario's robot.initial_joints.
constexpr std::array<double, 6> kInitial = {-0.2256025, -1.2373490, 2.0653887,
                                            -0.4356625, -0.8766134, 0.2894394};

// The robot of the shipped scenario (the paper's cell): KR210 at the
// initial joints, 1e-5 rad AIPos noise, 8 ms servo lag, 4 ms RSI, RSI stops
// after 10 late replies.
sim::RobotModel Model() {
  auto scenario = sim::LoadScenarioFile(
      VISFORCE_SOURCE_DIR "/sim/scenarios/paper_default.textproto");
  EXPECT_TRUE(scenario.ok()) << scenario.status();
  return scenario.ok() ? scenario->robot() : sim::RobotModel();
}

template <typename F>
bool WaitFor(F f, double seconds = 10) {
  const auto until = std::chrono::steady_clock::now() +
                     std::chrono::milliseconds(static_cast<int>(seconds * 1e3));
  while (std::chrono::steady_clock::now() < until) {
    if (f()) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  return f();
}

class MotionServiceTest : public ::testing::Test {
 protected:
  void SetUp() override {
    MotionOptions options = DefaultOptions();
    options.mutable_rsi()->set_listen("127.0.0.1:0");
    // No sensor or tracking in these tests (port 1 refuses at once); the
    // streams retry in the background.
    options.set_sensor_address("127.0.0.1:1");
    options.set_tracking_address("127.0.0.1:1");
    options.set_calibration_address("127.0.0.1:1");
    Configure(options);
    absl::StatusOr<ParsedOptions> parsed = ValidateOptions(options);
    ASSERT_TRUE(parsed.ok()) << parsed.status();
    auto instance = Create(options, *parsed, host_);
    ASSERT_TRUE(instance.ok()) << instance.status();
    instance_ = *std::move(instance);
    ASSERT_TRUE(host_.Start("127.0.0.1:0", "127.0.0.1:0").ok());
    stub_ = v1::MotionService::NewStub(service_kit::CreateClientChannel(
        absl::StrCat("127.0.0.1:", host_.port())));
    const std::string rsi = State().rsi().listen_address();
    const uint16_t port =
        static_cast<uint16_t>(std::stoi(rsi.substr(rsi.find(':') + 1)));
    sim::wire::KukaRsiEmulatorOptions o;
    o.target = *drivers::udp::Endpoint::Parse("127.0.0.1", port);
    o.bind_host = "127.0.0.1";
    auto controller = sim::devices::RobotController::Create(Model(), 3);
    ASSERT_TRUE(controller.ok()) << controller.status();
    auto emulator =
        sim::wire::KukaRsiEmulator::Start(o, *std::move(controller));
    ASSERT_TRUE(emulator.ok()) << emulator.status();
    kuka_ = *std::move(emulator);
    ASSERT_TRUE(
        WaitFor([&] { return State().mode() == v1::MOTION_MODE_IDLE; }));
  }
  virtual void Configure(MotionOptions&) {}
  void TearDown() override {
    host_.Shutdown(absl::Seconds(2));
    if (kuka_) kuka_->Stop();
  }

  v1::RobotState State() {
    grpc::ClientContext c;
    v1::RobotState s;
    EXPECT_TRUE(stub_->GetState(&c, {}, &s).ok());
    return s;
  }
  static v1::MoveJointsRequest Move(std::array<double, 6> q, double fraction) {
    v1::MoveJointsRequest r;
    for (double v : q) r.mutable_target()->add_positions(v);
    r.set_speed_fraction(fraction);
    return r;
  }
  // Runs MoveJoints on its own thread.
  std::future<std::pair<grpc::Status, v1::MoveResult>> MoveAsync(
      v1::MoveJointsRequest request) {
    return std::async(std::launch::async, [this, request] {
      grpc::ClientContext c;
      v1::MoveResult result;
      grpc::Status s = stub_->MoveJoints(&c, request, &result);
      return std::pair{s, result};
    });
  }

  service_kit::ServiceHost host_{"motion"};
  std::unique_ptr<service_kit::ServiceInstance> instance_;
  std::unique_ptr<v1::MotionService::Stub> stub_;
  std::unique_ptr<sim::wire::KukaRsiEmulator> kuka_;
};

TEST_F(MotionServiceTest, StopBrakesARunningMoveAndItsCallerIsTold) {
  std::array<double, 6> target = kInitial;
  target[0] += 20 * kDeg;
  auto move = MoveAsync(Move(target, 0.5));
  ASSERT_TRUE(WaitFor(
      [&] { return kuka_->robot().actual[0] > kInitial[0] + 2 * kDeg; }));
  // Meanwhile a second move is refused.
  {
    grpc::ClientContext c;
    v1::MoveResult r;
    const grpc::Status s = stub_->MoveJoints(&c, Move(kInitial, 0.1), &r);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
    EXPECT_THAT(s.error_message(), HasSubstr("still moving"));
  }
  grpc::ClientContext c;
  v1::StopRequest stop;
  stop.set_reason("operator at the fence");
  v1::StopResponse stopped;
  ASSERT_TRUE(stub_->Stop(&c, stop, &stopped).ok());
  EXPECT_EQ(stopped.state().mode(), v1::MOTION_MODE_IDLE);
  const auto [status, result] = move.get();
  EXPECT_EQ(status.error_code(), grpc::StatusCode::ABORTED);
  EXPECT_THAT(status.error_message(),
              HasSubstr("stopped: Stop requested: operator at the fence"));
  (void)result;  // not sent with an error status
  // At rest (after the servo lag, ~5 x 8 ms) short of the target; the robot
  // holds there.
  std::this_thread::sleep_for(std::chrono::milliseconds(100));
  const double rest = kuka_->robot().actual[0];
  EXPECT_LT(rest, target[0] - 1 * kDeg);
  std::this_thread::sleep_for(std::chrono::milliseconds(100));
  EXPECT_NEAR(kuka_->robot().actual[0], rest, 1e-6);
  EXPECT_TRUE(State().rsi().connected());
}

TEST_F(MotionServiceTest, ACallerThatGoesAwayStopsItsMove) {
  std::array<double, 6> target = kInitial;
  target[0] += 20 * kDeg;
  grpc::ClientContext c;
  c.set_deadline(std::chrono::system_clock::now() +
                 std::chrono::milliseconds(300));
  v1::MoveResult r;
  const grpc::Status s = stub_->MoveJoints(&c, Move(target, 0.5), &r);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::DEADLINE_EXCEEDED);
  // The service notices and brakes: the move ends short of the target.
  ASSERT_TRUE(WaitFor([&] { return State().move().result() == "failed"; }));
  EXPECT_THAT(State().move().message(),
              HasSubstr("the MoveJoints caller went away"));
  std::this_thread::sleep_for(std::chrono::milliseconds(100));
  EXPECT_LT(kuka_->robot().actual[0], target[0] - 1 * kDeg);
  EXPECT_GT(kuka_->robot().actual[0], kInitial[0] + 1 * kDeg);
}

TEST_F(MotionServiceTest, BadMovesAreRefusedWithTheReason) {
  grpc::ClientContext c1;
  v1::MoveJointsRequest five;
  for (int i = 0; i < 5; ++i) five.mutable_target()->add_positions(0);
  v1::MoveResult r;
  grpc::Status s = stub_->MoveJoints(&c1, five, &r);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(s.error_message(), HasSubstr("target"));

  std::array<double, 6> beyond = kInitial;
  beyond[1] = 0;  // A2 range is [-140, -5] deg
  grpc::ClientContext c2;
  s = stub_->MoveJoints(&c2, Move(beyond, 0.1), &r);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(s.error_message(), HasSubstr("target A2: 0.000 deg is outside"));

  grpc::ClientContext c3;
  s = stub_->MoveJoints(&c3, Move(kInitial, 2), &r);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(s.error_message(), HasSubstr("speed_fraction: 2"));
  // Nothing moved.
  for (int i = 0; i < 6; ++i) {
    EXPECT_NEAR(kuka_->robot().actual[i], kInitial[i], 1e-12);
  }
}

TEST_F(MotionServiceTest, ALostLinkFailsTheMoveAndSaysSo) {
  service_kit::client::CapturedLog log;
  std::array<double, 6> target = kInitial;
  target[5] += 30 * kDeg;
  auto move = MoveAsync(Move(target, 0.2));
  ASSERT_TRUE(WaitFor(
      [&] { return kuka_->robot().actual[5] > kInitial[5] + 1 * kDeg; }));
  kuka_->Stop();  // the controller goes silent
  const auto [status, result] = move.get();
  EXPECT_EQ(status.error_code(), grpc::StatusCode::ABORTED);
  EXPECT_THAT(status.error_message(), HasSubstr("RSI link lost: no telegram"));
  const v1::RobotState s = State();
  EXPECT_EQ(s.mode(), v1::MOTION_MODE_DISCONNECTED);
  EXPECT_FALSE(s.rsi().connected());
  EXPECT_THAT(s.last_fault(), HasSubstr("RSI link lost"));
  // Logged once each: the aborted move and the lost link.
  EXPECT_EQ(log.Count("did not complete"), 1);
  EXPECT_TRUE(
      WaitFor([&] { return log.Count("RSI: link lost, no telegram") == 1; }));
  grpc::ClientContext c;
  v1::MoveResult r;
  const grpc::Status again = stub_->MoveJoints(&c, Move(kInitial, 0.1), &r);
  EXPECT_EQ(again.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_THAT(again.error_message(), HasSubstr("RSI is not connected"));
}

// Issue 13: while the controller is stopped StreamState still says so
// (DISCONNECTED, at least every second), the stop and the restart are each
// logged once, and the stopped time is a new session, not missed cycles.
TEST_F(MotionServiceTest, AStoppedControllerIsReportedNotCountedAsMissed) {
  service_kit::client::CapturedLog log;
  ASSERT_TRUE(WaitFor([&] { return State().rsi().telegrams() > 20; }));
  const uint64_t missed = State().rsi().missed_cycles();
  kuka_->RequestStop("operator stop");
  ASSERT_TRUE(WaitFor([&] { return !State().rsi().connected(); }));
  {
    grpc::ClientContext c;
    auto reader = stub_->StreamState(&c, {});
    v1::RobotState s;
    for (int i = 0; i < 3; ++i) {  // ~1.5 s of silence
      ASSERT_TRUE(reader->Read(&s)) << i;
      EXPECT_EQ(s.mode(), v1::MOTION_MODE_DISCONNECTED);
    }
    c.TryCancel();
  }
  ASSERT_TRUE(WaitFor([&] { return log.Count("RSI: link lost") == 1; }));
  kuka_->RestartRsi();
  ASSERT_TRUE(WaitFor([&] { return State().mode() == v1::MOTION_MODE_IDLE; }));
  ASSERT_TRUE(WaitFor([&] { return log.Count("RSI: link back") == 1; }));
  const v1::RobotState after = State();
  EXPECT_EQ(after.rsi().sessions(), 2u);
  // 1.5 s stopped = ~375 cycles; not one of them missed.
  EXPECT_LE(after.rsi().missed_cycles(), missed + 2);
  EXPECT_EQ(log.Count("RSI: link lost"), 1);
}

TEST_F(MotionServiceTest, ASpeedFractionBelowOnePercentIsRefused) {
  grpc::ClientContext c;
  v1::MoveResult r;
  const grpc::Status s = stub_->MoveJoints(&c, Move(kInitial, 1e-300), &r);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(s.error_message(),
              HasSubstr("speed_fraction: 1e-300 is outside [0.01, 1]"));
}

TEST_F(MotionServiceTest, StateCarriesTheTelegramAndTheLinkCounters) {
  ASSERT_TRUE(WaitFor([&] { return State().rsi().telegrams() > 50; }));
  const v1::RobotState s = State();
  const auto truth = kuka_->robot();
  ASSERT_EQ(s.joints().positions_size(), 6);
  for (int i = 0; i < 6; ++i) {
    // One or two cycles apart, standing still: within the AIPos noise.
    EXPECT_NEAR(s.joints().positions(i), truth.actual[i], 5e-5);
    // ASPos travels with 1e-6 deg resolution (1.7e-8 rad).
    EXPECT_NEAR(s.setpoint_joints().positions(i), truth.commanded[i], 2e-8);
    EXPECT_NEAR(s.commanded_joints().positions(i), kInitial[i], 2e-8);
  }
  EXPECT_EQ(s.x_base_tool().parent_frame(), "base");
  EXPECT_NEAR(s.v_tool().linear().x(), 0, 1e-9);
  EXPECT_EQ(s.rsi().sessions(), 1u);
  EXPECT_EQ(s.rsi().parse_errors(), 0u);
  EXPECT_EQ(s.rsi().stop_replies(), 0u);
  EXPECT_THAT(s.rsi().controller_address(), HasSubstr("127.0.0.1:"));
  EXPECT_GT(s.rsi().max_turnaround_s(), 0);
  // When that longest reply's telegram came: during this test's run.
  ASSERT_TRUE(s.rsi().has_max_turnaround_time());
  const absl::Time at = absl::FromUnixNanos(
      google::protobuf::util::TimeUtil::TimestampToNanoseconds(
          s.rsi().max_turnaround_time()));
  EXPECT_LE(at, absl::Now());
  EXPECT_GE(at, absl::Now() - absl::Minutes(5));
  EXPECT_GE(s.rsi().last_telegram_age_s(), 0);
}

// The fixture's motion keeps the default X_flange_tool (identity) while
// the twin's controller reports RIst with the scenario's $TOOL (0.32 m
// along flange x, Ry 90 deg): the live check must catch it.
TEST_F(MotionServiceTest, AWrongToolIsRefusedBeforeAnythingMoves) {
  ASSERT_TRUE(WaitFor([&] { return State().tool_check().checked(); }));
  const v1::RobotState s = State();
  EXPECT_FALSE(s.tool_check().ok());
  // The tool origin is 0.32 m from the flange: that far apart.
  EXPECT_NEAR(s.tool_check().position_error_m(), 0.32, 0.001);
  EXPECT_EQ(s.x_flange_tool().position().x(), 0);
  v1::MoveLinearRequest request;
  *request.mutable_x_base_tool_target() = s.x_base_tool();
  request.mutable_x_base_tool_target()->mutable_position()->set_z(
      s.x_base_tool().position().z() + 0.01);
  grpc::ClientContext c;
  v1::MoveResult r;
  const grpc::Status refused = stub_->MoveLinear(&c, request, &r);
  EXPECT_EQ(refused.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_THAT(refused.error_message(),
              HasSubstr("tool mismatch: motion's FK(AIPos)·X_flange_tool is"));
  EXPECT_THAT(refused.error_message(), HasSubstr("controller reports RIst"));
  // The twin's truth: not an axis moved.
  for (int i = 0; i < 6; ++i) {
    EXPECT_NEAR(kuka_->robot().actual[i], kInitial[i], 1e-12);
  }
}

class MotionServiceScenarioToolTest : public MotionServiceTest {
 protected:
  void Configure(MotionOptions& options) override {
    *options.mutable_x_flange_tool() = Model().x_flange_tool();
  }
};

// With motion's tool equal to the controller's the check passes.
TEST_F(MotionServiceScenarioToolTest,
       TheRightToolPassesAndBadRequestsAreNamed) {
  ASSERT_TRUE(WaitFor([&] { return State().tool_check().checked(); }));
  const v1::RobotState start = State();
  EXPECT_TRUE(start.tool_check().ok());
  EXPECT_LT(start.tool_check().position_error_m(), 2e-4);
  EXPECT_LT(start.tool_check().angle_error_rad(), 1e-4);
  EXPECT_NEAR(start.x_flange_tool().position().x(), 0.32, 1e-12);
  v1::MoveResult r;
  // Bad requests get their codes.
  grpc::ClientContext c2;
  const grpc::Status missing = stub_->MoveLinear(&c2, {}, &r);
  EXPECT_EQ(missing.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(missing.error_message(), HasSubstr("X_base_tool_target"));
  v1::ExecuteTrajectoryRequest one;
  one.mutable_trajectory()->add_points();
  grpc::ClientContext c3;
  const grpc::Status short_trajectory = stub_->ExecuteTrajectory(&c3, one, &r);
  EXPECT_EQ(short_trajectory.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(short_trajectory.error_message(),
              HasSubstr("trajectory.points: 1 given"));
}

// A 20 mm line through the service on the twin's KR C4 (the tool pose the
// controller reports, RIst, is the judge).
TEST_F(MotionServiceScenarioToolTest, MoveLinearArrivesOnTheLine) {
  ASSERT_TRUE(WaitFor([&] { return State().tool_check().ok(); }));
  const v1::RobotState start = State();
  v1::MoveLinearRequest request;
  *request.mutable_x_base_tool_target() = start.x_base_tool();
  const double z0 = start.x_base_tool().position().z();
  request.mutable_x_base_tool_target()->mutable_position()->set_z(z0 + 0.02);
  request.set_max_linear_speed_mps(0.1);
  grpc::ClientContext c;
  v1::MoveResult r;
  const grpc::Status moved = stub_->MoveLinear(&c, request, &r);
  ASSERT_TRUE(moved.ok()) << moved.error_message();
  const v1::Pose& end = r.final_state().x_base_tool();
  EXPECT_NEAR(end.position().z(), z0 + 0.02, 0.2e-3);
  EXPECT_NEAR(end.position().x(), start.x_base_tool().position().x(), 0.2e-3);
  EXPECT_NEAR(end.position().y(), start.x_base_tool().position().y(), 0.2e-3);
  // 20 mm at 0.1 m/s: 0.2 s + the 0.4 s ramp, and the settling.
  EXPECT_GT(r.duration_s(), 0.5);
  // Faster than the service allows: refused, naming the field.
  request.set_max_linear_speed_mps(5);
  grpc::ClientContext c2;
  const grpc::Status fast = stub_->MoveLinear(&c2, request, &r);
  EXPECT_EQ(fast.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(fast.error_message(), HasSubstr("max_linear_speed_mps: 5"));
}

TEST_F(MotionServiceScenarioToolTest,
       BadApproachesAreRefusedBeforeAnythingMoves) {
  ASSERT_TRUE(WaitFor([&] { return State().tool_check().ok(); }));
  const auto approach = [&](const v1::ApproachRequest& request) {
    grpc::ClientContext c;
    auto reader = stub_->Approach(&c, request);
    v1::ApproachEvent e;
    EXPECT_FALSE(reader->Read(&e));
    return reader->Finish();
  };
  v1::ApproachRequest request;
  grpc::Status s = approach(request);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(s.error_message(), HasSubstr("X_base_tool_target: required"));
  *request.mutable_x_base_tool_target() = State().x_base_tool();
  request.set_guidance_body("probe_body");
  s = approach(request);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(s.error_message(), HasSubstr("motion follows \"ee_body\""));
  request.clear_guidance_body();
  request.mutable_max_tracking_gap()->set_seconds(-1);
  s = approach(request);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(s.error_message(), HasSubstr("max_tracking_gap"));
  request.clear_max_tracking_gap();
  request.mutable_contact_step_back()->set_nanos(200'000'000);  // 0.2 s
  s = approach(request);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(s.error_message(), HasSubstr("contact_step_back"));
  request.clear_contact_step_back();
  // No calibration service in this test: no hand-eye to close the loop.
  s = approach(request);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::UNAVAILABLE);
  EXPECT_THAT(s.error_message(),
              HasSubstr("calibration at 127.0.0.1:1: GetCalibration failed"));
  for (int i = 0; i < 6; ++i) {
    EXPECT_NEAR(kuka_->robot().actual[i], kInitial[i], 1e-12);
  }
}

TEST_F(MotionServiceScenarioToolTest, BadInsertsAreRefusedBeforeAnythingMoves) {
  const auto insert = [&](const v1::InsertRequest& request) {
    grpc::ClientContext c;
    auto reader = stub_->Insert(&c, request);
    v1::InsertEvent e;
    EXPECT_FALSE(reader->Read(&e));
    return reader->Finish();
  };
  v1::InsertRequest request;
  grpc::Status s = insert(request);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(s.error_message(), HasSubstr("seat_depth_m: 0; required"));
  request.set_seat_depth_m(0.02);
  request.mutable_insertion_axis_tool()->set_x(1);
  s = insert(request);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(s.error_message(), HasSubstr("insertion_axis_tool: only +z"));
  request.clear_insertion_axis_tool();
  // The pins' geometry, judged before sensor is asked for the payload.
  request.set_shank_length_m(-0.015);
  s = insert(request);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(s.error_message(), HasSubstr("shank_length_m must be >= 0"));
  request.clear_shank_length_m();
  request.set_lead_in_length_m(-0.011);
  s = insert(request);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(s.error_message(), HasSubstr("lead_in_length_m"));
  request.clear_lead_in_length_m();
  request.set_lead_in_half_angle_rad(1.6);
  s = insert(request);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(s.error_message(),
              HasSubstr("lead_in_half_angle_rad: 1.6 rad; a cone's"));
  request.clear_lead_in_half_angle_rad();
  // No sensor in this test: no payload model to compensate gravity with.
  s = insert(request);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::UNAVAILABLE);
  EXPECT_THAT(s.error_message(),
              HasSubstr("sensor at 127.0.0.1:1: GetPayload failed"));
  for (int i = 0; i < 6; ++i) {
    EXPECT_NEAR(kuka_->robot().actual[i], kInitial[i], 1e-12);
  }
}

}  // namespace
}  // namespace visforce::motion
