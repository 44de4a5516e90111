#include "libs/geometry/statistics.h"

#include <gtest/gtest.h>

#include <cmath>

namespace visforce::geometry {
namespace {

TEST(MedianTest, OddCountIsTheMiddleValue) {
  EXPECT_EQ(Median({7}), 7);
  EXPECT_EQ(Median({3, -1, 2}), 2);
  EXPECT_EQ(Median({5, 1, 4, 2, 3}), 3);
}

TEST(MedianTest, EvenCountIsTheMeanOfTheTwoMiddleValues) {
  EXPECT_EQ(Median({1, 2}), 1.5);
  EXPECT_EQ(Median({10, 0, 4, 2}), 3);
  // Repeated middle values.
  EXPECT_EQ(Median({2, 2, 9, 1}), 2);
}

TEST(MedianTest, IgnoresOrderAndIsRobustToOneOutlier) {
  EXPECT_EQ(Median({0.9, 1.1, 1.0, 1e9, 1.05}), 1.05);
  EXPECT_EQ(Median({1e9, 1.05, 1.0, 1.1, 0.9}), 1.05);
}

TEST(MedianTest, NoValuesIsNaN) { EXPECT_TRUE(std::isnan(Median({}))); }

TEST(QuantileTest, InterpolatesBetweenTheSortedValues) {
  const std::vector<double> v = {40, 10, 30, 20, 50};
  EXPECT_EQ(Quantile(v, 0), 10);
  EXPECT_EQ(Quantile(v, 1), 50);
  EXPECT_EQ(Quantile(v, 0.5), 30);
  // pos = 0.9 * 4 = 3.6: 40 + 0.6 * (50 - 40).
  EXPECT_DOUBLE_EQ(Quantile(v, 0.9), 46);
  EXPECT_TRUE(std::isnan(Quantile({}, 0.5)));
}

TEST(QuantileTest, HalfIsTheMedian) {
  for (const std::vector<double>& v : {std::vector<double>{3},
                                       {2, 8},
                                       {5, -1, 4, 9},
                                       {1, 1, 2, 3, 5, 8, 13}}) {
    EXPECT_DOUBLE_EQ(Quantile(v, 0.5), Median(v));
  }
}

}  // namespace
}  // namespace visforce::geometry
