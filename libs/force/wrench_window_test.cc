#include "libs/force/wrench_window.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <random>
#include <string>
#include <vector>

namespace visforce::force {
namespace {

using ::testing::HasSubstr;

geometry::Wrench W(double fx, double fy, double fz, double tx = 0,
                   double ty = 0, double tz = 0) {
  return geometry::Wrench{Eigen::Vector3d(fx, fy, fz),
                          Eigen::Vector3d(tx, ty, tz)};
}

TEST(WrenchWindow, MeanAndSpreadOfTheWindow) {
  WrenchWindow window(2.0);
  // Alternating +-0.5 N on x and +-0.02 N·m on z about a 294 N weight:
  // the mean is the middle, the standard deviation the half step.
  for (int i = 0; i < 100; ++i) {
    const double sign = i % 2 == 0 ? 1 : -1;
    window.Add(i * 0.004, W(0.5 * sign, 0, -294.2, 0, 1.5, 0.02 * sign),
               1000 + i, 0);
  }
  auto stats = window.Stats(0.0);
  ASSERT_TRUE(stats.has_value());
  EXPECT_EQ(stats->samples, 100u);
  EXPECT_NEAR(stats->mean.force.x(), 0, 1e-12);
  EXPECT_NEAR(stats->mean.force.z(), -294.2, 1e-9);
  EXPECT_NEAR(stats->mean.torque.y(), 1.5, 1e-12);
  EXPECT_NEAR(stats->force_stddev_n.x(), 0.5, 1e-9);
  EXPECT_NEAR(stats->force_stddev_n.z(), 0, 1e-5);
  EXPECT_NEAR(stats->torque_stddev_nm.z(), 0.02, 1e-9);
  EXPECT_EQ(stats->last.index, 100u);
  EXPECT_EQ(stats->last.sequence, 1099u);
}

TEST(WrenchWindow, SpreadOfSeededNoiseMatchesItsSigma) {
  std::mt19937 rng(11);
  std::normal_distribution<double> noise(0, 0.2);  // N
  WrenchWindow window(10.0);
  for (int i = 0; i < 7000; ++i) {  // 7 kHz for 1 s
    window.Add(i / 7000.0, W(3 + noise(rng), noise(rng), 3 * noise(rng)), i, 0);
  }
  auto stats = window.Stats(0.0);
  ASSERT_TRUE(stats.has_value());
  EXPECT_NEAR(stats->mean.force.x(), 3, 0.02);
  EXPECT_NEAR(stats->force_stddev_n.x(), 0.2, 0.01);
  EXPECT_NEAR(stats->force_stddev_n.z(), 0.6, 0.03);
}

TEST(WrenchWindow, StatsCoverOnlyTheSamplesSinceTheStart) {
  WrenchWindow window(2.0);
  window.Add(1.0, W(10, 0, 0), 1, 0);
  window.Add(1.5, W(20, 0, 0), 2, 0);
  window.Add(2.0, W(40, 0, 0), 3, 0x8000);
  auto stats = window.Stats(1.5);  // at or after 1.5 s
  ASSERT_TRUE(stats.has_value());
  EXPECT_EQ(stats->samples, 2u);
  EXPECT_DOUBLE_EQ(stats->mean.force.x(), 30);
  EXPECT_EQ(stats->last.status, 0x8000u);
  EXPECT_FALSE(window.Stats(2.01).has_value());
  EXPECT_EQ(window.CountSince(1.5), 2u);
  EXPECT_EQ(window.CountSince(0), 3u);
  EXPECT_EQ(window.CountSince(3), 0u);
}

TEST(WrenchWindow, DropsSamplesOlderThanItsCapacity) {
  WrenchWindow window(1.0);
  for (int i = 0; i <= 40; ++i) window.Add(i * 0.125, W(i, 0, 0), i, 0);
  // Newest at 5 s: 4 .. 5 s kept, 9 samples.
  EXPECT_EQ(window.CountSince(-1), 9u);
  ASSERT_NE(window.Latest(), nullptr);
  EXPECT_EQ(window.Latest()->index, 41u);  // numbering counts dropped ones
  EXPECT_DOUBLE_EQ(window.Stats(-1)->mean.force.x(), 36);
}

TEST(WrenchWindow, LatestAndItsAge) {
  WrenchWindow window(2.0);
  EXPECT_EQ(window.Latest(), nullptr);
  EXPECT_FALSE(window.LatestAge(5.0).has_value());
  window.Add(4.0, W(1, 2, 3), 7, 0);
  ASSERT_NE(window.Latest(), nullptr);
  EXPECT_EQ(window.Latest()->raw.force, Eigen::Vector3d(1, 2, 3));
  EXPECT_DOUBLE_EQ(*window.LatestAge(5.0), 1.0);
}

TEST(WrenchWindow, ForEachAfterVisitsTheNewerSamplesInOrder) {
  WrenchWindow window(2.0);
  for (int i = 0; i < 5; ++i) window.Add(i * 0.1, W(i, 0, 0), 0, 0);
  std::vector<uint64_t> seen;
  window.ForEachAfter(3,
                      [&](const TimedWrench& s) { seen.push_back(s.index); });
  EXPECT_EQ(seen, (std::vector<uint64_t>{4, 5}));
  seen.clear();
  window.ForEachAfter(5,
                      [&](const TimedWrench& s) { seen.push_back(s.index); });
  EXPECT_TRUE(seen.empty());
}

TEST(CheckStill, RefusesASpreadAboveEitherLimitSayingHowMuch) {
  WrenchStats stats;
  stats.force_stddev_n = Eigen::Vector3d(0.2, 0.9, 0.4);
  stats.torque_stddev_nm = Eigen::Vector3d(0.01, 0.02, 0.09);
  EXPECT_TRUE(CheckStill(stats, 0.5).ok());  // limits 1 N, 0.1 N·m
  stats.force_stddev_n.y() = 1.25;
  const absl::Status moving = CheckStill(stats, 0.5);
  EXPECT_EQ(moving.code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(std::string(moving.message()),
              HasSubstr("force stddev 1.25 N, torque 0.090 N·m over 0.50 s"));
  stats.force_stddev_n.y() = 0.5;
  stats.torque_stddev_nm.x() = 0.15;
  EXPECT_FALSE(CheckStill(stats, 0.5).ok());
  StillLimits loose;
  loose.torque_stddev_nm = 0.2;
  EXPECT_TRUE(CheckStill(stats, 0.5, loose).ok());
}

}  // namespace
}  // namespace visforce::force
