// AxisPlayback: the controller's axes played back by its own clock,
// whenever the physics thread happens to see them.
#include "sim/axis_playback.h"

#include <gtest/gtest.h>

#include <random>
#include <vector>

namespace visforce::sim {
namespace {

constexpr double kCycle = 0.004;
constexpr double kChunk = 0.002;
constexpr double kDelay = kCycle + kChunk;
constexpr double kRate = 0.05;  // rad/s on axis 1: ~20 mm/s at the tool

geometry::Joints At(double controller_s) {
  geometry::Joints q{};
  q[1] = -1.2 + kRate * controller_s;
  q[4] = 0.3 - 0.5 * kRate * controller_s;
  return q;
}

// The physics thread as it runs: chunks of 1.5-2.5 ms of wall time; each
// reads the controller's newest cycle (seen up to 2 ms after it ended) and
// asks for the axes at the chunk's end. A steady motion plays back at the
// servo's speed within the offset's 2.5 % slew, never standing, a delay
// (plus at most a chunk and the lateness: the offset is the least lag at
// which readings were taken up) behind the controller.
TEST(AxisPlayback, ASteadyMotionPlaysBackAtItsSpeedThroughTheJitter) {
  AxisPlayback playback(kCycle, kDelay);
  EXPECT_FALSE(playback.At(0).has_value());
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> chunk(0.0015, 0.0025);
  std::uniform_real_distribution<double> seen_late(0.0, 0.002);
  const double offset = 10.0;  // physics time - controller time
  // Controller cycle k ends at k * kCycle; the physics can see it from
  // offset + k * kCycle + its lateness on.
  std::vector<double> seen_at;
  for (int k = 0; k < 600; ++k) {
    seen_at.push_back(offset + k * kCycle + seen_late(rng));
  }
  double p = offset + seen_at[0] - offset;
  int next = 0, checked = 0;
  double last_tau = -1, last_end = 0;
  while (p < offset + 2.3) {
    // The newest cycle seen by now.
    while (next + 1 < static_cast<int>(seen_at.size()) &&
           seen_at[next + 1] <= p) {
      ++next;
    }
    playback.Push(next * kCycle, At(next * kCycle), p);
    const double end = p + chunk(rng);
    const std::optional<geometry::Joints> q = playback.At(end);
    ASSERT_TRUE(q.has_value());
    // The controller time it plays (both axes agree on it).
    const double tau = ((*q)[1] + 1.2) / kRate;
    EXPECT_NEAR((*q)[4], At(tau)[4], 1e-12);
    if (end - offset > 0.3) {  // past the start-up
      const double behind = end - offset - tau;
      EXPECT_GE(behind, kDelay - 1e-9) << end - offset;
      EXPECT_LE(behind, kDelay + 0.0045) << end - offset;
      const double speed = (tau - last_tau) / (end - last_end);
      EXPECT_NEAR(speed, 1.0, 0.025 + 1e-9) << end - offset;
      ++checked;
    }
    last_tau = tau;
    last_end = end;
    p = end;
  }
  EXPECT_GT(checked, 900);
}

// Before the delay has passed, and after the controller stops sending (RSI
// stopped), the robot stands at the newest reading it has.
TEST(AxisPlayback, TheRobotStandsWhereTheNewestReadingHasIt) {
  AxisPlayback playback(kCycle, kDelay);
  playback.Push(0, At(0), 5.0);
  EXPECT_EQ(*playback.At(5.001), At(0));
  for (int k = 1; k <= 25; ++k) {
    playback.Push(k * kCycle, At(k * kCycle), 5.0 + k * kCycle);
  }
  EXPECT_NEAR((*playback.At(5.1))[1], At(0.1 - kDelay)[1], 1e-12);
  // Nothing after cycle 25 (0.1 s): the next is taken for late for a cycle
  // (on at the last speed), then it stands where the controller has it.
  EXPECT_NEAR((*playback.At(5.1 + kDelay + 0.5 * kCycle))[1],
              At(0.1 + 0.5 * kCycle)[1], 1e-12);
  EXPECT_EQ(*playback.At(5.1 + kDelay + 1.1 * kCycle), At(0.1));
  EXPECT_EQ(*playback.At(5.5), At(0.1));
  EXPECT_EQ(*playback.At(9.0), At(0.1));
}

// A controller whose clock lost 2 ms (its emulator resynchronized after an
// overrun): its readings are seen 2 ms later from then on. The playback
// takes it up at most 2.5 % slow, never standing and never going back, and
// is then a delay behind it again.
TEST(AxisPlayback, AClockThatLostAFewMillisecondsIsTakenUpSmoothly) {
  AxisPlayback playback(kCycle, kDelay);
  const double lost = 0.002;
  double last_tau = 0, last_p = 0;
  for (int k = 0; k < 200; ++k) {
    const double seen = k * kCycle + (k >= 50 ? lost : 0);
    playback.Push(k * kCycle, At(k * kCycle), seen);
    const double p = seen + kChunk;
    const double tau = ((*playback.At(p))[1] + 1.2) / kRate;
    if (k > 2) {
      EXPECT_NEAR((tau - last_tau) / (p - last_p), 1.0, 0.025 + 1e-9) << k;
    }
    last_tau = tau;
    last_p = p;
  }
  // 2 ms at 2.5 %: taken up in 80 ms (20 cycles).
  const double t = 199 * kCycle + lost + kChunk;
  EXPECT_NEAR(((*playback.At(t))[1] + 1.2) / kRate, t - lost - kDelay, 1e-9);
}

// A controller whose clock stood 40 ms (its thread stalled) while the
// physics went on: its next reading comes 36 ms later than its cycle says.
// The playback takes the offset anew from it and goes on from there, never
// back.
TEST(AxisPlayback, AControllerThatStalledIsTakenUpWhereItIs) {
  AxisPlayback playback(kCycle, kDelay);
  for (int k = 0; k <= 10; ++k) {
    playback.Push(k * kCycle, At(k * kCycle), k * kCycle);
  }
  const double before = (*playback.At(10 * kCycle))[1];
  // Cycle 11 seen at physics 0.080 s instead of 0.044 s.
  playback.Push(11 * kCycle, At(11 * kCycle), 0.080);
  const double after = (*playback.At(0.080 + kChunk))[1];
  EXPECT_GE(after, before);
  EXPECT_NEAR(after, At(11 * kCycle)[1], 1e-12);  // the newest, held
  // Then at the controller's pace again, a delay behind it.
  for (int k = 12; k <= 20; ++k) {
    playback.Push(k * kCycle, At(k * kCycle), 0.080 + (k - 11) * kCycle);
  }
  const double t = 0.080 + 9 * kCycle;
  EXPECT_NEAR((*playback.At(t))[1], At(20 * kCycle - kDelay)[1], 1e-12);
}

// A controller created anew (its clock back at zero) starts the playback
// over at its first reading.
TEST(AxisPlayback, AClockThatWentBackStartsOver) {
  AxisPlayback playback(kCycle, kDelay);
  for (int k = 0; k <= 10; ++k) {
    playback.Push(1.0 + k * kCycle, At(1.0 + k * kCycle), 3.0 + k * kCycle);
  }
  playback.Push(0, At(0), 3.1);
  EXPECT_EQ(*playback.At(3.1 + 0.5 * kCycle), At(0));
}

}  // namespace
}  // namespace visforce::sim
