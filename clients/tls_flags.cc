#include "clients/tls_flags.h"

#include <cstdio>
#include <optional>
#include <string>

#include "absl/strings/strip.h"

namespace visforce::clients {

namespace sk = service_kit;

bool ConsumeTlsFlag(absl::string_view arg, sk::TlsClientOptions& files) {
  std::string* field = nullptr;
  if (absl::ConsumePrefix(&arg, "--cacert=")) {
    field = files.mutable_ca_file();
  } else if (absl::ConsumePrefix(&arg, "--cert=")) {
    field = files.mutable_cert_file();
  } else if (absl::ConsumePrefix(&arg, "--key=")) {
    field = files.mutable_key_file();
  } else if (absl::ConsumePrefix(&arg, "--servername=")) {
    field = files.mutable_server_name();
  }
  if (field == nullptr) return false;
  *field = std::string(arg);
  return true;
}

int UseClientTls(sk::TlsClientOptions files, bool insecure,
                 const sk::ClientTlsFieldNames& names) {
  // grpcurl without -cacert trusts the system's CAs; an empty CA file
  // name means the same to the loader below.
  if (files.ca_file().empty()) {
    files.set_ca_file("/etc/ssl/certs/ca-certificates.crt");
  }
  absl::StatusOr<std::optional<sk::ClientTls>> tls =
      sk::LoadClientTls(files, names);
  if (!tls.ok()) {
    std::fprintf(stderr, "%s\n", std::string(tls.status().message()).c_str());
    return 2;
  }
  (*tls)->verify_server = !insecure;
  sk::SetDefaultClientTls(*tls);
  return 0;
}

int UseTlsFlags(const sk::TlsClientOptions& files) {
  if (files.ca_file().empty()) {
    if (files.cert_file().empty() && files.key_file().empty() &&
        files.server_name().empty()) {
      return 0;
    }
    std::fprintf(stderr,
                 "--cert, --key and --servername need --cacert=FILE, the "
                 "CA the server's certificate is issued by\n");
    return 2;
  }
  return UseClientTls(files, /*insecure=*/false,
                      {"TLS", "--cacert", "--cert", "--key"});
}

}  // namespace visforce::clients
