#include "libs/drivers/rsi/rsi_codec.h"

#include <cmath>
#include <limits>
#include <utility>

#include "absl/status/status.h"
#include "absl/strings/ascii.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "libs/drivers/rsi/mini_xml.h"

namespace visforce::drivers::rsi {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kRadPerDeg = kPi / 180.0;
constexpr double kMetrePerMm = 1e-3;

constexpr std::array<const char*, 6> kPoseKeys = {"X", "Y", "Z", "A", "B", "C"};
constexpr std::array<const char*, 6> kAxisKeys = {"A1", "A2", "A3",
                                                  "A4", "A5", "A6"};

absl::Status CheckSize(absl::string_view xml) {
  if (xml.size() > kMaxPacketBytes) {
    return absl::InvalidArgumentError(
        absl::StrCat("RSI telegram of ", xml.size(),
                     " bytes exceeds the limit of ", kMaxPacketBytes));
  }
  return absl::OkStatus();
}

absl::StatusOr<double> ParseNumber(absl::string_view text,
                                   absl::string_view what) {
  absl::string_view t = absl::StripAsciiWhitespace(text);
  double v = 0;
  if (t.empty() || !absl::SimpleAtod(t, &v)) {
    return absl::InvalidArgumentError(
        absl::StrCat(what, ": '", text, "' is not a number"));
  }
  if (!std::isfinite(v)) {
    return absl::InvalidArgumentError(
        absl::StrCat(what, ": '", text, "' is not finite"));
  }
  return v;
}

absl::StatusOr<uint64_t> ParseUnsigned(absl::string_view text,
                                       absl::string_view what) {
  absl::string_view t = absl::StripAsciiWhitespace(text);
  if (t.empty()) {
    return absl::InvalidArgumentError(absl::StrCat(what, " is empty"));
  }
  uint64_t v = 0;
  for (char c : t) {
    if (c < '0' || c > '9') {
      return absl::InvalidArgumentError(absl::StrCat(
          what, ": '", text, "' is not an unsigned decimal integer"));
    }
    uint64_t d = static_cast<uint64_t>(c - '0');
    if (v > (std::numeric_limits<uint64_t>::max() - d) / 10) {
      return absl::InvalidArgumentError(
          absl::StrCat(what, ": '", text, "' overflows 64 bits"));
    }
    v = v * 10 + d;
  }
  return v;
}

absl::StatusOr<double> RequiredAttribute(const XmlElement& e, const char* key) {
  const std::string* value = e.Attribute(key);
  if (value == nullptr) {
    return absl::InvalidArgumentError(absl::StrCat(
        "<", e.name, "> at byte ", e.offset, " lacks attribute ", key));
  }
  return ParseNumber(*value, absl::StrCat("<", e.name, "> ", key));
}

absl::StatusOr<CartesianPose> ParsePose(const XmlElement& e) {
  std::array<double, 6> v{};
  for (size_t i = 0; i < 6; ++i) {
    absl::StatusOr<double> d = RequiredAttribute(e, kPoseKeys[i]);
    if (!d.ok()) return d.status();
    v[i] = *d;
  }
  CartesianPose p;
  p.x = v[0] * kMetrePerMm;
  p.y = v[1] * kMetrePerMm;
  p.z = v[2] * kMetrePerMm;
  p.a = v[3] * kRadPerDeg;
  p.b = v[4] * kRadPerDeg;
  p.c = v[5] * kRadPerDeg;
  return p;
}

absl::StatusOr<AxisVector> ParseAxes(const XmlElement& e) {
  AxisVector q{};
  for (size_t i = 0; i < 6; ++i) {
    absl::StatusOr<double> d = RequiredAttribute(e, kAxisKeys[i]);
    if (!d.ok()) return d.status();
    q[i] = *d * kRadPerDeg;
  }
  return q;
}

// Sets *slot from parse(e), failing on a second occurrence of the element.
template <typename T, typename F>
absl::Status Once(const XmlElement& e, std::optional<T>* slot, F parse) {
  if (slot->has_value()) {
    return absl::InvalidArgumentError(absl::StrCat(
        "element <", e.name, "> appears twice (again at byte ", e.offset, ")"));
  }
  absl::StatusOr<T> v = parse(e);
  if (!v.ok()) return v.status();
  *slot = *std::move(v);
  return absl::OkStatus();
}

absl::StatusOr<uint64_t> ParseIpocElement(const XmlElement& e) {
  if (!e.children.empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat("<IPOC> at byte ", e.offset, " has child elements"));
  }
  return ParseUnsigned(e.text, "<IPOC>");
}

absl::Status CheckFinite(double v, absl::string_view what) {
  if (!std::isfinite(v)) {
    return absl::InvalidArgumentError(
        absl::StrCat(what, " is not finite (", v, ")"));
  }
  return absl::OkStatus();
}

absl::Status AppendPose(absl::string_view tag, const CartesianPose& p,
                        int decimals, std::string* out) {
  const std::array<double, 6> wire = {p.x / kMetrePerMm, p.y / kMetrePerMm,
                                      p.z / kMetrePerMm, p.a / kRadPerDeg,
                                      p.b / kRadPerDeg,  p.c / kRadPerDeg};
  absl::StrAppend(out, "<", tag);
  for (size_t i = 0; i < 6; ++i) {
    if (absl::Status s =
            CheckFinite(wire[i], absl::StrCat(tag, " ", kPoseKeys[i]));
        !s.ok()) {
      return s;
    }
    absl::StrAppend(out, " ", kPoseKeys[i], "=\"",
                    absl::StrFormat("%.*f", decimals, wire[i]), "\"");
  }
  absl::StrAppend(out, "/>");
  return absl::OkStatus();
}

absl::Status AppendAxes(absl::string_view tag, const AxisVector& q,
                        int decimals, std::string* out) {
  absl::StrAppend(out, "<", tag);
  for (size_t i = 0; i < 6; ++i) {
    double deg = q[i] / kRadPerDeg;
    if (absl::Status s = CheckFinite(deg, absl::StrCat(tag, " ", kAxisKeys[i]));
        !s.ok()) {
      return s;
    }
    absl::StrAppend(out, " ", kAxisKeys[i], "=\"",
                    absl::StrFormat("%.*f", decimals, deg), "\"");
  }
  absl::StrAppend(out, "/>");
  return absl::OkStatus();
}

absl::Status CheckDecimals(int decimals) {
  if (decimals < 0 || decimals > 12) {
    return absl::InvalidArgumentError(
        absl::StrCat("decimals must be in [0, 12], got ", decimals));
  }
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<RobotState> DecodeRobotState(absl::string_view xml) {
  if (absl::Status s = CheckSize(xml); !s.ok()) return s;
  absl::StatusOr<XmlElement> root = ParseXml(xml);
  if (!root.ok()) return root.status();
  if (root->name != "Rob") {
    return absl::InvalidArgumentError(absl::StrCat(
        "RSI telegram root is <", root->name, ">, expected <Rob>"));
  }
  RobotState state;
  if (const std::string* type = root->AttributeIgnoreCase("TYPE")) {
    state.type = *type;
  }
  std::optional<uint64_t> ipoc;
  for (const XmlElement& e : root->children) {
    absl::Status s;
    if (e.name == "RIst") {
      s = Once(e, &state.actual_pose, ParsePose);
    } else if (e.name == "RSol") {
      s = Once(e, &state.setpoint_pose, ParsePose);
    } else if (e.name == "AIPos") {
      s = Once(e, &state.actual_axes, ParseAxes);
    } else if (e.name == "ASPos") {
      s = Once(e, &state.setpoint_axes, ParseAxes);
    } else if (e.name == "Delay") {
      s = Once(e, &state.late_telegrams,
               [](const XmlElement& d) -> absl::StatusOr<int64_t> {
                 const std::string* v = d.Attribute("D");
                 if (v == nullptr) {
                   return absl::InvalidArgumentError(absl::StrCat(
                       "<Delay> at byte ", d.offset, " lacks attribute D"));
                 }
                 absl::StatusOr<uint64_t> n = ParseUnsigned(*v, "<Delay> D");
                 if (!n.ok()) return n.status();
                 if (*n > static_cast<uint64_t>(
                              std::numeric_limits<int64_t>::max())) {
                   return absl::InvalidArgumentError("<Delay> D too large");
                 }
                 return static_cast<int64_t>(*n);
               });
    } else if (e.name == "IPOC") {
      s = Once(e, &ipoc, ParseIpocElement);
    }
    if (!s.ok()) return s;
  }
  if (!ipoc.has_value()) {
    return absl::InvalidArgumentError(
        "RSI telegram has no <IPOC>; it cannot be answered");
  }
  state.ipoc = *ipoc;
  return state;
}

absl::StatusOr<std::string> EncodeSensorReply(
    const SensorReply& reply, const SensorReplyOptions& options) {
  if (!IsXmlName(options.stop_element)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "stop element name '", options.stop_element, "' is not an XML name"));
  }
  if (!IsXmlName(options.type)) {
    return absl::InvalidArgumentError(
        absl::StrCat("sensor type '", options.type,
                     "' must be a plain name ([A-Za-z_][A-Za-z0-9_.-]*)"));
  }
  if (absl::Status s = CheckDecimals(options.decimals); !s.ok()) return s;
  std::string out;
  out.reserve(256);
  absl::StrAppend(&out, "<Sen Type=\"", options.type, "\">");
  if (!reply.message.empty()) {
    absl::StrAppend(&out, "<EStr>", XmlEscape(reply.message), "</EStr>");
  }
  if (reply.cartesian_correction.has_value()) {
    if (absl::Status s = AppendPose("RKorr", *reply.cartesian_correction,
                                    options.decimals, &out);
        !s.ok()) {
      return s;
    }
  }
  if (reply.axis_correction.has_value()) {
    if (absl::Status s =
            AppendAxes("AK", *reply.axis_correction, options.decimals, &out);
        !s.ok()) {
      return s;
    }
  }
  absl::StrAppend(&out, "<", options.stop_element, ">", reply.stop ? 1 : 0,
                  "</", options.stop_element, ">");
  absl::StrAppend(&out, "<IPOC>", reply.ipoc, "</IPOC></Sen>");
  if (out.size() > kMaxPacketBytes) {
    return absl::InvalidArgumentError(
        absl::StrCat("reply of ", out.size(), " bytes exceeds ",
                     kMaxPacketBytes, " (shorten the message)"));
  }
  return out;
}

absl::StatusOr<std::string> EncodeRobotState(const RobotState& state,
                                             int decimals) {
  if (absl::Status s = CheckDecimals(decimals); !s.ok()) return s;
  std::string type = state.type.empty() ? "KUKA" : state.type;
  std::string out;
  out.reserve(512);
  absl::StrAppend(&out, "<Rob TYPE=\"", XmlEscape(type), "\">");
  if (state.actual_pose.has_value()) {
    if (absl::Status s = AppendPose("RIst", *state.actual_pose, decimals, &out);
        !s.ok()) {
      return s;
    }
  }
  if (state.setpoint_pose.has_value()) {
    if (absl::Status s =
            AppendPose("RSol", *state.setpoint_pose, decimals, &out);
        !s.ok()) {
      return s;
    }
  }
  if (state.actual_axes.has_value()) {
    if (absl::Status s =
            AppendAxes("AIPos", *state.actual_axes, decimals, &out);
        !s.ok()) {
      return s;
    }
  }
  if (state.setpoint_axes.has_value()) {
    if (absl::Status s =
            AppendAxes("ASPos", *state.setpoint_axes, decimals, &out);
        !s.ok()) {
      return s;
    }
  }
  if (state.late_telegrams.has_value()) {
    if (*state.late_telegrams < 0) {
      return absl::InvalidArgumentError("late_telegrams must be >= 0");
    }
    absl::StrAppend(&out, "<Delay D=\"", *state.late_telegrams, "\"/>");
  }
  absl::StrAppend(&out, "<IPOC>", state.ipoc, "</IPOC></Rob>");
  if (out.size() > kMaxPacketBytes) {
    return absl::InvalidArgumentError("robot telegram too large");
  }
  return out;
}

absl::StatusOr<SensorReply> DecodeSensorReply(
    absl::string_view xml, const SensorReplyOptions& options) {
  if (absl::Status s = CheckSize(xml); !s.ok()) return s;
  absl::StatusOr<XmlElement> root = ParseXml(xml);
  if (!root.ok()) return root.status();
  if (root->name != "Sen") {
    return absl::InvalidArgumentError(
        absl::StrCat("RSI reply root is <", root->name, ">, expected <Sen>"));
  }
  const std::string* type = root->AttributeIgnoreCase("Type");
  if (type != nullptr && *type != options.type) {
    return absl::InvalidArgumentError(
        absl::StrCat("RSI reply Type is '", *type,
                     "', the controller expects '", options.type, "'"));
  }
  SensorReply reply;
  std::optional<uint64_t> ipoc;
  std::optional<bool> stop;
  std::optional<std::string> message;
  for (const XmlElement& e : root->children) {
    absl::Status s;
    if (e.name == "AK") {
      s = Once(e, &reply.axis_correction, ParseAxes);
    } else if (e.name == "RKorr") {
      s = Once(e, &reply.cartesian_correction, ParsePose);
    } else if (e.name == options.stop_element) {
      s = Once(e, &stop, [](const XmlElement& x) -> absl::StatusOr<bool> {
        absl::string_view t = absl::StripAsciiWhitespace(x.text);
        if (t == "0") return false;
        if (t == "1") return true;
        return absl::InvalidArgumentError(absl::StrCat(
            "<", x.name, "> must hold 0 or 1, got '", x.text, "'"));
      });
    } else if (e.name == "EStr") {
      s = Once(e, &message,
               [](const XmlElement& x) -> absl::StatusOr<std::string> {
                 return x.text;
               });
    } else if (e.name == "IPOC") {
      s = Once(e, &ipoc, ParseIpocElement);
    }
    if (!s.ok()) return s;
  }
  if (!ipoc.has_value()) {
    return absl::InvalidArgumentError("RSI reply has no <IPOC>");
  }
  reply.ipoc = *ipoc;
  reply.stop = stop.value_or(false);
  reply.message = message.value_or("");
  return reply;
}

}  // namespace visforce::drivers::rsi
