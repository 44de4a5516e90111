#include "libs/service_kit/client/dev_certificates.h"

#include <fcntl.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cstdlib>
#include <ctime>
#include <fstream>
#include <sstream>

#include "absl/strings/str_cat.h"

namespace visforce::service_kit::client {
namespace {

std::string ReadAll(const std::string& path) {
  std::ifstream in(path);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

}  // namespace

absl::StatusOr<std::string> MakeDevCertificates(
    const std::string& name, const std::vector<std::string>& expired) {
  const char* tmp = std::getenv("TMPDIR");
  const std::string dir =
      absl::StrCat(tmp != nullptr ? tmp : "/tmp", "/visforce_dev_certs_",
                   getuid(), "_", name);
  // One set per name, shared by the test processes ctest runs in parallel
  // (one at a time makes it; dev-ca keeps what is still valid), so only the
  // first pays for the keys.
  const int lock = open((dir + ".lock").c_str(), O_CREAT | O_RDWR, 0600);
  if (lock < 0 || flock(lock, LOCK_EX) != 0) {
    if (lock >= 0) close(lock);
    return absl::InternalError(absl::StrCat("cannot lock ", dir, ".lock"));
  }
  std::string command =
      absl::StrCat(VISFORCE_SOURCE_DIR, "/scripts/dev-ca '", dir, "'");
  for (const std::string& e : expired) {
    absl::StrAppend(&command, " --expired '", e, "'");
  }
  // Made by this very command less than a day ago: nothing can be due
  // (dev-ca reissues within 30 days of expiry), skip its ~40 openssl runs.
  const std::string made = dir + ".made";
  struct stat st {};
  int rc = 0;
  if (stat(made.c_str(), &st) != 0 || time(nullptr) - st.st_mtime > 86400 ||
      ReadAll(made) != command ||
      access((dir + "/ca.crt").c_str(), R_OK) != 0) {
    rc = std::system((command + " >/dev/null").c_str());
    if (rc == 0) std::ofstream(made) << command;
  }
  flock(lock, LOCK_UN);
  close(lock);
  if (rc != 0) {
    return absl::InternalError(
        absl::StrCat("scripts/dev-ca failed (status ", rc, "): ", command));
  }
  return dir;
}

}  // namespace visforce::service_kit::client
