#include "libs/drivers/rsi/rsi_codec.h"

#include <cmath>
#include <random>
#include <string>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "libs/drivers/rsi/mini_xml.h"

namespace visforce::drivers::rsi {
namespace {

using ::testing::HasSubstr;

constexpr double kPi = 3.14159265358979323846;
constexpr double kDeg = kPi / 180.0;

// A telegram as the controller writes it with the usual RSI_Ethernet.xml
// (DEF_RIst, DEF_RSol, DEF_AIPos, DEF_ASPos, DEF_Delay, IPOC), CRLF line ends.
constexpr char kTelegram[] =
    "<Rob TYPE=\"KUKA\">\r\n"
    "<RIst X=\"1234.5\" Y=\"-250.25\" Z=\"1800.0\" A=\"90.0\" B=\"-45.0\" "
    "C=\"180.0\"/>\r\n"
    "<RSol X=\"1234.0\" Y=\"-250.0\" Z=\"1799.0\" A=\"89.0\" B=\"-44.0\" "
    "C=\"179.0\"/>\r\n"
    "<AIPos A1=\"10.0\" A2=\"-90.0\" A3=\"90.0\" A4=\"0.0\" A5=\"45.0\" "
    "A6=\"-30.0\"/>\r\n"
    "<ASPos A1=\"10.5\" A2=\"-89.5\" A3=\"90.5\" A4=\"0.5\" A5=\"45.5\" "
    "A6=\"-29.5\"/>\r\n"
    "<Delay D=\"3\"/>\r\n"
    "<IPOC>4208050208</IPOC>\r\n"
    "</Rob>";

TEST(DecodeRobotState, DecodesEveryFieldInSi) {
  absl::StatusOr<RobotState> s = DecodeRobotState(kTelegram);
  ASSERT_TRUE(s.ok()) << s.status();
  EXPECT_EQ(s->type, "KUKA");
  EXPECT_EQ(s->ipoc, 4208050208u);
  ASSERT_TRUE(s->actual_pose.has_value());
  EXPECT_DOUBLE_EQ(s->actual_pose->x, 1.2345);  // 1234.5 mm
  EXPECT_DOUBLE_EQ(s->actual_pose->y, -0.25025);
  EXPECT_DOUBLE_EQ(s->actual_pose->z, 1.8);
  EXPECT_DOUBLE_EQ(s->actual_pose->a, kPi / 2);
  EXPECT_DOUBLE_EQ(s->actual_pose->b, -kPi / 4);
  EXPECT_DOUBLE_EQ(s->actual_pose->c, kPi);
  ASSERT_TRUE(s->setpoint_pose.has_value());
  EXPECT_DOUBLE_EQ(s->setpoint_pose->z, 1.799);
  EXPECT_DOUBLE_EQ(s->setpoint_pose->a, 89.0 * kDeg);
  ASSERT_TRUE(s->actual_axes.has_value());
  EXPECT_DOUBLE_EQ((*s->actual_axes)[0], 10.0 * kDeg);
  EXPECT_DOUBLE_EQ((*s->actual_axes)[1], -kPi / 2);
  EXPECT_DOUBLE_EQ((*s->actual_axes)[5], -kPi / 6);
  ASSERT_TRUE(s->setpoint_axes.has_value());
  EXPECT_DOUBLE_EQ((*s->setpoint_axes)[3], 0.5 * kDeg);
  ASSERT_TRUE(s->late_telegrams.has_value());
  EXPECT_EQ(*s->late_telegrams, 3);
}

TEST(DecodeRobotState, AttributeOrderWhitespaceQuotesAndUnknownsDoNotMatter) {
  constexpr char kXml[] =
      "<?xml version=\"1.0\"?>\n<!-- from a KRC4 -->\n"
      "<Rob Type='KUKA'>\n"
      "  <Mode M=\"1\"/>\n"
      "  <AIPos  A6 = '6' A5=\"5\"\tA4=\"4\" A3=\"3\" A2=\"2\" A1=\"1\" "
      "E1=\"0\" />\n"
      "  <Tech C11=\"0\"><Nested>x</Nested></Tech>\n"
      "  <IPOC>\n   17 \n</IPOC >\n"
      "</Rob >\n";
  absl::StatusOr<RobotState> s = DecodeRobotState(kXml);
  ASSERT_TRUE(s.ok()) << s.status();
  EXPECT_EQ(s->type, "KUKA");
  EXPECT_EQ(s->ipoc, 17u);
  ASSERT_TRUE(s->actual_axes.has_value());
  for (int i = 0; i < 6; ++i) {
    EXPECT_DOUBLE_EQ((*s->actual_axes)[i], (i + 1) * kDeg) << "A" << i + 1;
  }
  EXPECT_FALSE(s->actual_pose.has_value());
  EXPECT_FALSE(s->late_telegrams.has_value());
}

TEST(DecodeRobotState, MissingIpocIsAnError) {
  absl::StatusOr<RobotState> s =
      DecodeRobotState("<Rob TYPE=\"KUKA\"><Delay D=\"0\"/></Rob>");
  ASSERT_FALSE(s.ok());
  EXPECT_THAT(s.status().message(), HasSubstr("IPOC"));
}

TEST(DecodeRobotState, RejectsBadValues) {
  struct Case {
    const char* xml;
    const char* expect;
  };
  const Case cases[] = {
      {"<Rob><IPOC>12a</IPOC></Rob>", "not an unsigned"},
      {"<Rob><IPOC></IPOC></Rob>", "empty"},
      {"<Rob><IPOC>-1</IPOC></Rob>", "not an unsigned"},
      {"<Rob><IPOC>99999999999999999999</IPOC></Rob>", "overflows"},
      {"<Rob><IPOC>1</IPOC><IPOC>2</IPOC></Rob>", "twice"},
      {"<Rob><RIst X=\"1\" Y=\"2\" Z=\"abc\" A=\"0\" B=\"0\" C=\"0\"/>"
       "<IPOC>1</IPOC></Rob>",
       "<RIst> Z: 'abc' is not a number"},
      {"<Rob><RIst X=\"1\" Y=\"2\" Z=\"3\" A=\"0\" B=\"0\"/>"
       "<IPOC>1</IPOC></Rob>",
       "lacks attribute C"},
      {"<Rob><AIPos A1=\"nan\" A2=\"0\" A3=\"0\" A4=\"0\" A5=\"0\" A6=\"0\"/>"
       "<IPOC>1</IPOC></Rob>",
       "not finite"},
      {"<Rob><AIPos A1=\"\" A2=\"0\" A3=\"0\" A4=\"0\" A5=\"0\" A6=\"0\"/>"
       "<IPOC>1</IPOC></Rob>",
       "not a number"},
      {"<Rob><Delay D=\"x\"/><IPOC>1</IPOC></Rob>", "<Delay> D"},
      {"<Sen><IPOC>1</IPOC></Sen>", "expected <Rob>"},
      {"<Rob><IPOC>1</IPOC></Rbo>", "does not match"},
      {"<Rob><IPOC>1</IPOC>", "not closed"},
      {"<Rob a=\"1\" a=\"2\"><IPOC>1</IPOC></Rob>", "duplicate attribute"},
      {"<Rob><IPOC>1</IPOC></Rob><Rob/>", "after the root"},
      {"<!DOCTYPE x><Rob><IPOC>1</IPOC></Rob>", "DOCTYPE"},
      {"<Rob><IPOC>&foo;</IPOC></Rob>", "unknown entity"},
      {"", "expected the root"},
      {"garbage", "expected the root"},
  };
  for (const Case& c : cases) {
    absl::StatusOr<RobotState> s = DecodeRobotState(c.xml);
    ASSERT_FALSE(s.ok()) << c.xml;
    EXPECT_EQ(s.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_THAT(s.status().message(), HasSubstr(c.expect)) << c.xml;
  }
}

TEST(DecodeRobotState, RejectsOversizePacket) {
  std::string xml = "<Rob><IPOC>1</IPOC>";
  xml += std::string(kMaxPacketBytes, ' ');
  xml += "</Rob>";
  absl::StatusOr<RobotState> s = DecodeRobotState(xml);
  ASSERT_FALSE(s.ok());
  EXPECT_THAT(s.status().message(), HasSubstr("exceeds"));
}

TEST(DecodeRobotState, RejectsDeepNesting) {
  std::string xml = "<Rob>";
  for (int i = 0; i < 40; ++i) xml += "<a>";
  for (int i = 0; i < 40; ++i) xml += "</a>";
  xml += "<IPOC>1</IPOC></Rob>";
  absl::StatusOr<RobotState> s = DecodeRobotState(xml);
  ASSERT_FALSE(s.ok());
  EXPECT_THAT(s.status().message(), HasSubstr("nested deeper"));
}

TEST(DecodeRobotState, EveryTruncationFailsCleanly) {
  const std::string full = kTelegram;
  for (size_t n = 0; n < full.size(); ++n) {
    EXPECT_FALSE(DecodeRobotState(full.substr(0, n)).ok()) << n;
  }
}

TEST(DecodeRobotState, RandomGarbageNeverCrashes) {
  std::mt19937 rng(7);
  std::uniform_int_distribution<int> byte(0, 255);
  const std::string base = kTelegram;
  int parsed = 0;
  for (int trial = 0; trial < 2000; ++trial) {
    std::string s = base;
    int flips = 1 + trial % 5;
    for (int k = 0; k < flips; ++k) {
      s[rng() % s.size()] = static_cast<char>(byte(rng));
    }
    if (DecodeRobotState(s).ok()) ++parsed;
  }
  // Some flips land in values/whitespace and keep the telegram valid.
  EXPECT_LT(parsed, 2000);
}

TEST(EncodeSensorReply, WritesExactTelegram) {
  SensorReply r;
  r.axis_correction =
      AxisVector{1 * kDeg, -2 * kDeg, 0.5 * kDeg, 0, 0, -90 * kDeg};
  r.stop = false;
  r.ipoc = 4208050208u;
  absl::StatusOr<std::string> xml = EncodeSensorReply(r, {"ImFree", "Stop", 4});
  ASSERT_TRUE(xml.ok()) << xml.status();
  EXPECT_EQ(*xml,
            "<Sen Type=\"ImFree\">"
            "<AK A1=\"1.0000\" A2=\"-2.0000\" A3=\"0.5000\" A4=\"0.0000\" "
            "A5=\"0.0000\" A6=\"-90.0000\"/>"
            "<Stop>0</Stop>"
            "<IPOC>4208050208</IPOC></Sen>");
}

TEST(EncodeSensorReply, WritesRkorrMessageAndCustomStopName) {
  SensorReply r;
  r.cartesian_correction = CartesianPose{0.001, -0.0025, 0, 0, 0, kPi / 180};
  r.stop = true;
  r.message = "a<b";
  r.ipoc = 5;
  absl::StatusOr<std::string> xml =
      EncodeSensorReply(r, {"visforce", "STOP_RSI", 3});
  ASSERT_TRUE(xml.ok()) << xml.status();
  EXPECT_EQ(*xml,
            "<Sen Type=\"visforce\"><EStr>a&lt;b</EStr>"
            "<RKorr X=\"1.000\" Y=\"-2.500\" Z=\"0.000\" A=\"0.000\" "
            "B=\"0.000\" C=\"1.000\"/>"
            "<STOP_RSI>1</STOP_RSI><IPOC>5</IPOC></Sen>");
}

TEST(EncodeSensorReply, RejectsNonFiniteAndBadOptions) {
  SensorReply r;
  r.axis_correction = AxisVector{0, 0, std::nan(""), 0, 0, 0};
  absl::StatusOr<std::string> xml = EncodeSensorReply(r);
  ASSERT_FALSE(xml.ok());
  EXPECT_THAT(xml.status().message(), HasSubstr("AK A3"));
  EXPECT_FALSE(EncodeSensorReply(SensorReply{}, {"Im Free", "Stop", 6}).ok());
  EXPECT_FALSE(EncodeSensorReply(SensorReply{}, {"ImFree", "<x", 6}).ok());
  EXPECT_FALSE(EncodeSensorReply(SensorReply{}, {"ImFree", "Stop", 40}).ok());
}

TEST(RoundTrip, RobotStateThroughEncoderAndParser) {
  std::mt19937 rng(42);
  std::uniform_real_distribution<double> u(-3.0, 3.0);
  for (int trial = 0; trial < 100; ++trial) {
    RobotState in;
    in.type = "KUKA";
    in.actual_pose =
        CartesianPose{u(rng), u(rng), u(rng), u(rng), u(rng) / 2, u(rng)};
    in.actual_axes = AxisVector{u(rng), u(rng), u(rng), u(rng), u(rng), u(rng)};
    in.late_telegrams = trial;
    in.ipoc = 1000000u * trial + 4;
    absl::StatusOr<std::string> xml = EncodeRobotState(in, 9);
    ASSERT_TRUE(xml.ok()) << xml.status();
    absl::StatusOr<RobotState> out = DecodeRobotState(*xml);
    ASSERT_TRUE(out.ok()) << out.status();
    EXPECT_EQ(out->ipoc, in.ipoc);
    EXPECT_EQ(out->late_telegrams, in.late_telegrams);
    // 9 decimals of mm / deg: 1e-12 m, ~2e-11 rad.
    EXPECT_NEAR(out->actual_pose->x, in.actual_pose->x, 1e-12);
    EXPECT_NEAR(out->actual_pose->b, in.actual_pose->b, 1e-10);
    for (int i = 0; i < 6; ++i) {
      EXPECT_NEAR((*out->actual_axes)[i], (*in.actual_axes)[i], 1e-10);
    }
    EXPECT_FALSE(out->setpoint_pose.has_value());
  }
}

TEST(RoundTrip, SensorReplyThroughEncoderAndParser) {
  SensorReply in;
  in.axis_correction = AxisVector{0.01, -0.02, 0.03, -0.04, 0.05, -0.06};
  in.stop = true;
  in.message = "hi & bye";
  in.ipoc = 77;
  SensorReplyOptions opt{"ImFree", "Halt", 8};
  absl::StatusOr<std::string> xml = EncodeSensorReply(in, opt);
  ASSERT_TRUE(xml.ok());
  absl::StatusOr<SensorReply> out = DecodeSensorReply(*xml, opt);
  ASSERT_TRUE(out.ok()) << out.status();
  EXPECT_EQ(out->ipoc, 77u);
  EXPECT_TRUE(out->stop);
  EXPECT_EQ(out->message, "hi & bye");
  ASSERT_TRUE(out->axis_correction.has_value());
  EXPECT_NEAR((*out->axis_correction)[5], -0.06, 1e-9);
  EXPECT_FALSE(out->cartesian_correction.has_value());
  // A controller configured for another type string rejects the reply.
  EXPECT_FALSE(DecodeSensorReply(*xml, {"Other", "Halt", 8}).ok());
}

TEST(MiniXml, DecodesEntitiesAndCdata) {
  absl::StatusOr<XmlElement> e =
      ParseXml("<a k=\"&lt;&#65;&#x42;&amp;\">x<![CDATA[<y>]]>&gt;<b/></a>");
  ASSERT_TRUE(e.ok()) << e.status();
  EXPECT_EQ(*e->Attribute("k"), "<AB&");
  EXPECT_EQ(e->text, "x<y>>");
  ASSERT_EQ(e->children.size(), 1u);
  EXPECT_EQ(e->children[0].name, "b");
}

}  // namespace
}  // namespace visforce::drivers::rsi
