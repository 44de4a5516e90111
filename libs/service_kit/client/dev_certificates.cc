#include "libs/service_kit/client/dev_certificates.h"

#include <unistd.h>

#include <cstdlib>
#include <filesystem>

#include "absl/strings/str_cat.h"

namespace visforce::service_kit::client {

absl::StatusOr<std::string> MakeDevCertificates(
    const std::string& name, const std::vector<std::string>& expired) {
  const char* tmp = std::getenv("TMPDIR");
  const std::string dir = absl::StrCat(tmp != nullptr ? tmp : "/tmp", "/",
                                       getpid(), "_", name);
  std::error_code ignored;
  std::filesystem::remove_all(dir, ignored);
  std::string command =
      absl::StrCat(VISFORCE_SOURCE_DIR, "/scripts/dev-ca '", dir, "'");
  for (const std::string& e : expired) {
    absl::StrAppend(&command, " --expired '", e, "'");
  }
  absl::StrAppend(&command, " >/dev/null");
  const int rc = std::system(command.c_str());
  if (rc != 0) {
    return absl::InternalError(
        absl::StrCat("scripts/dev-ca failed (status ", rc, "): ", command));
  }
  return dir;
}

}  // namespace visforce::service_kit::client
