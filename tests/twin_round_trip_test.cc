// The services against the cell twin, all as real processes on loopback:
// tracking (NatNet) and sensor (RDT) read what visforce-cellsim sends, and
// their values match the twin's ground truth within the scenario's noise;
// motion (RSI) reads the twin's robot and moves it.
#include <signal.h>

#include <chrono>
#include <future>
#include <string>
#include <thread>

#include <gmock/gmock.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_replace.h"
#include "libs/geometry/proto_conversions.h"
#include "libs/service_kit/client/http_get.h"
#include "libs/service_kit/grpc_client_env.h"
#include "tests/subprocess.h"
#include "tests/twin_processes.h"
#include "visforce/v1/cellsim.grpc.pb.h"
#include "visforce/v1/motion.grpc.pb.h"
#include "visforce/v1/sensor.grpc.pb.h"
#include "visforce/v1/tracking.grpc.pb.h"

namespace visforce::testing {
namespace {

TEST(TwinRoundTrip, TrackingAndSensorMatchTheTwinsTruth) {
  const std::string natnet = absl::StrCat(FreeUdpPort());
  const std::string netft = absl::StrCat(FreeUdpPort());
  const std::string rsi = absl::StrCat(FreeUdpPort());
  // The shipped loopback configs, with the device ports moved so this test
  // can run beside others.
  Running cellsim = StartService(
      "cellsim",
      absl::StrReplaceAll(LocalConfig("cellsim"),
                          {{"127.0.0.1:49152", "127.0.0.1:" + rsi},
                           {"127.0.0.1:49153", "127.0.0.1:" + netft},
                           {"127.0.0.1:1510", "127.0.0.1:" + natnet}}));
  ASSERT_NE(cellsim.channel, nullptr);
  Running tracking = StartService(
      "tracking", absl::StrReplaceAll(LocalConfig("tracking"),
                                      {{"command_port: 1510",
                                        "command_port: " + natnet}}));
  ASSERT_NE(tracking.channel, nullptr);
  Running sensor = StartService(
      "sensor", absl::StrReplaceAll(LocalConfig("sensor"),
                                    {{"127.0.0.1:49153", "127.0.0.1:" + netft}}));
  ASSERT_NE(sensor.channel, nullptr);

  auto twin = v1::CellSimService::NewStub(cellsim.channel);
  auto tracker = v1::TrackingService::NewStub(tracking.channel);
  auto ft = v1::SensorService::NewStub(sensor.channel);

  ASSERT_TRUE(TrackingSees(tracking, "ee_body"))
      << "tracking never saw ee_body from the twin";

  // The robot holds still (nobody answers its RSI), so the truth is fixed.
  grpc::ClientContext tc;
  v1::GroundTruth truth;
  ASSERT_TRUE(twin->GetGroundTruth(&tc, {}, &truth).ok());
  auto X_truth = geometry::FromProto(truth.x_world_eebody(), "truth");
  ASSERT_TRUE(X_truth.ok()) << X_truth.status();

  grpc::ClientContext pc;
  v1::GetPoseRequest pose_request;
  pose_request.set_body("ee_body");
  pose_request.mutable_window()->set_nanos(500000000);
  pose_request.set_min_samples(40);
  // Single frames scatter ~0.3 mm and ~7 mrad with 0.74 mm depth noise.
  pose_request.set_max_position_stddev_m(0.002);
  pose_request.set_max_rotation_stddev_rad(0.03);
  v1::GetPoseResponse pose;
  const grpc::Status ps = tracker->GetPose(&pc, pose_request, &pose);
  ASSERT_TRUE(ps.ok()) << ps.error_message();
  auto X_measured =
      geometry::FromProto(pose.x_world_body(), "measured", "world", "ee_body");
  ASSERT_TRUE(X_measured.ok()) << X_measured.status();
  // Averaged over >= 40 frames the white noise is gone, the tracker's bias
  // (the twin's truth, a few tenths of a mm) is not, and the correlated
  // noise leaves ~0.13 mm (1 sd, along depth): on truth + bias within
  // 0.4 mm, and within 0.2 deg.
  const Eigen::Vector3d tracker_bias(truth.tracker_bias_eebody().x(),
                                     truth.tracker_bias_eebody().y(),
                                     truth.tracker_bias_eebody().z());
  EXPECT_LT(
      (X_measured->translation() - X_truth->translation() - tracker_bias)
          .norm(),
      0.4e-3);
  EXPECT_LT(Eigen::AngleAxisd(X_measured->linear().transpose() *
                              X_truth->linear())
                .angle(),
            0.2 * M_PI / 180);

  // The sensor carries the 30 kg workpiece: |F - bias| = m g within 1%.
  grpc::ClientContext wc;
  v1::GetWrenchRequest wrench_request;
  wrench_request.mutable_window()->set_nanos(200000000);
  v1::GetWrenchResponse wrench;
  const grpc::Status ws = ft->GetWrench(&wc, wrench_request, &wrench);
  ASSERT_TRUE(ws.ok()) << ws.error_message();
  auto F = geometry::FromProto(wrench.mean().f_sensor(), "F", "sensor");
  ASSERT_TRUE(F.ok());
  const Eigen::Vector3d bias(3.2, -1.7, 5.4);  // paper_default.textproto
  EXPECT_NEAR((F->force - bias).norm(), 30.0 * 9.80665, 0.01 * 30.0 * 9.80665);
  EXPECT_GT(wrench.samples(), 50u);

  StopAll({&sensor, &tracking, &cellsim});
}

TEST(TwinRoundTrip, MotionReadsAndMovesTheTwinsRobotOverRsi) {
  // Motion first, on a free RSI port: the controller sends to it.
  Running motion = StartService(
      "motion", absl::StrReplaceAll(LocalConfig("motion"),
                                    {{"127.0.0.1:49152", "127.0.0.1:0"}}));
  ASSERT_NE(motion.channel, nullptr);
  auto robot = v1::MotionService::NewStub(motion.channel);
  const auto state = [&] {
    grpc::ClientContext c;
    v1::RobotState s;
    EXPECT_TRUE(robot->GetState(&c, {}, &s).ok());
    return s;
  };
  const v1::RobotState before = state();
  EXPECT_EQ(before.mode(), v1::MOTION_MODE_DISCONNECTED);
  EXPECT_FALSE(before.rsi().connected());
  const std::string rsi = before.rsi().listen_address();
  ASSERT_THAT(rsi, ::testing::StartsWith("127.0.0.1:"));
  ASSERT_NE(rsi, "127.0.0.1:0");
  {
    grpc::ClientContext c;
    v1::MoveJointsRequest request;
    for (int i = 0; i < 6; ++i) request.mutable_target()->add_positions(0);
    v1::MoveResult result;
    const grpc::Status s = robot->MoveJoints(&c, request, &result);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
    EXPECT_THAT(s.error_message(), ::testing::HasSubstr("RSI is not connected"));
  }

  Running cellsim = StartService(
      "cellsim",
      absl::StrReplaceAll(LocalConfig("cellsim"),
                          {{"127.0.0.1:49152", rsi},
                           {"127.0.0.1:49153",
                            absl::StrCat("127.0.0.1:", FreeUdpPort())},
                           {"127.0.0.1:1510",
                            absl::StrCat("127.0.0.1:", FreeUdpPort())}}));
  ASSERT_NE(cellsim.channel, nullptr);
  auto twin = v1::CellSimService::NewStub(cellsim.channel);
  const auto truth = [&] {
    grpc::ClientContext c;
    v1::GroundTruth t;
    EXPECT_TRUE(twin->GetGroundTruth(&c, {}, &t).ok());
    return t;
  };
  ASSERT_TRUE(WaitFor([&] { return state().mode() == v1::MOTION_MODE_IDLE; }))
      << state().DebugString();

  // What motion reads is the twin's robot: AIPos within 5 sigma of the
  // 1e-5 rad joint noise, RIst = the true tool pose.
  const v1::RobotState idle = state();
  const v1::GroundTruth t0 = truth();
  ASSERT_EQ(idle.joints().positions_size(), 6);
  ASSERT_EQ(t0.joints().positions_size(), 6);
  for (int i = 0; i < 6; ++i) {
    EXPECT_NEAR(idle.joints().positions(i), t0.joints().positions(i), 5e-5)
        << "A" << i + 1;
  }
  EXPECT_TRUE(idle.rsi().connected());
  EXPECT_EQ(idle.rsi().sessions(), 1u);
  EXPECT_EQ(idle.rsi().cycle_s(), 0.004);
  EXPECT_GT(idle.rsi().ipoc(), 0u);
  EXPECT_EQ(idle.time().source_sequence(), idle.rsi().ipoc());

  // MoveJoints: the twin's true axes end at the target.
  v1::MoveJointsRequest move;
  std::vector<double> target(t0.joints().positions().begin(),
                             t0.joints().positions().end());
  target[0] += 3.0 * M_PI / 180;
  target[4] -= 2.0 * M_PI / 180;
  for (double q : target) move.mutable_target()->add_positions(q);
  move.set_speed_fraction(0.2);
  v1::MoveResult result;
  {
    grpc::ClientContext c;
    const grpc::Status s = robot->MoveJoints(&c, move, &result);
    ASSERT_TRUE(s.ok()) << s.error_message();
  }
  const v1::MoveSummary& summary = result.final_state().move();
  EXPECT_EQ(summary.result(), "done");
  // Stepped one RSI cycle per telegram: the planned time, then the servo
  // lag settling (~5 x 8 ms).
  EXPECT_GE(summary.elapsed_s(), summary.planned_duration_s());
  EXPECT_LT(summary.elapsed_s(), summary.planned_duration_s() + 0.2);
  EXPECT_GT(result.duration_s(), 0);
  const v1::GroundTruth t1 = truth();
  for (int i = 0; i < 6; ++i) {
    EXPECT_NEAR(t1.joints().positions(i), target[i], 3e-4) << "A" << i + 1;
  }

  // StreamState decimated by 25: one state per 100 ms of IPOC.
  {
    grpc::ClientContext c;
    v1::StreamStateRequest request;
    request.set_decimation(25);
    auto reader = robot->StreamState(&c, request);
    std::vector<uint64_t> ipocs;
    v1::RobotState s;
    while (ipocs.size() < 5 && reader->Read(&s)) ipocs.push_back(s.rsi().ipoc());
    c.TryCancel();
    ASSERT_EQ(ipocs.size(), 5u);
    for (size_t i = 1; i < ipocs.size(); ++i) {
      EXPECT_GE(ipocs[i] - ipocs[i - 1], 100u) << i;
      EXPECT_LT(ipocs[i] - ipocs[i - 1], 200u) << i;
    }
  }

  // The link counters are Prometheus metrics.
  ASSERT_TRUE(WaitFor([&] {
    auto body = service_kit::client::HttpGet(motion.endpoints.metrics_host,
                                             motion.endpoints.metrics_port,
                                             "/metrics");
    return body.ok() &&
           MetricValue(*body, "visforce_motion_moves_total{result=\"done\"}") ==
               1;
  }));
  auto body = service_kit::client::HttpGet(motion.endpoints.metrics_host,
                                           motion.endpoints.metrics_port,
                                           "/metrics");
  ASSERT_TRUE(body.ok());
  EXPECT_GT(MetricValue(*body, "visforce_motion_rsi_telegrams_total"), 100);
  EXPECT_EQ(MetricValue(*body, "visforce_motion_rsi_connected"), 1);
  for (const char* series :
       {"visforce_motion_rsi_late_replies_total",
        "visforce_motion_rsi_off_cycle_telegrams_total",
        "visforce_motion_rsi_missed_cycles_total",
        "visforce_motion_rsi_parse_errors_total",
        "visforce_motion_rsi_reply_turnaround_seconds_count"}) {
    EXPECT_GE(MetricValue(*body, series), 0) << series << " missing";
  }
  EXPECT_EQ(MetricValue(*body, "visforce_motion_rsi_parse_errors_total"), 0);

  // The controller stops RSI in the middle of a move (an E-stop): the move
  // fails, saying why; after the operator restarts RSI (a new session,
  // re-based on the axes where the robot stands) nothing jumps, and the
  // next command moves again.
  {
    std::vector<double> back(t0.joints().positions().begin(),
                             t0.joints().positions().end());
    v1::MoveJointsRequest request;
    for (double q : back) request.mutable_target()->add_positions(q);
    request.set_speed_fraction(0.05);
    auto moving = std::async(std::launch::async, [&] {
      grpc::ClientContext c;
      v1::MoveResult r;
      return robot->MoveJoints(&c, request, &r);
    });
    ASSERT_TRUE(WaitFor([&] {
      return truth().joints().positions(0) < target[0] - 0.2 * M_PI / 180;
    }));
    grpc::ClientContext c;
    v1::ScheduleFaultRequest fault;
    fault.mutable_fault()->set_kind(v1::FAULT_KIND_ROBOT_STOP);
    fault.mutable_fault()->mutable_duration()->set_seconds(600);
    v1::FaultSchedule schedule;
    ASSERT_TRUE(twin->ScheduleFault(&c, fault, &schedule).ok());
    const grpc::Status s = moving.get();
    EXPECT_EQ(s.error_code(), grpc::StatusCode::ABORTED);
    EXPECT_THAT(s.error_message(), ::testing::HasSubstr("RSI link lost"));
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    const v1::GroundTruth stopped = truth();
    grpc::ClientContext rc;
    v1::SimStatus sim;
    ASSERT_TRUE(twin->RestartRsi(&rc, {}, &sim).ok());
    ASSERT_TRUE(WaitFor([&] { return state().rsi().sessions() == 2; }));
    std::this_thread::sleep_for(std::chrono::milliseconds(300));
    const v1::GroundTruth resumed = truth();
    for (int i = 0; i < 6; ++i) {
      EXPECT_NEAR(resumed.joints().positions(i), stopped.joints().positions(i),
                  1e-6)
          << "A" << i + 1 << " jumped after the RSI restart";
    }
    EXPECT_EQ(state().mode(), v1::MOTION_MODE_FAULT);
    EXPECT_THAT(state().last_fault(), ::testing::HasSubstr("RSI link lost"));
    grpc::ClientContext cc;
    ASSERT_TRUE(twin->ClearFaults(&cc, {}, &schedule).ok());
    grpc::ClientContext mc;
    v1::MoveResult r;
    request.set_speed_fraction(0.2);
    const grpc::Status again = robot->MoveJoints(&mc, request, &r);
    ASSERT_TRUE(again.ok()) << again.error_message();
    EXPECT_EQ(state().mode(), v1::MOTION_MODE_IDLE);
    const v1::GroundTruth home = truth();
    for (int i = 0; i < 6; ++i) {
      EXPECT_NEAR(home.joints().positions(i), back[i], 3e-4) << "A" << i + 1;
    }
  }

  // The twin gone, motion says so.
  StopAll({&cellsim});
  ASSERT_TRUE(WaitFor([&] { return !state().rsi().connected(); }));
  EXPECT_EQ(state().mode(), v1::MOTION_MODE_DISCONNECTED);
  StopAll({&motion});
}

}  // namespace
}  // namespace visforce::testing
