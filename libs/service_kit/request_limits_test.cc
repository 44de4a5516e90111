#include "libs/service_kit/request_limits.h"

#include <string>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

namespace visforce::service_kit {
namespace {

using ::testing::HasSubstr;

TEST(Echo, ShortTextIsQuotedWholeLongTextIsCutWithItsLength) {
  EXPECT_EQ(Echo("ee_body"), "ee_body");
  const std::string name(8000, 'a');
  const std::string echoed = Echo(name);
  EXPECT_EQ(echoed, std::string(kMaxEchoBytes, 'a') + "...(8000 bytes)");
  EXPECT_EQ(Echo("a\nb\x01"), "a?b?");
}

TEST(Echo, NeverCutsAUtf8Character) {
  // 63 ASCII bytes, then "é" (2 bytes) straddling the 64-byte limit.
  const std::string text = std::string(63, 'x') + "\xc3\xa9" + "tail";
  EXPECT_EQ(Echo(text), std::string(63, 'x') + "...(69 bytes)");
}

TEST(CheckCount, NamesTheFieldAndTheLimit) {
  EXPECT_TRUE(CheckCount("markers", 64, 64, 3).ok());
  const absl::Status many = CheckCount("markers", 65, 64, 3);
  EXPECT_EQ(many.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(many.message(), "markers: 65 given, at most 64 are accepted");
  const absl::Status few = CheckCount("markers", 2, 64, 3);
  EXPECT_EQ(few.message(), "markers: 2 given, at least 3 are needed");
}

TEST(CheckLength, CountsBytes) {
  EXPECT_TRUE(CheckLength("note", std::string(4096, 'n'), 4096).ok());
  const absl::Status s = CheckLength("note", std::string(4097, 'n'), 4096);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(s.message(), "note: 4097 bytes, at most 4096 are accepted");
}

TEST(RequestSeconds, UnsetIsTheDefaultNegativeIsAnError) {
  google::protobuf::Duration d;
  EXPECT_EQ(*RequestSeconds(d, "window", 1.0, 0.01, 10), 1.0);
  d.set_nanos(500000000);
  EXPECT_EQ(*RequestSeconds(d, "window", 1.0, 0.01, 10), 0.5);
  d.set_seconds(-1);
  d.set_nanos(0);
  const auto negative = RequestSeconds(d, "window", 1.0, 0.01, 10);
  EXPECT_EQ(negative.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(negative.status().message(),
              HasSubstr("window: -1 s is outside [0.01, 10] s"));
  d.set_seconds(11);
  EXPECT_FALSE(RequestSeconds(d, "window", 1.0, 0.01, 10).ok());
  d.set_seconds(0);
  d.set_nanos(1000);  // 1 us: below the minimum
  EXPECT_FALSE(RequestSeconds(d, "window", 1.0, 0.01, 10).ok());
}

TEST(CheckRange, RefusesNonFiniteAndOutside) {
  EXPECT_TRUE(CheckRange("mass_kg", 30, 0.01, 200, "kg").ok());
  EXPECT_EQ(CheckRange("mass_kg", 1e-300, 0.01, 200, "kg").message(),
            "mass_kg: 1e-300 kg is outside [0.01, 200] kg");
  EXPECT_FALSE(CheckRange("x", std::nan(""), 0, 1, "m").ok());
  EXPECT_EQ(CheckRange("speed_fraction", 2, 0.01, 1, "").message(),
            "speed_fraction: 2 is outside [0.01, 1]");
  EXPECT_FALSE(CheckRange("x", 1e308, 0, 1, "m").ok());
}

}  // namespace
}  // namespace visforce::service_kit
