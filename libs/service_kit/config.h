// Typed options from a text-proto or JSON file, and address parsing.
#ifndef VISFORCE_LIBS_SERVICE_KIT_CONFIG_H_
#define VISFORCE_LIBS_SERVICE_KIT_CONFIG_H_

#include <cstdint>
#include <string>
#include "absl/strings/string_view.h"

#include <google/protobuf/message.h>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace visforce::service_kit {

// Parses `path` into `options` (which keeps its defaults for fields the file
// does not set). A ".json" file is read as proto JSON; anything else
// (".textproto", ".pbtxt", ".txtpb", ...) as text proto. Unknown fields are
// errors. The error message is one line: "<path>:<line>:<col>: <reason>";
// a missing file is NotFound "<path>: cannot open <kind> file: no such
// file", one that is there but unreadable FAILED_PRECONDITION saying why
// (permission denied, ...), a directory INVALID_ARGUMENT (`kind`: what the
// file is to its reader, "config", "scenario").
absl::Status LoadOptionsFile(const std::string& path,
                             google::protobuf::Message* options,
                             absl::string_view kind = "config");

// Same, from text already in memory; `name` is used in messages.
absl::Status ParseOptionsText(absl::string_view text, absl::string_view name,
                              bool json, google::protobuf::Message* options);

struct HostPort {
  std::string host;
  uint16_t port = 0;
};

// "HOST:PORT", "[V6]:PORT"; port 0-65535. `field` names the option in the
// error ("server.listen: ...").
absl::StatusOr<HostPort> ParseHostPort(absl::string_view address,
                                       absl::string_view field);

// OK if `address` parses as HOST:PORT; the error names `field`.
absl::Status CheckAddress(absl::string_view address, absl::string_view field);

}  // namespace visforce::service_kit

#endif  // VISFORCE_LIBS_SERVICE_KIT_CONFIG_H_
