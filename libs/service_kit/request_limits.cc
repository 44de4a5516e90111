#include "libs/service_kit/request_limits.h"

#include <cmath>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"

namespace visforce::service_kit {

std::string Echo(absl::string_view text) {
  size_t keep = text.size();
  if (keep > kMaxEchoBytes) {
    keep = kMaxEchoBytes;
    // Back up to the start of a UTF-8 character.
    while (keep > 0 &&
           (static_cast<unsigned char>(text[keep]) & 0xC0) == 0x80) {
      --keep;
    }
  }
  std::string out(text.substr(0, keep));
  for (char& c : out) {
    if (static_cast<unsigned char>(c) < 0x20 || c == 0x7f) c = '?';
  }
  if (keep < text.size()) absl::StrAppend(&out, "...(", text.size(), " bytes)");
  return out;
}

absl::Status CheckCount(absl::string_view field, size_t count, size_t max,
                        size_t min) {
  if (count > max) {
    return absl::InvalidArgumentError(absl::StrCat(
        field, ": ", count, " given, at most ", max, " are accepted"));
  }
  if (count < min) {
    return absl::InvalidArgumentError(absl::StrCat(
        field, ": ", count, " given, at least ", min, " are needed"));
  }
  return absl::OkStatus();
}

absl::Status CheckLength(absl::string_view field, absl::string_view text,
                         size_t max_bytes) {
  if (text.size() > max_bytes) {
    return absl::InvalidArgumentError(absl::StrCat(field, ": ", text.size(),
                                                   " bytes, at most ",
                                                   max_bytes, " are accepted"));
  }
  return absl::OkStatus();
}

absl::StatusOr<double> RequestSeconds(const google::protobuf::Duration& d,
                                      absl::string_view field, double fallback,
                                      double min_s, double max_s) {
  const double s = static_cast<double>(d.seconds()) + 1e-9 * d.nanos();
  if (s == 0) return fallback;
  if (s < min_s || s > max_s) {
    return absl::InvalidArgumentError(
        absl::StrFormat("%s: %g s is outside [%g, %g] s (unset = %g s)", field,
                        s, min_s, max_s, fallback));
  }
  return s;
}

absl::Status CheckRange(absl::string_view field, double value, double min,
                        double max, absl::string_view unit) {
  if (!(std::isfinite(value) && value >= min && value <= max)) {
    const std::string u = unit.empty() ? "" : absl::StrCat(" ", unit);
    return absl::InvalidArgumentError(absl::StrFormat(
        "%s: %g%s is outside [%g, %g]%s", field, value, u, min, max, u));
  }
  return absl::OkStatus();
}

}  // namespace visforce::service_kit
