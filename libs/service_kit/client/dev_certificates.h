// Test support: certificates made at test time with scripts/dev-ca (never
// committed), for tests of TLS, mutual TLS and authorization.
#ifndef VISFORCE_LIBS_SERVICE_KIT_CLIENT_DEV_CERTIFICATES_H_
#define VISFORCE_LIBS_SERVICE_KIT_CLIENT_DEV_CERTIFICATES_H_

#include <string>
#include <vector>

#include "absl/status/statusor.h"

namespace visforce::service_kit::client {

// Runs scripts/dev-ca into "$TMPDIR/visforce_dev_certs_<uid>_<name>" (under
// a lock: test processes share the set of a name, and dev-ca only makes
// what is missing or about to expire), with NAME-expired certificates for
// each of `expired`. Returns the directory (files: ca.crt,
// <identity>.crt/.key; scripts/dev-ca). INTERNAL with the script's exit
// code if it fails.
absl::StatusOr<std::string> MakeDevCertificates(
    const std::string& name, const std::vector<std::string>& expired = {});

}  // namespace visforce::service_kit::client

#endif  // VISFORCE_LIBS_SERVICE_KIT_CLIENT_DEV_CERTIFICATES_H_
