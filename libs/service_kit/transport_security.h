// TLS for the suite's gRPC servers and clients (ServerOptions.tls and
// .client_tls), and the per-call check of client certificates
// (authentication) and of what they may call (authorization.h).
//
// A server with tls.client_ca_file asks clients for a certificate and checks
// it on every call itself (OpenSSL, against that CA, for client use, at the
// current time), so a missing or bad one is refused UNAUTHENTICATED with the
// reason ("certificate has expired", "unable to get local issuer
// certificate") rather than failing the TLS handshake with no word. A call
// its policy does not allow is refused PERMISSION_DENIED naming the identity
// and the method. Each refusal counts in
//   visforce_<service>_grpc_refused_total{service,method,reason}
// reason: no_certificate, invalid_certificate, not_allowed. Refused calls
// never reach a handler (nor grpc_requests_total). A certificate's verdict
// is remembered for up to 60 s (never past its expiry), so the calls of one
// connection do not each pay for the chain check (bench/tls_bench.cc).
// Revocation lists are not consulted.
#ifndef VISFORCE_LIBS_SERVICE_KIT_TRANSPORT_SECURITY_H_
#define VISFORCE_LIBS_SERVICE_KIT_TRANSPORT_SECURITY_H_

#include <grpcpp/security/auth_metadata_processor.h>
#include <grpcpp/security/credentials.h>
#include <grpcpp/security/server_credentials.h>

#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "absl/time/time.h"
#include "libs/service_kit/authorization.h"
#include "libs/service_kit/metrics.h"
#include "libs/service_kit/server_options.pb.h"

namespace visforce::service_kit {

// PEM text of a TLS listener, read from the files its options name.
struct ServerTls {
  std::string cert_chain_pem;
  std::string private_key_pem;
  std::string client_ca_pem;  // empty: clients are not asked for a cert
  bool require_client_cert = false;
};

// ServerOptions.tls: nullopt when TLS is off (no file named). Reads and
// checks the files (a certificate, its key, the CA); the error names the
// field ("server.tls.key_file: ...") and never quotes a file.
absl::StatusOr<std::optional<ServerTls>> LoadServerTls(
    const TlsServerOptions& options);

// What a client channel presents and trusts.
struct ClientTls {
  std::string ca_pem;  // empty: the system's CAs
  std::string cert_chain_pem;
  std::string private_key_pem;
  std::string server_name;    // empty: the address's host
  bool verify_server = true;  // false only for grpcurl -insecure
};

// TlsClientOptions: nullopt when TLS is off (no file named). `field`
// prefixes errors ("server.client_tls"; then "server.client_tls.ca_file:
// ...").
absl::StatusOr<std::optional<ClientTls>> LoadClientTls(
    const TlsClientOptions& options, absl::string_view field);
// Same, the errors naming each option as the caller spells it (the CLI's
// "--cacert", "--cert", "--key").
struct ClientTlsFieldNames {
  std::string all, ca_file, cert_file, key_file;
};
absl::StatusOr<std::optional<ClientTls>> LoadClientTls(
    const TlsClientOptions& options, const ClientTlsFieldNames& names);

// What CreateClientChannel(address) uses from now on (process-wide; set
// once at start-up by RunServiceMain and the CLI). nullopt = plain text.
void SetDefaultClientTls(std::optional<ClientTls> tls);

// True for 127.0.0.0/8, ::1 and "localhost".
bool IsLoopbackHost(absl::string_view host);

// A client certificate that verified: its CN and SAN DNS names.
struct PeerCertificate {
  std::string identity;            // the CN, else the first SAN DNS name
  std::vector<std::string> names;  // CN and every SAN DNS name
  absl::Time not_after;            // when the certificate expires
};

// Verifies client certificates against a CA bundle.
class ClientCertificateVerifier {
 public:
  // INVALID_ARGUMENT if `ca_pem` holds no certificate.
  static absl::StatusOr<ClientCertificateVerifier> Create(
      const std::string& ca_pem);
  // `leaf_pem`: the client's certificate; `chain_pem`: what it sent along
  // (intermediates; may repeat the leaf). UNAUTHENTICATED saying why.
  absl::StatusOr<PeerCertificate> Verify(const std::string& leaf_pem,
                                         const std::string& chain_pem) const;

 private:
  struct Store;
  std::shared_ptr<Store> store_;
};

// The credentials a ServiceHost listens with: TLS, and when the options ask
// for client certificates, the per-call check described at the top (its
// refusals counted in `metrics`).
absl::StatusOr<std::shared_ptr<grpc::ServerCredentials>> MakeServerCredentials(
    const ServerTls& tls, const std::optional<AuthorizationPolicy>& policy,
    Metrics& metrics);

// The channel credentials for `tls`.
std::shared_ptr<grpc::ChannelCredentials> MakeChannelCredentials(
    const ClientTls& tls);

}  // namespace visforce::service_kit

#endif  // VISFORCE_LIBS_SERVICE_KIT_TRANSPORT_SECURITY_H_
