#include "sim/wire/realtime.h"

#include <chrono>

#include "gtest/gtest.h"
#include "libs/drivers/udp/udp_socket.h"

namespace visforce::sim::wire {
namespace {

TEST(IntervalWindowTest, NearestRankPercentilesOverTheLastSamples) {
  IntervalWindow w(100);
  EXPECT_EQ(w.Percentile(0.5), 0);
  for (int i = 1; i <= 100; ++i) w.Add(i);
  EXPECT_EQ(w.Percentile(0.5), 50);
  EXPECT_EQ(w.Percentile(0.99), 99);
  EXPECT_EQ(w.Percentile(1.0), 100);
  EXPECT_EQ(w.Percentile(0.0), 1);
  // The window keeps the newest 100: 51..150.
  for (int i = 101; i <= 150; ++i) w.Add(i);
  EXPECT_EQ(w.size(), 100u);
  EXPECT_EQ(w.total(), 150u);
  EXPECT_EQ(w.Percentile(0.5), 100);
  EXPECT_EQ(w.Max(), 150);
}

TEST(IntervalWindowTest, ShareWithinCountsTheKeptSamplesInTheRange) {
  IntervalWindow w(4);
  EXPECT_EQ(w.ShareWithin(0, 1), 0);
  for (double v : {0.0035, 0.0040, 0.0051, 0.0049, 0.0030}) w.Add(v);
  // Kept: 0.0040, 0.0051, 0.0049, 0.0030; in [3, 5] ms: three (the ends
  // count).
  EXPECT_DOUBLE_EQ(w.ShareWithin(0.003, 0.005), 0.75);
}

TEST(WaitReadableTest, ReadableOrDeadline) {
  absl::StatusOr<drivers::udp::UdpSocket> a =
      drivers::udp::UdpSocket::Bind("127.0.0.1", 0);
  ASSERT_TRUE(a.ok());
  const auto soon = SteadyClock::now() + std::chrono::microseconds(300);
  EXPECT_TRUE(absl::IsDeadlineExceeded(WaitReadable(a->fd(), soon)));
  EXPECT_GE(SteadyClock::now(), soon);
  ASSERT_TRUE(a->SendTo(absl::string_view("x"), a->local()).ok());
  EXPECT_TRUE(
      WaitReadable(a->fd(), SteadyClock::now() + std::chrono::seconds(5)).ok());
}

TEST(PacketLoss, LosesTheSetFractionReproducibly) {
  PacketLoss loss(7);
  EXPECT_FALSE(loss.Set(-0.1).ok());
  EXPECT_FALSE(loss.Set(1.5).ok());
  EXPECT_EQ(loss.probability(), 0);
  for (int i = 0; i < 100; ++i) EXPECT_FALSE(loss.Draw());
  ASSERT_TRUE(loss.Set(1).ok());
  for (int i = 0; i < 100; ++i) EXPECT_TRUE(loss.Draw());
  PacketLoss again(7, 0.3);
  int lost = 0, same = 0;
  PacketLoss twin(7, 0.3);
  for (int i = 0; i < 10000; ++i) {
    const bool a = again.Draw();
    lost += a;
    same += a == twin.Draw();
  }
  // Binomial(10000, 0.3): sd 46; 6 sd bounds. Same seed, same draws.
  EXPECT_NEAR(lost, 3000, 275);
  EXPECT_EQ(same, 10000);
}

}  // namespace
}  // namespace visforce::sim::wire
