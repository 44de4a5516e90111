// Issue 12's security, tried as a hostile client would against the real
// binaries: the cell twin and visforce-motion serving TLS with client
// certificates and the cell's own server block (deploy/config/twin/
// {cellsim,motion}.textproto: the authorization rules as shipped), the
// certificates made by scripts/dev-ca at test time. MoveJoints without a
// certificate, with one from another CA, with an expired one and with a
// valid one of the wrong role is refused with the right code and message,
// counted in motion's /metrics, and the twin's robot (its ground truth)
// does not move; the coordinator's identity moves it.
#include <gmock/gmock.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include <cmath>
#include <regex>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_replace.h"
#include "libs/service_kit/client/dev_certificates.h"
#include "libs/service_kit/grpc_client_env.h"
#include "libs/service_kit/transport_security.h"
#include "tests/twin_processes.h"
#include "visforce/v1/cellsim.grpc.pb.h"
#include "visforce/v1/motion.grpc.pb.h"

namespace visforce::testing {
namespace {

using ::testing::HasSubstr;

// `name`'s local config with the server block of its twin deploy config
// (TLS, client certificates, authorization), certificates from `certs`.
std::string WithShippedServerBlock(const std::string& name,
                                   const std::string& certs) {
  const std::string deploy = ReadFile(absl::StrCat(
      VISFORCE_SOURCE_DIR, "/deploy/config/twin/", name, ".textproto"));
  std::smatch block;
  // The block runs to the first line that is a lone "}".
  EXPECT_TRUE(std::regex_search(deploy, block,
                                std::regex("server \\{\\n[\\s\\S]*?\\n\\}\\n")))
      << name;
  std::string local = LocalConfig(name);
  local = std::regex_replace(local, std::regex("server \\{[^\\n]*\\}\\n"),
                             absl::StrReplaceAll(block.str(), {{"$", "$$"}}));
  return absl::StrReplaceAll(local, {{"/etc/visforce/certs/", certs + "/"},
                                     {"0.0.0.0:", "127.0.0.1:"}});
}

service_kit::ClientTls As(const std::string& ca_dir,
                          const std::string& cert_dir,
                          const std::string& identity) {
  service_kit::TlsClientOptions o;
  o.set_ca_file(ca_dir + "/ca.crt");
  if (!identity.empty()) {
    o.set_cert_file(cert_dir + "/" + identity + ".crt");
    o.set_key_file(cert_dir + "/" + identity + ".key");
  }
  auto tls = service_kit::LoadClientTls(o, "test");
  EXPECT_TRUE(tls.ok()) << tls.status();
  return **tls;
}

TEST(SecurityTwin, OnlyTheCoordinatorMovesTheTwinsRobot) {
  auto cell = service_kit::client::MakeDevCertificates("security_cell",
                                                       {"coordinator"});
  ASSERT_TRUE(cell.ok()) << cell.status();
  auto other = service_kit::client::MakeDevCertificates("security_other_ca");
  ASSERT_TRUE(other.ok()) << other.status();

  Running motion = StartService(
      "motion", absl::StrReplaceAll(WithShippedServerBlock("motion", *cell),
                                    {{"127.0.0.1:49152", "127.0.0.1:0"}}));
  ASSERT_NE(motion.channel, nullptr);
  const std::string motion_address = motion.endpoints.grpc;
  auto robot_as = [&](const service_kit::ClientTls& tls) {
    return v1::MotionService::NewStub(
        service_kit::CreateClientChannel(motion_address, &tls));
  };
  const service_kit::ClientTls reader = As(*cell, *cell, "reader");
  auto robot = robot_as(reader);
  const auto state = [&] {
    grpc::ClientContext c;
    v1::RobotState s;
    const grpc::Status status = robot->GetState(&c, {}, &s);
    EXPECT_TRUE(status.ok()) << status.error_message();
    return s;
  };
  const std::string rsi = state().rsi().listen_address();
  ASSERT_NE(rsi, "127.0.0.1:0");

  Running cellsim = StartService(
      "cellsim",
      absl::StrReplaceAll(
          WithShippedServerBlock("cellsim", *cell),
          {{"127.0.0.1:49152", rsi},
           {"127.0.0.1:49153", absl::StrCat("127.0.0.1:", FreeUdpPort())},
           {"127.0.0.1:1510", absl::StrCat("127.0.0.1:", FreeUdpPort())}}));
  ASSERT_NE(cellsim.channel, nullptr);
  auto twin = v1::CellSimService::NewStub(
      service_kit::CreateClientChannel(cellsim.endpoints.grpc, &reader));
  const auto joints = [&] {
    grpc::ClientContext c;
    v1::GroundTruth t;
    const grpc::Status status = twin->GetGroundTruth(&c, {}, &t);
    EXPECT_TRUE(status.ok()) << status.error_message();
    return std::vector<double>(t.joints().positions().begin(),
                               t.joints().positions().end());
  };
  ASSERT_TRUE(WaitFor([&] { return state().mode() == v1::MOTION_MODE_IDLE; }))
      << state().DebugString();

  const std::vector<double> q0 = joints();
  ASSERT_EQ(q0.size(), 6u);
  v1::MoveJointsRequest move;
  std::vector<double> target = q0;
  target[0] += 3.0 * M_PI / 180;
  for (double q : target) move.mutable_target()->add_positions(q);
  move.set_speed_fraction(0.2);
  const auto move_as = [&](const service_kit::ClientTls& tls) {
    grpc::ClientContext c;
    c.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(30));
    v1::MoveResult result;
    return robot_as(tls)->MoveJoints(&c, move, &result);
  };

  struct Hostile {
    const char* what;
    service_kit::ClientTls tls;
    grpc::StatusCode code;
    std::string message;
  };
  const std::string method = "visforce.v1.MotionService/MoveJoints";
  const std::vector<Hostile> hostile = {
      {"no client certificate", As(*cell, *cell, ""),
       grpc::StatusCode::UNAUTHENTICATED,
       "no client certificate: " + method +
           " needs one issued by this cell's CA"},
      {"a coordinator certificate from another CA",
       As(*cell, *other, "coordinator"), grpc::StatusCode::UNAUTHENTICATED,
       "client certificate \"coordinator\" refused: unable to get local "
       "issuer certificate; " +
           method + " needs a valid one"},
      {"the coordinator's certificate, expired",
       As(*cell, *cell, "coordinator-expired"),
       grpc::StatusCode::UNAUTHENTICATED,
       "client certificate \"coordinator\" refused: certificate has expired; " +
           method + " needs a valid one"},
      {"the read-only identity", reader, grpc::StatusCode::PERMISSION_DENIED,
       "\"reader\" may not call " + method + " (server.authorization)"},
      {"the MES", As(*cell, *cell, "mes"), grpc::StatusCode::PERMISSION_DENIED,
       "\"mes\" may not call " + method + " (server.authorization)"},
  };
  for (const Hostile& h : hostile) {
    const grpc::Status s = move_as(h.tls);
    EXPECT_EQ(s.error_code(), h.code) << h.what << ": " << s.error_message();
    EXPECT_EQ(s.error_message(), h.message) << h.what;
  }
  // The robot has not moved (the twin's truth, beyond its 1e-5 rad noise).
  const std::vector<double> q1 = joints();
  for (int i = 0; i < 6; ++i) {
    EXPECT_NEAR(q1[i], q0[i], 1e-4) << "A" << i + 1;
  }
  EXPECT_EQ(state().mode(), v1::MOTION_MODE_IDLE);
  const std::string refused =
      "visforce_motion_grpc_refused_total{method=\"MoveJoints\",reason=\"";
  const std::string service = "\",service=\"visforce.v1.MotionService\"}";
  EXPECT_EQ(ServiceMetric(motion, refused + "no_certificate" + service), 1);
  EXPECT_EQ(ServiceMetric(motion, refused + "invalid_certificate" + service),
            2);
  EXPECT_EQ(ServiceMetric(motion, refused + "not_allowed" + service), 2);
  // Refused calls never reached the handler.
  EXPECT_EQ(ServiceMetric(motion,
                          "visforce_motion_grpc_requests_total{code=\"OK\","
                          "method=\"MoveJoints\",service=\"visforce.v1."
                          "MotionService\"}"),
            -1);

  // The coordinator moves it: the twin's true axes end at the target.
  const grpc::Status s = move_as(As(*cell, *cell, "coordinator"));
  ASSERT_TRUE(s.ok()) << s.error_message();
  const std::vector<double> q2 = joints();
  for (int i = 0; i < 6; ++i) {
    EXPECT_NEAR(q2[i], target[i], 3e-4) << "A" << i + 1;
  }
  StopAll({&cellsim, &motion});
}

}  // namespace
}  // namespace visforce::testing
