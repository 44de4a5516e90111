#include "libs/service_kit/config.h"

#include <google/protobuf/io/tokenizer.h>
#include <google/protobuf/text_format.h>
#include <google/protobuf/util/json_util.h>
#include <sys/stat.h>

#include <cerrno>
#include <cstring>
#include <fstream>
#include <sstream>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/strip.h"

namespace visforce::service_kit {
namespace {

// Keeps the first error the text-format parser reports, with its position.
class FirstErrorCollector : public google::protobuf::io::ErrorCollector {
 public:
  void AddError(int line, google::protobuf::io::ColumnNumber column,
                const std::string& message) override {
    if (!error_.empty()) return;
    // The parser counts from 0; editors count from 1.
    error_ = absl::StrCat(line + 1, ":", column + 1, ": ", message);
  }
  const std::string& error() const { return error_; }

 private:
  std::string error_;
};

}  // namespace

absl::Status ParseOptionsText(absl::string_view text, absl::string_view name,
                              bool json, google::protobuf::Message* options) {
  if (json) {
    google::protobuf::util::JsonParseOptions parse_options;
    parse_options.ignore_unknown_fields = false;
    const auto status = google::protobuf::util::JsonStringToMessage(
        google::protobuf::StringPiece(text.data(), text.size()), options,
        parse_options);
    if (!status.ok()) {
      return absl::InvalidArgumentError(
          absl::StrCat(name, ": ", status.message().as_string()));
    }
    return absl::OkStatus();
  }
  FirstErrorCollector errors;
  google::protobuf::TextFormat::Parser parser;
  parser.RecordErrorsTo(&errors);
  parser.AllowUnknownField(false);
  parser.AllowUnknownExtension(false);
  if (!parser.MergeFromString(std::string(text), options)) {
    return absl::InvalidArgumentError(absl::StrCat(
        name, ":", errors.error().empty() ? " parse error" : errors.error()));
  }
  return absl::OkStatus();
}

absl::Status LoadOptionsFile(const std::string& path,
                             google::protobuf::Message* options,
                             absl::string_view kind) {
  // Say which: missing, a directory (read as empty before), or there but
  // unreadable (and why).
  struct stat st {};
  if (stat(path.c_str(), &st) != 0) {
    const int error = errno;
    if (error == ENOENT) {
      return absl::NotFoundError(
          absl::StrCat(path, ": cannot open ", kind, " file: no such file"));
    }
    return absl::FailedPreconditionError(absl::StrCat(
        path, ": cannot open ", kind, " file: ", std::strerror(error)));
  }
  if (S_ISDIR(st.st_mode)) {
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": is a directory; give the ", kind, " file in it"));
  }
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    return absl::FailedPreconditionError(absl::StrCat(
        path, ": cannot read ", kind, " file: ", std::strerror(errno),
        " (it exists; check its owner and mode)"));
  }
  std::stringstream buffer;
  buffer << in.rdbuf();
  if (in.bad()) {
    return absl::FailedPreconditionError(
        absl::StrCat(path, ": reading the ", kind, " file failed"));
  }
  const bool json = absl::EndsWith(path, ".json");
  return ParseOptionsText(buffer.str(), path, json, options);
}

absl::StatusOr<HostPort> ParseHostPort(absl::string_view address,
                                       absl::string_view field) {
  auto bad = [&](absl::string_view why) {
    return absl::InvalidArgumentError(absl::StrCat(
        field, ": \"", address, "\" is not HOST:PORT (", why, ")"));
  };
  HostPort out;
  absl::string_view port_text;
  if (absl::StartsWith(address, "[")) {
    const size_t close = address.find(']');
    if (close == absl::string_view::npos || close + 1 >= address.size() ||
        address[close + 1] != ':') {
      return bad("IPv6 form is [ADDR]:PORT");
    }
    out.host = std::string(address.substr(1, close - 1));
    port_text = address.substr(close + 2);
  } else {
    const size_t colon = address.rfind(':');
    if (colon == absl::string_view::npos) return bad("no port");
    out.host = std::string(address.substr(0, colon));
    port_text = address.substr(colon + 1);
    if (out.host.find(':') != std::string::npos) {
      return bad("write IPv6 addresses as [ADDR]:PORT");
    }
  }
  if (out.host.empty()) return bad("empty host");
  uint32_t port = 0;
  if (!absl::SimpleAtoi(port_text, &port) || port > 65535) {
    return bad("port must be 0-65535");
  }
  out.port = static_cast<uint16_t>(port);
  return out;
}

absl::Status CheckAddress(absl::string_view address, absl::string_view field) {
  return ParseHostPort(address, field).status();
}

}  // namespace visforce::service_kit
