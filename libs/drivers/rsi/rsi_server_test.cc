#include "libs/drivers/rsi/rsi_server.h"

#include <string>
#include <thread>

#include "absl/time/clock.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace visforce::drivers::rsi {
namespace {

using ::testing::HasSubstr;

constexpr double kDeg = 3.14159265358979323846 / 180.0;

std::string Telegram(uint64_t ipoc, double a1_deg) {
  return absl::StrCat(
      "<Rob TYPE=\"KUKA\"><AIPos A1=\"", a1_deg,
      "\" A2=\"0\" A3=\"0\" A4=\"0\" A5=\"0\" A6=\"0\"/><Delay D=\"2\"/>"
      "<IPOC>",
      ipoc, "</IPOC></Rob>");
}

// The reply can reach the test before the server thread books it: wait for
// the counters to settle (bounded), then assert on them.
RsiServerCounters SettledCounters(const RsiServer& server, uint64_t telegrams) {
  const absl::Time deadline = absl::Now() + absl::Seconds(5);
  RsiServerCounters c = server.counters();
  while (c.replies + c.send_errors < telegrams && absl::Now() < deadline) {
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
    c = server.counters();
  }
  return c;
}

struct FakeController {
  udp::UdpSocket socket = *udp::UdpSocket::Bind("127.0.0.1", 0);
  udp::Endpoint server;

  absl::StatusOr<SensorReply> Exchange(const std::string& xml) {
    if (absl::Status s = socket.SendTo(xml, server); !s.ok()) return s;
    absl::StatusOr<udp::UdpSocket::Datagram> d =
        socket.Receive(absl::Seconds(5));
    if (!d.ok()) return d.status();
    return DecodeSensorReply(absl::string_view(
        reinterpret_cast<const char*>(d->data.data()), d->data.size()));
  }
};

TEST(RsiServer, AnswersEveryTelegramWithTheHandlersCorrection) {
  RsiServerOptions options;
  options.bind_host = "127.0.0.1";
  options.port = 0;
  options.reply_budget = absl::Seconds(10);  // no late replies in this test
  options.new_session_after_cycles = 10;
  // The handler commands A1 correction = half the measured A1.
  absl::StatusOr<std::unique_ptr<RsiServer>> server = RsiServer::Start(
      options, [](const RobotState& s) -> absl::StatusOr<SensorReply> {
        SensorReply r;
        r.axis_correction = AxisVector{(*s.actual_axes)[0] / 2, 0, 0, 0, 0, 0};
        r.ipoc = 999;  // overwritten by the server
        return r;
      });
  ASSERT_TRUE(server.ok()) << server.status();
  FakeController robot;
  robot.server = *udp::Endpoint::Parse("127.0.0.1", (*server)->port());

  // 1012 missing; then a stop of 534 s and a new session (issue 13: it
  // counted +133,580 missed cycles).
  const uint64_t ipocs[] = {1000, 1004, 1008, 1016, 1020};
  for (uint64_t ipoc : ipocs) {
    absl::StatusOr<SensorReply> reply = robot.Exchange(Telegram(ipoc, 10.0));
    ASSERT_TRUE(reply.ok()) << reply.status();
    EXPECT_EQ(reply->ipoc, ipoc);
    EXPECT_FALSE(reply->stop);
    ASSERT_TRUE(reply->axis_correction.has_value());
    EXPECT_NEAR((*reply->axis_correction)[0], 5.0 * kDeg, 1e-9);
  }
  // Garbage is not answered but counted.
  ASSERT_TRUE(
      robot.socket.SendTo(absl::string_view("<Rob>"), robot.server).ok());
  absl::StatusOr<SensorReply> last = robot.Exchange(Telegram(1024, 0));
  ASSERT_TRUE(last.ok());
  EXPECT_EQ(last->ipoc, 1024u);
  for (uint64_t ipoc : {1024 + 534000, 1024 + 534004}) {
    ASSERT_TRUE(robot.Exchange(Telegram(ipoc, 0)).ok());
  }

  RsiServerCounters c = SettledCounters(**server, 8);
  EXPECT_EQ(c.telegrams, 8u);
  EXPECT_EQ(c.replies, 8u);
  EXPECT_EQ(c.parse_errors, 1u);
  EXPECT_EQ(c.missed_cycles, 1u);  // not 133,500 more
  EXPECT_EQ(c.new_sessions, 1u);
  EXPECT_EQ(c.late_replies, 0u);
  EXPECT_EQ(c.last_ipoc, 1024u + 534004);
  EXPECT_EQ(c.controller_late_telegrams, 2);
  ASSERT_TRUE(c.controller.has_value());
  EXPECT_EQ(*c.controller, robot.socket.local());
  EXPECT_THAT(c.last_error, HasSubstr("not closed"));
  (*server)->Stop();
}

TEST(RsiServer, HandlerErrorsAndBadCorrectionsStopTheRobot) {
  RsiServerOptions options;
  options.bind_host = "127.0.0.1";
  options.port = 0;
  options.reply_budget = absl::Milliseconds(1);
  int calls = 0;
  absl::StatusOr<std::unique_ptr<RsiServer>> server = RsiServer::Start(
      options, [&calls](const RobotState&) -> absl::StatusOr<SensorReply> {
        ++calls;
        if (calls == 1) return absl::InternalError("planner lost");
        if (calls == 2) {
          SensorReply r;
          r.axis_correction = AxisVector{std::nan(""), 0, 0, 0, 0, 0};
          return r;
        }
        // Sleeping beyond the 1 ms budget is certainly late.
        std::this_thread::sleep_for(std::chrono::milliseconds(20));
        return SensorReply{};
      });
  ASSERT_TRUE(server.ok());
  FakeController robot;
  robot.server = *udp::Endpoint::Parse("127.0.0.1", (*server)->port());
  absl::Time late_sent;  // just before the telegram answered 20 ms late
  for (uint64_t ipoc = 4; ipoc <= 12; ipoc += 4) {
    if (ipoc == 12) late_sent = absl::Now();
    absl::StatusOr<SensorReply> reply = robot.Exchange(Telegram(ipoc, 0));
    ASSERT_TRUE(reply.ok()) << reply.status();
    EXPECT_EQ(reply->ipoc, ipoc);
    EXPECT_EQ(reply->stop, ipoc < 12) << ipoc;
    EXPECT_FALSE(reply->axis_correction.has_value());
  }
  RsiServerCounters c = SettledCounters(**server, 3);
  EXPECT_EQ(c.handler_errors, 2u);
  EXPECT_GE(c.late_replies, 1u);
  EXPECT_GE(c.max_turnaround, absl::Milliseconds(20));
  // The longest turnaround is stamped with its telegram's arrival: after
  // it was sent, and at least the 20 ms before its reply came back.
  EXPECT_GE(c.max_turnaround_at, late_sent);
  EXPECT_LE(c.max_turnaround_at, absl::Now() - absl::Milliseconds(20));
}

TEST(RsiServer, RejectsBadOptions) {
  RsiServerOptions options;
  options.port = 0;
  options.reply.stop_element = "not a name";
  EXPECT_FALSE(RsiServer::Start(options, [](const RobotState&) {
                 return absl::StatusOr<SensorReply>(SensorReply{});
               }).ok());
  EXPECT_FALSE(RsiServer::Start(RsiServerOptions{}, nullptr).ok());
  RsiServerOptions priority;
  priority.port = 0;
  priority.realtime_priority = 150;
  auto bad = RsiServer::Start(priority, [](const RobotState&) {
    return absl::StatusOr<SensorReply>(SensorReply{});
  });
  EXPECT_THAT(bad.status().message(), HasSubstr("realtime_priority 150"));
}

TEST(RsiServer, AskedForRealtimeItSaysWhetherItGotIt) {
  RsiServerOptions options;
  options.bind_host = "127.0.0.1";
  options.port = 0;
  options.realtime_priority = 10;
  auto server = RsiServer::Start(options, [](const RobotState&) {
    return absl::StatusOr<SensorReply>(SensorReply{});
  });
  ASSERT_TRUE(server.ok()) << server.status();
  // Granted, or refused with the reason (as in an unprivileged container).
  EXPECT_NE((*server)->realtime(), !(*server)->realtime_error().empty());
  if (!(*server)->realtime()) {
    EXPECT_THAT((*server)->realtime_error(), HasSubstr("SCHED_FIFO"));
  }
  options.realtime_priority = 0;
  auto normal = RsiServer::Start(options, [](const RobotState&) {
    return absl::StatusOr<SensorReply>(SensorReply{});
  });
  ASSERT_TRUE(normal.ok());
  EXPECT_FALSE((*normal)->realtime());
  EXPECT_TRUE((*normal)->realtime_error().empty());
}

TEST(CycleMonitor, CountsIntervalsOffTheCycleByMoreThanHalfAMillisecond) {
  CycleMonitor monitor(absl::Milliseconds(4));
  absl::Time t = absl::UnixEpoch();
  EXPECT_FALSE(monitor.Observe(t));  // the first arrival is not judged
  // Intervals (ms): on time, 0.3 late, 0.6 late, 0.6 early, a missed cycle
  // (8 ms, counted as missed elsewhere), on time.
  const double intervals_ms[] = {4.0, 4.3, 4.6, 3.4, 8.0, 4.0};
  const bool expected[] = {false, false, true, true, false, false};
  for (int i = 0; i < 6; ++i) {
    t += absl::Microseconds(static_cast<int64_t>(intervals_ms[i] * 1000));
    EXPECT_EQ(monitor.Observe(t), expected[i]) << intervals_ms[i] << " ms";
  }
  EXPECT_EQ(monitor.off_cycle(), 2u);
  // Exactly at the tolerance is still on the cycle.
  CycleMonitor edge(absl::Milliseconds(4));
  edge.Observe(t);
  EXPECT_FALSE(edge.Observe(t + absl::Microseconds(4500)));
  EXPECT_TRUE(edge.Observe(t + absl::Microseconds(4500 + 4501)));
}

}  // namespace
}  // namespace visforce::drivers::rsi
