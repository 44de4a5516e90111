// In-process: a host serving a stand-in motion service over TLS with client
// certificates and the default authorization, called as the cell's
// identities and as a hostile client would (no certificate, one from
// another CA, an expired one, a valid one with the wrong role). Certificates
// come from scripts/dev-ca at test time.
#include "libs/service_kit/transport_security.h"

#include <gmock/gmock.h>
#include <sys/stat.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include <atomic>
#include <fstream>
#include <sstream>

#include "grpc/health/v1/health.grpc.pb.h"
#include "libs/service_kit/client/captured_log.h"
#include "libs/service_kit/client/dev_certificates.h"
#include "libs/service_kit/client/http_get.h"
#include "libs/service_kit/client/reflection_client.h"
#include "libs/service_kit/grpc_client_env.h"
#include "libs/service_kit/service_host.h"
#include "visforce/v1/motion.grpc.pb.h"

namespace visforce::service_kit {
namespace {

using ::testing::HasSubstr;

// Counts the calls that reach it.
class CountingMotion : public v1::MotionService::Service {
 public:
  grpc::Status GetState(grpc::ServerContext*, const v1::GetStateRequest*,
                        v1::RobotState*) override {
    ++calls;
    return grpc::Status::OK;
  }
  grpc::Status MoveJoints(grpc::ServerContext*, const v1::MoveJointsRequest*,
                          v1::MoveResult*) override {
    ++calls;
    ++moves;
    return grpc::Status::OK;
  }
  grpc::Status Stop(grpc::ServerContext*, const v1::StopRequest*,
                    v1::StopResponse*) override {
    ++calls;
    return grpc::Status::OK;
  }
  std::atomic<int> calls{0}, moves{0};
};

TlsServerOptions ServerFiles(const std::string& dir, const std::string& name) {
  TlsServerOptions o;
  o.set_cert_file(dir + "/" + name + ".crt");
  o.set_key_file(dir + "/" + name + ".key");
  o.set_client_ca_file(dir + "/ca.crt");
  o.set_require_client_cert(true);
  return o;
}

// `identity` empty: no client certificate.
ClientTls ClientAs(const std::string& ca_dir, const std::string& cert_dir,
                   const std::string& identity) {
  TlsClientOptions o;
  o.set_ca_file(ca_dir + "/ca.crt");
  if (!identity.empty()) {
    o.set_cert_file(cert_dir + "/" + identity + ".crt");
    o.set_key_file(cert_dir + "/" + identity + ".key");
  }
  auto tls = LoadClientTls(o, "client");
  EXPECT_TRUE(tls.ok()) << tls.status();
  return **tls;
}

class TlsHostTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    auto cell = client::MakeDevCertificates("tls_cell", {"coordinator"});
    ASSERT_TRUE(cell.ok()) << cell.status();
    cell_ = new std::string(*cell);
    auto other = client::MakeDevCertificates("tls_other_ca");
    ASSERT_TRUE(other.ok()) << other.status();
    other_ = new std::string(*other);
  }

  void SetUp() override {
    auto tls = LoadServerTls(ServerFiles(*cell_, "motion"));
    ASSERT_TRUE(tls.ok()) << tls.status();
    auto policy = AuthorizationPolicy::Create(AuthorizationOptions());
    ASSERT_TRUE(policy.ok());
    host_.AddService(&motion_, v1::MotionService::service_full_name());
    host_.SetSecurity(*tls, *policy);
    ASSERT_TRUE(host_.Start("127.0.0.1:0", "127.0.0.1:0").ok());
    address_ = "127.0.0.1:" + std::to_string(host_.port());
  }
  void TearDown() override { host_.Shutdown(absl::Seconds(1)); }

  grpc::Status MoveJoints(const ClientTls& tls) {
    auto stub = v1::MotionService::NewStub(CreateClientChannel(address_, &tls));
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() +
                         std::chrono::seconds(10));
    v1::MoveResult result;
    return stub->MoveJoints(&context, {}, &result);
  }

  double Refused(const std::string& method, const std::string& reason) {
    auto body = client::HttpGet("127.0.0.1", host_.metrics_port(), "/metrics");
    EXPECT_TRUE(body.ok());
    const std::string series = "visforce_motion_grpc_refused_total{method=\"" +
                               method + "\",reason=\"" + reason +
                               "\",service=\"visforce.v1.MotionService\"} ";
    const size_t at = body->find(series);
    if (at == std::string::npos) return 0;
    return std::stod(body->substr(at + series.size()));
  }

  static std::string* cell_;
  static std::string* other_;
  CountingMotion motion_;
  ServiceHost host_{"motion"};
  std::string address_;
};
std::string* TlsHostTest::cell_ = nullptr;
std::string* TlsHostTest::other_ = nullptr;

TEST_F(TlsHostTest, EachHostileClientIsRefusedAndCountedAndNothingMoves) {
  // No client certificate.
  grpc::Status s = MoveJoints(ClientAs(*cell_, *cell_, ""));
  EXPECT_EQ(s.error_code(), grpc::StatusCode::UNAUTHENTICATED);
  EXPECT_EQ(s.error_message(),
            "no client certificate: visforce.v1.MotionService/MoveJoints "
            "needs one issued by this cell's CA");
  // A "coordinator" certificate from another CA.
  s = MoveJoints(ClientAs(*cell_, *other_, "coordinator"));
  EXPECT_EQ(s.error_code(), grpc::StatusCode::UNAUTHENTICATED);
  EXPECT_EQ(s.error_message(),
            "client certificate \"coordinator\" refused: unable to get local "
            "issuer certificate; visforce.v1.MotionService/MoveJoints needs a "
            "valid one");
  // The cell's own coordinator identity, expired.
  s = MoveJoints(ClientAs(*cell_, *cell_, "coordinator-expired"));
  EXPECT_EQ(s.error_code(), grpc::StatusCode::UNAUTHENTICATED);
  EXPECT_THAT(s.error_message(),
              HasSubstr("\"coordinator\" refused: certificate has expired"));
  // Valid, but the wrong role.
  for (const char* identity : {"reader", "mes", "planning"}) {
    s = MoveJoints(ClientAs(*cell_, *cell_, identity));
    EXPECT_EQ(s.error_code(), grpc::StatusCode::PERMISSION_DENIED) << identity;
    EXPECT_EQ(s.error_message(),
              std::string("\"") + identity +
                  "\" may not call visforce.v1.MotionService/MoveJoints "
                  "(server.authorization)");
  }
  EXPECT_EQ(motion_.calls, 0);
  EXPECT_EQ(Refused("MoveJoints", "no_certificate"), 1);
  EXPECT_EQ(Refused("MoveJoints", "invalid_certificate"), 2);
  EXPECT_EQ(Refused("MoveJoints", "not_allowed"), 3);

  // The coordinator moves it.
  s = MoveJoints(ClientAs(*cell_, *cell_, "coordinator"));
  EXPECT_TRUE(s.ok()) << s.error_message();
  EXPECT_EQ(motion_.moves, 1);
}

TEST_F(TlsHostTest, StopReadsHealthAndReflectionFollowTheRoles) {
  const ClientTls reader = ClientAs(*cell_, *cell_, "reader");
  auto stub =
      v1::MotionService::NewStub(CreateClientChannel(address_, &reader));
  {
    grpc::ClientContext context;
    v1::StopResponse response;
    EXPECT_TRUE(stub->Stop(&context, {}, &response).ok());
  }
  {
    grpc::ClientContext context;
    v1::RobotState state;
    EXPECT_TRUE(stub->GetState(&context, {}, &state).ok());
  }
  EXPECT_EQ(motion_.calls, 2);
  // Without a certificate: health and reflection answer, GetState does not.
  const ClientTls anonymous = ClientAs(*cell_, *cell_, "");
  auto channel = CreateClientChannel(address_, &anonymous);
  grpc::ClientContext context;
  grpc::health::v1::HealthCheckResponse health;
  ASSERT_TRUE(grpc::health::v1::Health::NewStub(channel)
                  ->Check(&context, {}, &health)
                  .ok());
  EXPECT_EQ(health.status(), grpc::health::v1::HealthCheckResponse::SERVING);
  auto services = client::ReflectionClient(channel).ListServices();
  ASSERT_TRUE(services.ok()) << services.status();
  EXPECT_THAT(*services, ::testing::Contains("visforce.v1.MotionService"));
  grpc::ClientContext c2;
  v1::RobotState state;
  EXPECT_EQ(v1::MotionService::NewStub(channel)
                ->GetState(&c2, {}, &state)
                .error_code(),
            grpc::StatusCode::UNAUTHENTICATED);
  // A plain-text client does not get through at all.
  grpc::ClientContext c3;
  c3.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(5));
  EXPECT_EQ(v1::MotionService::NewStub(CreateClientChannel(address_, nullptr))
                ->GetState(&c3, {}, &state)
                .error_code(),
            grpc::StatusCode::UNAVAILABLE);
  EXPECT_EQ(motion_.calls, 2);
}

TEST_F(TlsHostTest, ClientRefusesAServerFromAnotherCa) {
  // The cell's reader, trusting only the other CA: the handshake fails.
  const ClientTls tls = ClientAs(*other_, *cell_, "reader");
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() +
                       std::chrono::seconds(5));
  grpc::health::v1::HealthCheckResponse health;
  EXPECT_EQ(
      grpc::health::v1::Health::NewStub(CreateClientChannel(address_, &tls))
          ->Check(&context, {}, &health)
          .error_code(),
      grpc::StatusCode::UNAVAILABLE);
}

std::string Slurp(const std::string& path) {
  std::ifstream in(path);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

TEST_F(TlsHostTest, BadCertificateFilesAreConfigErrorsNamingTheField) {
  TlsServerOptions o = ServerFiles(*cell_, "motion");
  o.set_key_file(*cell_ + "/planning.key");
  auto tls = LoadServerTls(o);
  ASSERT_FALSE(tls.ok());
  EXPECT_EQ(tls.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(tls.status().message(),
              HasSubstr("server.tls.key_file: \"" + *cell_ +
                        "/planning.key\" is not the key of the certificate"));
  // Messages never quote a file's content.
  const std::string key = Slurp(*cell_ + "/planning.key");
  EXPECT_EQ(std::string(tls.status().message()).find(key.substr(30, 20)),
            std::string::npos);

  o = ServerFiles(*cell_, "motion");
  o.set_cert_file(*cell_ + "/motion.key");  // a key where a cert should be
  tls = LoadServerTls(o);
  ASSERT_FALSE(tls.ok());
  EXPECT_THAT(tls.status().message(),
              HasSubstr("server.tls.cert_file: \"" + *cell_ +
                        "/motion.key\" holds no PEM certificate"));

  o = ServerFiles(*cell_, "motion");
  o.set_client_ca_file("/nonexistent/ca.crt");
  tls = LoadServerTls(o);
  EXPECT_EQ(tls.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(tls.status().message(),
              HasSubstr("server.tls.client_ca_file: cannot read "
                        "\"/nonexistent/ca.crt\""));

  o.Clear();
  o.set_cert_file(*cell_ + "/motion.crt");
  tls = LoadServerTls(o);
  EXPECT_THAT(tls.status().message(),
              HasSubstr("set both cert_file and key_file"));

  TlsClientOptions c;
  c.set_cert_file(*cell_ + "/mes.crt");
  c.set_key_file(*cell_ + "/mes.key");
  EXPECT_THAT(LoadClientTls(c, "server.client_tls").status().message(),
              HasSubstr("server.client_tls: cert_file, key_file and "
                        "server_name need TLS: set ca_file"));
}

TEST_F(TlsHostTest, VerifierNamesTheIdentityAndItsExpiry) {
  auto verifier = ClientCertificateVerifier::Create(Slurp(*cell_ + "/ca.crt"));
  ASSERT_TRUE(verifier.ok()) << verifier.status();
  auto peer = verifier->Verify(Slurp(*cell_ + "/mes.crt"), "");
  ASSERT_TRUE(peer.ok()) << peer.status();
  EXPECT_EQ(peer->identity, "mes");
  EXPECT_EQ(peer->names, (std::vector<std::string>{"mes", "mes", "localhost"}));
  // scripts/dev-ca: 825 days from when it wrote the file (the set is shared
  // and kept for a day, so not necessarily "now").
  struct stat st {};
  ASSERT_EQ(stat((*cell_ + "/mes.crt").c_str(), &st), 0);
  EXPECT_LT(absl::AbsDuration(peer->not_after - absl::FromTimeT(st.st_mtime) -
                              absl::Hours(24 * 825)),
            absl::Minutes(5));
  auto expired =
      verifier->Verify(Slurp(*cell_ + "/coordinator-expired.crt"), "");
  EXPECT_EQ(expired.status().code(), absl::StatusCode::kUnauthenticated);
}

TEST(ServiceHostPlaintext, OffLoopbackWithoutTlsWarnsLoudly) {
  client::CapturedLog log;
  CountingMotion motion;
  {
    ServiceHost host("motion");
    host.AddService(&motion, v1::MotionService::service_full_name());
    ASSERT_TRUE(host.Start("127.0.0.1:0", "127.0.0.1:0").ok());
    host.Shutdown(absl::Seconds(1));
  }
  EXPECT_EQ(log.Count("PLAIN TEXT"), 0);
  ServiceHost host("motion");
  host.AddService(&motion, v1::MotionService::service_full_name());
  ASSERT_TRUE(host.Start("0.0.0.0:0", "127.0.0.1:0").ok());
  EXPECT_EQ(log.Count("server.listen 0.0.0.0:0 is reachable from other "
                      "machines and serves PLAIN TEXT"),
            1);
  host.Shutdown(absl::Seconds(1));
}

}  // namespace
}  // namespace visforce::service_kit
