// What TLS and the per-call client-certificate check cost a unary RPC: a
// ServiceHost serving a stand-in MotionService/GetState on loopback, called
// back to back on one channel in three modes: plain text, TLS (no client
// certificate asked), and mutual TLS with the default authorization (each
// call verifies the certificate chain and checks the rules,
// libs/service_kit/transport_security.h). Prints the median and the 99th
// percentile per call. Certificates from scripts/dev-ca, made at start.
// Not a test: numbers depend on the machine and its load.
// Usage: tls_bench [CALLS]   (default 2000)

#include <grpcpp/grpcpp.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "libs/service_kit/client/dev_certificates.h"
#include "libs/service_kit/grpc_client_env.h"
#include "libs/service_kit/service_host.h"
#include "libs/service_kit/transport_security.h"
#include "visforce/v1/motion.grpc.pb.h"

namespace {

namespace sk = visforce::service_kit;
namespace v1 = visforce::v1;

class Motion : public v1::MotionService::Service {
  grpc::Status GetState(grpc::ServerContext*, const v1::GetStateRequest*,
                        v1::RobotState*) override {
    return grpc::Status::OK;
  }
};

struct Mode {
  const char* name;
  bool tls, client_cert;
};

int Run(const Mode& mode, const std::string& certs, int calls) {
  Motion motion;
  sk::ServiceHost host("motion");
  host.AddService(&motion, v1::MotionService::service_full_name());
  std::optional<sk::ClientTls> client;
  if (mode.tls) {
    sk::TlsServerOptions server;
    server.set_cert_file(certs + "/motion.crt");
    server.set_key_file(certs + "/motion.key");
    if (mode.client_cert) server.set_client_ca_file(certs + "/ca.crt");
    auto tls = sk::LoadServerTls(server);
    std::optional<sk::AuthorizationPolicy> policy;
    if (mode.client_cert) policy = *sk::AuthorizationPolicy::Create({});
    if (!tls.ok()) {
      std::fprintf(stderr, "%s\n", std::string(tls.status().message()).c_str());
      return 1;
    }
    host.SetSecurity(*tls, policy);
    sk::TlsClientOptions c;
    c.set_ca_file(certs + "/ca.crt");
    if (mode.client_cert) {
      c.set_cert_file(certs + "/reader.crt");
      c.set_key_file(certs + "/reader.key");
    }
    client = **sk::LoadClientTls(c, "client");
  }
  if (!host.Start("127.0.0.1:0", "127.0.0.1:0").ok()) return 1;
  auto stub = v1::MotionService::NewStub(sk::CreateClientChannel(
      "127.0.0.1:" + std::to_string(host.port()), client ? &*client : nullptr));
  std::vector<double> us;
  for (int i = 0; i < calls + 50; ++i) {  // 50 to connect and warm up
    grpc::ClientContext context;
    v1::RobotState state;
    const auto start = std::chrono::steady_clock::now();
    const grpc::Status s = stub->GetState(&context, {}, &state);
    const double t = std::chrono::duration<double, std::micro>(
                         std::chrono::steady_clock::now() - start)
                         .count();
    if (!s.ok()) {
      std::fprintf(stderr, "%s: %s\n", mode.name, s.error_message().c_str());
      return 1;
    }
    if (i >= 50) us.push_back(t);
  }
  std::sort(us.begin(), us.end());
  std::printf("%-34s median %7.1f us   p99 %7.1f us   (%d calls)\n", mode.name,
              us[us.size() / 2], us[us.size() * 99 / 100], calls);
  host.Shutdown(absl::Seconds(1));
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  sk::UsePromptClientPolling();
  const int calls = argc > 1 ? std::max(100, std::atoi(argv[1])) : 2000;
  auto certs = sk::client::MakeDevCertificates("tls_bench");
  if (!certs.ok()) {
    std::fprintf(stderr, "%s\n", std::string(certs.status().message()).c_str());
    return 1;
  }
  for (const Mode& mode :
       {Mode{"plain text", false, false}, Mode{"TLS", true, false},
        Mode{"mutual TLS + authorization", true, true}}) {
    if (Run(mode, *certs, calls) != 0) return 1;
  }
  return 0;
}
