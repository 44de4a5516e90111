#include "libs/tracking/link_monitor.h"

#include <gtest/gtest.h>

#include "libs/tracking/pose_window.h"

namespace visforce::tracking {
namespace {

LinkMonitorOptions Options() {
  LinkMonitorOptions o;
  o.frame_timeout_s = 0.1;
  o.reconnect_after_s = 2.0;
  return o;
}

TEST(LinkMonitor, CountsTheFramesMissingBetweenNumbers) {
  LinkMonitor link(Options());
  link.OnConnected(0.0);
  EXPECT_EQ(link.OnFrame(100, 0.01, std::nullopt), 0u);  // first: no gap
  EXPECT_EQ(link.OnFrame(101, 0.02, std::nullopt), 0u);
  EXPECT_EQ(link.OnFrame(105, 0.03, std::nullopt), 3u);  // 102-104 lost
  EXPECT_EQ(link.OnFrame(105, 0.04, std::nullopt), 0u);  // repeated
  EXPECT_EQ(link.OnFrame(90, 0.05, std::nullopt), 0u);   // tracker restarted
  EXPECT_EQ(link.OnFrame(92, 0.06, std::nullopt), 1u);
  EXPECT_EQ(link.frames_missing(), 4u);
  EXPECT_EQ(link.frames_received(), 6u);
  EXPECT_EQ(link.last_frame_number(), 92);
  EXPECT_DOUBLE_EQ(link.last_frame_time_s(), 0.06);
}

TEST(LinkMonitor, RateIsTheFramesOfTheSecondUpToTheNewest) {
  LinkMonitor link(Options());
  link.OnConnected(10.0);
  for (int i = 0; i < 640; ++i) {  // 256 Hz (exact in binary) for 2.5 s
    link.OnFrame(i, 10.0 + i / 256.0, std::nullopt);
  }
  // The newest frame at 10 + 639/256 s; the second up to it holds frames
  // 383..639, both ends included.
  EXPECT_EQ(link.frame_rate_hz(), 257);
}

TEST(LinkMonitor, LiveWhileFramesArriveWithinTheTimeout) {
  LinkMonitor link(Options());
  EXPECT_FALSE(link.Live(0.0));  // never a frame
  EXPECT_GT(link.last_frame_age_s(0.0), 1e8);
  link.OnConnected(5.0);
  link.OnFrame(1, 5.0, std::nullopt);
  EXPECT_TRUE(link.Live(5.05));
  EXPECT_FALSE(link.Live(5.2));
  EXPECT_NEAR(link.last_frame_age_s(5.25), 0.25, 1e-12);
}

TEST(LinkMonitor, ReconnectsOnlyALinkThatDeliveredAndFellSilent) {
  LinkMonitor link(Options());
  link.OnConnected(0.0);
  // Connected, never a frame: left alone however long.
  EXPECT_FALSE(link.ShouldReconnect(100.0));
  link.OnFrame(1, 100.0, std::nullopt);
  EXPECT_FALSE(link.ShouldReconnect(102.0));  // exactly the limit
  EXPECT_TRUE(link.ShouldReconnect(102.01));
  // A new connection restarts the silence clock and the received count;
  // the gap count and frame numbers carry over it.
  link.OnConnected(102.5);
  EXPECT_EQ(link.frames_received(), 0u);
  EXPECT_FALSE(link.ShouldReconnect(110.0));
  EXPECT_EQ(link.OnFrame(4, 110.0, std::nullopt), 2u);
  EXPECT_EQ(link.frames_received(), 1u);
}

// Ages and counts mean what their names say across a reconnect: the age
// of the newest frame (none before the first, not the connection's age)
// and every frame received since start.
TEST(LinkMonitor, NewestFrameAgeAndTotalSurviveAReconnect) {
  LinkMonitor link({0.1, 2.0});
  EXPECT_FALSE(link.newest_frame_age_s(5.0).has_value());
  link.OnConnected(10.0);
  EXPECT_FALSE(link.newest_frame_age_s(10.5).has_value());
  link.OnFrame(1, 11.0, std::nullopt);
  link.OnFrame(2, 11.5, std::nullopt);
  EXPECT_DOUBLE_EQ(*link.newest_frame_age_s(14.0), 2.5);
  link.OnConnected(20.0);  // after a dropout
  EXPECT_DOUBLE_EQ(*link.newest_frame_age_s(21.0), 9.5);
  link.OnFrame(3, 21.0, std::nullopt);
  EXPECT_EQ(link.frames_received(), 1u);
  EXPECT_EQ(link.frames_received_total(), 3u);
}

TEST(LinkMonitor, KeepsTheLatencyOfTheNewestFrameThatReportsOne) {
  LinkMonitor link(Options());
  EXPECT_EQ(link.latency_s(), 0);
  link.OnFrame(1, 0.0, 0.004);
  link.OnFrame(2, 0.01, std::nullopt);
  EXPECT_DOUBLE_EQ(link.latency_s(), 0.004);
  link.OnFrame(3, 0.02, 0.006);
  EXPECT_DOUBLE_EQ(link.latency_s(), 0.006);
}

TEST(FrameLatencySeconds, TicksOverTheClockFrequency) {
  // 5 ms at a 10 MHz clock.
  ASSERT_TRUE(FrameLatencySeconds(1'000'000, 1'050'000, 10'000'000));
  EXPECT_DOUBLE_EQ(*FrameLatencySeconds(1'000'000, 1'050'000, 10'000'000),
                   0.005);
  EXPECT_FALSE(FrameLatencySeconds(1'000'000, 1'050'000, 0));  // no clock
  EXPECT_FALSE(FrameLatencySeconds(1'050'000, 1'050'000, 10'000'000));
  EXPECT_FALSE(FrameLatencySeconds(1'050'000, 1'000'000, 10'000'000));
}

TEST(SampleValid, TrackedAndWithinTheMarkerErrorLimit) {
  EXPECT_TRUE(SampleValid(true, 1.0e-3, 0));  // default limit 2 mm
  EXPECT_TRUE(SampleValid(true, 2.0e-3, 0));
  EXPECT_FALSE(SampleValid(true, 2.1e-3, 0));
  EXPECT_FALSE(SampleValid(false, 0.1e-3, 0));
  EXPECT_TRUE(SampleValid(true, 2.9e-3, 3e-3));  // the body's own limit
  EXPECT_FALSE(SampleValid(true, 0.6e-3, 0.5e-3));
}

}  // namespace
}  // namespace visforce::tracking
