#include "libs/service_kit/transport_security.h"

#include <grpcpp/create_channel.h>
#include <grpcpp/security/tls_certificate_provider.h>
#include <grpcpp/security/tls_certificate_verifier.h>
#include <grpcpp/security/tls_credentials_options.h>
#include <openssl/bio.h>
#include <openssl/err.h>
#include <openssl/pem.h>
#include <openssl/x509.h>
#include <openssl/x509v3.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <ctime>
#include <fstream>
#include <sstream>
#include <utility>

#include "absl/container/flat_hash_map.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/strip.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/clock.h"
#include "libs/service_kit/grpc_client_env.h"
#include "libs/service_kit/request_limits.h"

namespace visforce::service_kit {
namespace {

// PEM files are a few kB; a bigger one is not what the option should name.
constexpr std::streamoff kMaxPemBytes = 1 << 20;

struct BioFree {
  void operator()(BIO* b) const { BIO_free(b); }
};
struct X509Free {
  void operator()(X509* x) const { X509_free(x); }
};
struct KeyFree {
  void operator()(EVP_PKEY* k) const { EVP_PKEY_free(k); }
};
using Bio = std::unique_ptr<BIO, BioFree>;
using Cert = std::unique_ptr<X509, X509Free>;

Bio MemoryBio(const std::string& pem) {
  return Bio(BIO_new_mem_buf(pem.data(), static_cast<int>(pem.size())));
}

// Every certificate in `pem`, in order.
std::vector<Cert> ReadCertificates(const std::string& pem) {
  std::vector<Cert> out;
  Bio bio = MemoryBio(pem);
  while (X509* x = PEM_read_bio_X509(bio.get(), nullptr, nullptr, nullptr)) {
    out.emplace_back(x);
  }
  ERR_clear_error();  // the read that ends the loop leaves "no start line"
  return out;
}

absl::StatusOr<std::string> ReadPemFile(const std::string& path,
                                        absl::string_view field) {
  std::ifstream in(path, std::ios::binary | std::ios::ate);
  if (!in) {
    return absl::FailedPreconditionError(absl::StrCat(
        field, ": cannot read \"", Echo(path), "\": ", std::strerror(errno)));
  }
  if (const std::streamoff size = in.tellg(); size > kMaxPemBytes) {
    return absl::InvalidArgumentError(absl::StrCat(
        field, ": \"", Echo(path), "\" is ", static_cast<int64_t>(size),
        " bytes, more than a PEM file's ", static_cast<int64_t>(kMaxPemBytes)));
  }
  in.seekg(0);
  std::stringstream text;
  text << in.rdbuf();
  return text.str();
}

// A certificate file (>= 1 certificate) and, if `key_path` is set, the
// private key of its first certificate.
absl::Status CheckCertificateAndKey(const std::string& cert_pem,
                                    const std::string& cert_path,
                                    absl::string_view cert_field,
                                    const std::string* key_pem,
                                    const std::string& key_path,
                                    absl::string_view key_field) {
  std::vector<Cert> certs = ReadCertificates(cert_pem);
  if (certs.empty()) {
    return absl::InvalidArgumentError(absl::StrCat(
        cert_field, ": \"", Echo(cert_path), "\" holds no PEM certificate"));
  }
  if (key_pem == nullptr) return absl::OkStatus();
  Bio bio = MemoryBio(*key_pem);
  std::unique_ptr<EVP_PKEY, KeyFree> key(
      PEM_read_bio_PrivateKey(bio.get(), nullptr, nullptr, nullptr));
  ERR_clear_error();
  if (key == nullptr) {
    return absl::InvalidArgumentError(
        absl::StrCat(key_field, ": \"", Echo(key_path),
                     "\" holds no PEM private key (an unencrypted one)"));
  }
  if (X509_check_private_key(certs.front().get(), key.get()) != 1) {
    ERR_clear_error();
    return absl::InvalidArgumentError(absl::StrCat(
        key_field, ": \"", Echo(key_path),
        "\" is not the key of the certificate in \"", Echo(cert_path), "\""));
  }
  return absl::OkStatus();
}

std::string NameEntry(X509_NAME* name, int nid) {
  const int i = X509_NAME_get_index_by_NID(name, nid, -1);
  if (i < 0) return "";
  const ASN1_STRING* data =
      X509_NAME_ENTRY_get_data(X509_NAME_get_entry(name, i));
  return std::string(reinterpret_cast<const char*>(ASN1_STRING_get0_data(data)),
                     ASN1_STRING_length(data));
}

PeerCertificate NamesOf(X509* cert) {
  PeerCertificate peer;
  const std::string cn = NameEntry(X509_get_subject_name(cert), NID_commonName);
  if (!cn.empty()) peer.names.push_back(cn);
  auto* sans = static_cast<GENERAL_NAMES*>(
      X509_get_ext_d2i(cert, NID_subject_alt_name, nullptr, nullptr));
  for (int i = 0; sans != nullptr && i < sk_GENERAL_NAME_num(sans); ++i) {
    const GENERAL_NAME* san = sk_GENERAL_NAME_value(sans, i);
    if (san->type != GEN_DNS) continue;
    const ASN1_STRING* dns = san->d.dNSName;
    peer.names.emplace_back(
        reinterpret_cast<const char*>(ASN1_STRING_get0_data(dns)),
        ASN1_STRING_length(dns));
  }
  GENERAL_NAMES_free(sans);
  peer.identity = peer.names.empty() ? "" : peer.names.front();
  std::tm tm{};
  peer.not_after = ASN1_TIME_to_tm(X509_get0_notAfter(cert), &tm) == 1
                       ? absl::FromTimeT(timegm(&tm))
                       : absl::InfinitePast();
  return peer;
}

absl::Mutex default_client_mu;
std::optional<ClientTls>* default_client_tls
    ABSL_GUARDED_BY(default_client_mu) = nullptr;

// The per-call check (see the header): runs in gRPC's server auth filter,
// before the call reaches the interceptors and the handler.
class CertificateAuthProcessor : public grpc::AuthMetadataProcessor {
 public:
  CertificateAuthProcessor(ClientCertificateVerifier verifier,
                           bool require_client_cert,
                           std::optional<AuthorizationPolicy> policy,
                           CounterFamily refused)
      : verifier_(std::move(verifier)),
        require_client_cert_(require_client_cert || policy.has_value()),
        policy_(std::move(policy)),
        refused_(refused) {}

  bool IsBlocking() const override { return false; }

  grpc::Status Process(const InputMetadata& auth_metadata,
                       grpc::AuthContext* context, OutputMetadata*,
                       OutputMetadata*) override {
    const auto it = auth_metadata.find(":path");
    const std::string path =
        it == auth_metadata.end()
            ? std::string()
            : std::string(it->second.data(), it->second.size());
    if (IsOpenMethod(path)) return grpc::Status::OK;
    const std::string method(absl::StripPrefix(path, "/"));
    const auto leaf = context->FindPropertyValues("x509_pem_cert");
    if (leaf.empty()) {
      if (!require_client_cert_) return grpc::Status::OK;
      return Refuse(method, "no_certificate",
                    grpc::Status(grpc::StatusCode::UNAUTHENTICATED,
                                 absl::StrCat("no client certificate: ", method,
                                              " needs one issued by this "
                                              "cell's CA")));
    }
    std::string chain;
    for (const auto& c : context->FindPropertyValues("x509_pem_cert_chain")) {
      chain.append(c.data(), c.size());
    }
    absl::StatusOr<PeerCertificate> peer =
        Verify(std::string(leaf.front().data(), leaf.front().size()), chain);
    if (!peer.ok()) {
      return Refuse(method, "invalid_certificate",
                    grpc::Status(grpc::StatusCode::UNAUTHENTICATED,
                                 absl::StrCat(peer.status().message(), "; ",
                                              method, " needs a valid one")));
    }
    if (policy_.has_value() && !policy_->Allows(peer->names, path)) {
      return Refuse(method, "not_allowed",
                    grpc::Status(grpc::StatusCode::PERMISSION_DENIED,
                                 absl::StrCat("\"", Echo(peer->identity),
                                              "\" may not call ", method,
                                              " (server.authorization)")));
    }
    return grpc::Status::OK;
  }

 private:
  // How long a verdict is reused, and how many are kept (then all are
  // dropped: a burst of new certificates only costs their checks).
  static constexpr absl::Duration kVerdictLifetime = absl::Seconds(60);
  static constexpr size_t kMaxVerdicts = 1024;

  struct Verdict {
    absl::StatusOr<PeerCertificate> peer;
    absl::Time until;
  };

  // The verifier's answer, remembered per (certificate, chain).
  absl::StatusOr<PeerCertificate> Verify(const std::string& leaf,
                                         const std::string& chain) {
    const std::string key = absl::StrCat(leaf, "\n", chain);
    const absl::Time now = absl::Now();
    {
      absl::MutexLock lock(&mu_);
      const auto it = verdicts_.find(key);
      if (it != verdicts_.end() && now < it->second.until) {
        return it->second.peer;
      }
    }
    absl::StatusOr<PeerCertificate> peer = verifier_.Verify(leaf, chain);
    absl::Time until = now + kVerdictLifetime;
    if (peer.ok()) until = std::min(until, peer->not_after);
    absl::MutexLock lock(&mu_);
    if (verdicts_.size() >= kMaxVerdicts) verdicts_.clear();
    verdicts_[key] = Verdict{peer, until};
    return peer;
  }

  grpc::Status Refuse(const std::string& method, const char* reason,
                      grpc::Status status) {
    const size_t slash = method.rfind('/');
    refused_
        .With({{"service",
                slash == std::string::npos ? "" : method.substr(0, slash)},
               {"method",
                slash == std::string::npos ? method : method.substr(slash + 1)},
               {"reason", reason}})
        .Increment();
    return status;
  }

  ClientCertificateVerifier verifier_;
  bool require_client_cert_;
  std::optional<AuthorizationPolicy> policy_;
  CounterFamily refused_;
  absl::Mutex mu_;
  absl::flat_hash_map<std::string, Verdict> verdicts_ ABSL_GUARDED_BY(mu_);
};

}  // namespace

struct ClientCertificateVerifier::Store {
  ~Store() { X509_STORE_free(store); }
  X509_STORE* store = X509_STORE_new();
};

absl::StatusOr<ClientCertificateVerifier> ClientCertificateVerifier::Create(
    const std::string& ca_pem) {
  ClientCertificateVerifier verifier;
  verifier.store_ = std::make_shared<Store>();
  std::vector<Cert> cas = ReadCertificates(ca_pem);
  if (cas.empty()) {
    return absl::InvalidArgumentError("no PEM CA certificate");
  }
  for (const Cert& ca : cas)
    X509_STORE_add_cert(verifier.store_->store, ca.get());
  return verifier;
}

absl::StatusOr<PeerCertificate> ClientCertificateVerifier::Verify(
    const std::string& leaf_pem, const std::string& chain_pem) const {
  std::vector<Cert> leaf = ReadCertificates(leaf_pem);
  if (leaf.empty()) {
    return absl::UnauthenticatedError("client certificate unreadable");
  }
  std::vector<Cert> chain = ReadCertificates(chain_pem);
  STACK_OF(X509)* untrusted = sk_X509_new_null();
  for (const Cert& c : chain) sk_X509_push(untrusted, c.get());
  X509_STORE_CTX* ctx = X509_STORE_CTX_new();
  X509_STORE_CTX_init(ctx, store_->store, leaf.front().get(), untrusted);
  X509_STORE_CTX_set_purpose(ctx, X509_PURPOSE_SSL_CLIENT);
  const bool ok = X509_verify_cert(ctx) == 1;
  const int error = X509_STORE_CTX_get_error(ctx);
  X509_STORE_CTX_free(ctx);
  sk_X509_free(untrusted);
  ERR_clear_error();
  PeerCertificate peer = NamesOf(leaf.front().get());
  if (!ok) {
    return absl::UnauthenticatedError(
        absl::StrCat("client certificate \"", Echo(peer.identity),
                     "\" refused: ", X509_verify_cert_error_string(error)));
  }
  if (peer.names.empty()) {
    return absl::UnauthenticatedError(
        "client certificate refused: it names no one (no CN, no SAN DNS)");
  }
  return peer;
}

absl::StatusOr<std::optional<ServerTls>> LoadServerTls(
    const TlsServerOptions& options) {
  if (options.cert_file().empty() && options.key_file().empty()) {
    if (!options.client_ca_file().empty() || options.require_client_cert()) {
      return absl::InvalidArgumentError(
          "server.tls: client_ca_file and require_client_cert need TLS: set "
          "cert_file and key_file too");
    }
    return std::nullopt;
  }
  if (options.cert_file().empty() || options.key_file().empty()) {
    return absl::InvalidArgumentError(
        "server.tls: set both cert_file and key_file (or neither, for plain "
        "text)");
  }
  if (options.require_client_cert() && options.client_ca_file().empty()) {
    return absl::InvalidArgumentError(
        "server.tls.require_client_cert: needs client_ca_file, the CA client "
        "certificates must be issued by");
  }
  ServerTls tls;
  tls.require_client_cert = options.require_client_cert();
  auto cert = ReadPemFile(options.cert_file(), "server.tls.cert_file");
  if (!cert.ok()) return cert.status();
  auto key = ReadPemFile(options.key_file(), "server.tls.key_file");
  if (!key.ok()) return key.status();
  if (auto s = CheckCertificateAndKey(
          *cert, options.cert_file(), "server.tls.cert_file", &*key,
          options.key_file(), "server.tls.key_file");
      !s.ok()) {
    return s;
  }
  tls.cert_chain_pem = *std::move(cert);
  tls.private_key_pem = *std::move(key);
  if (!options.client_ca_file().empty()) {
    auto ca =
        ReadPemFile(options.client_ca_file(), "server.tls.client_ca_file");
    if (!ca.ok()) return ca.status();
    if (auto s = CheckCertificateAndKey(*ca, options.client_ca_file(),
                                        "server.tls.client_ca_file", nullptr,
                                        "", "");
        !s.ok()) {
      return s;
    }
    tls.client_ca_pem = *std::move(ca);
  }
  return tls;
}

absl::StatusOr<std::optional<ClientTls>> LoadClientTls(
    const TlsClientOptions& options, absl::string_view field) {
  const std::string f(field);
  return LoadClientTls(options,
                       ClientTlsFieldNames{f, f + ".ca_file", f + ".cert_file",
                                           f + ".key_file"});
}

absl::StatusOr<std::optional<ClientTls>> LoadClientTls(
    const TlsClientOptions& options, const ClientTlsFieldNames& names) {
  const std::string& f = names.all;
  if (options.ca_file().empty()) {
    if (!options.cert_file().empty() || !options.key_file().empty() ||
        !options.server_name().empty()) {
      return absl::InvalidArgumentError(absl::StrCat(
          f,
          ": cert_file, key_file and server_name need TLS: set ca_file, "
          "the CA the servers' certificates are issued by"));
    }
    return std::nullopt;
  }
  if (options.cert_file().empty() != options.key_file().empty()) {
    return absl::InvalidArgumentError(absl::StrCat(
        f,
        ": set both cert_file and key_file (a client certificate), or "
        "neither"));
  }
  ClientTls tls;
  tls.server_name = options.server_name();
  auto ca = ReadPemFile(options.ca_file(), names.ca_file);
  if (!ca.ok()) return ca.status();
  if (auto s = CheckCertificateAndKey(*ca, options.ca_file(), names.ca_file,
                                      nullptr, "", "");
      !s.ok()) {
    return s;
  }
  tls.ca_pem = *std::move(ca);
  if (!options.cert_file().empty()) {
    auto cert = ReadPemFile(options.cert_file(), names.cert_file);
    if (!cert.ok()) return cert.status();
    auto key = ReadPemFile(options.key_file(), names.key_file);
    if (!key.ok()) return key.status();
    if (auto s =
            CheckCertificateAndKey(*cert, options.cert_file(), names.cert_file,
                                   &*key, options.key_file(), names.key_file);
        !s.ok()) {
      return s;
    }
    tls.cert_chain_pem = *std::move(cert);
    tls.private_key_pem = *std::move(key);
  }
  return tls;
}

void SetDefaultClientTls(std::optional<ClientTls> tls) {
  absl::MutexLock lock(&default_client_mu);
  delete default_client_tls;
  default_client_tls = new std::optional<ClientTls>(std::move(tls));
}

bool IsLoopbackHost(absl::string_view host) {
  return host == "localhost" || host == "::1" || absl::StartsWith(host, "127.");
}

absl::StatusOr<std::shared_ptr<grpc::ServerCredentials>> MakeServerCredentials(
    const ServerTls& tls, const std::optional<AuthorizationPolicy>& policy,
    Metrics& metrics) {
  if (policy.has_value() && tls.client_ca_pem.empty()) {
    return absl::InvalidArgumentError(
        "server.authorization: needs server.tls.client_ca_file (identities "
        "come from client certificates)");
  }
  // Certificates are asked for but verified per call (the processor), so a
  // bad one gets UNAUTHENTICATED with the reason, not a failed handshake.
  grpc::SslServerCredentialsOptions options(
      tls.client_ca_pem.empty()
          ? GRPC_SSL_DONT_REQUEST_CLIENT_CERTIFICATE
          : GRPC_SSL_REQUEST_CLIENT_CERTIFICATE_BUT_DONT_VERIFY);
  options.pem_root_certs = tls.client_ca_pem;
  options.pem_key_cert_pairs.push_back(
      {tls.private_key_pem, tls.cert_chain_pem});
  std::shared_ptr<grpc::ServerCredentials> credentials =
      grpc::SslServerCredentials(options);
  if (!tls.client_ca_pem.empty()) {
    auto verifier = ClientCertificateVerifier::Create(tls.client_ca_pem);
    if (!verifier.ok()) return verifier.status();
    credentials->SetAuthMetadataProcessor(
        std::make_shared<CertificateAuthProcessor>(
            *std::move(verifier), tls.require_client_cert, policy,
            metrics.AddCounter("grpc_refused_total",
                               "RPCs refused before any handler: no or an "
                               "invalid client certificate, or a method the "
                               "caller may not call; by service, method and "
                               "reason.")));
  }
  return credentials;
}

std::shared_ptr<grpc::ChannelCredentials> MakeChannelCredentials(
    const ClientTls& tls) {
  if (!tls.verify_server) {
    grpc::experimental::TlsChannelCredentialsOptions options;
    options.set_verify_server_certs(false);
    options.set_check_call_host(false);
    options.set_certificate_verifier(
        std::make_shared<grpc::experimental::NoOpCertificateVerifier>());
    if (!tls.cert_chain_pem.empty()) {
      options.set_certificate_provider(
          std::make_shared<grpc::experimental::StaticDataCertificateProvider>(
              std::vector<grpc::experimental::IdentityKeyCertPair>{
                  {tls.private_key_pem, tls.cert_chain_pem}}));
      options.watch_identity_key_cert_pairs();
    }
    return grpc::experimental::TlsCredentials(options);
  }
  grpc::SslCredentialsOptions options;
  options.pem_root_certs = tls.ca_pem;
  options.pem_private_key = tls.private_key_pem;
  options.pem_cert_chain = tls.cert_chain_pem;
  return grpc::SslCredentials(options);
}

std::shared_ptr<grpc::Channel> CreateClientChannel(const std::string& address,
                                                   const ClientTls* tls) {
  if (tls == nullptr) {
    return grpc::CreateChannel(address, grpc::InsecureChannelCredentials());
  }
  grpc::ChannelArguments args;
  if (!tls->server_name.empty())
    args.SetSslTargetNameOverride(tls->server_name);
  return grpc::CreateCustomChannel(address, MakeChannelCredentials(*tls), args);
}

std::shared_ptr<grpc::Channel> CreateClientChannel(const std::string& address) {
  std::optional<ClientTls> tls;
  {
    absl::MutexLock lock(&default_client_mu);
    if (default_client_tls != nullptr) tls = *default_client_tls;
  }
  return CreateClientChannel(address, tls.has_value() ? &*tls : nullptr);
}

}  // namespace visforce::service_kit
