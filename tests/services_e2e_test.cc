// Every service binary as a real process: health, reflection, metrics, an
// empty request answered or refused with a reason, clean SIGTERM, and
// start-up refusals; the CLI against a running service.
#include <netinet/in.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <fstream>
#include <sstream>
#include <future>
#include <string>
#include <tuple>
#include <vector>

#include <gmock/gmock.h>
#include <grpcpp/generic/generic_stub.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_replace.h"
#include "absl/strings/str_split.h"
#include "grpc/health/v1/health.grpc.pb.h"
#include "libs/service_kit/client/dev_certificates.h"
#include "libs/service_kit/client/http_get.h"
#include "libs/service_kit/client/reflection_client.h"
#include "libs/service_kit/grpc_client_env.h"
#include "libs/service_kit/status.h"
#include "tests/subprocess.h"

namespace visforce::testing {
namespace {

using ::testing::Contains;
using ::testing::HasSubstr;
using ::testing::Not;

struct Binary {
  std::string name;     // "tracking"
  std::string service;  // "visforce.v1.TrackingService"
};
void PrintTo(const Binary& b, std::ostream* os) { *os << b.name; }

const std::vector<Binary>& AllBinaries() {
  static const auto* all = new std::vector<Binary>{
      {"tracking", "visforce.v1.TrackingService"},
      {"sensor", "visforce.v1.SensorService"},
      {"calibration", "visforce.v1.CalibrationService"},
      {"metrology", "visforce.v1.MetrologyService"},
      {"planning", "visforce.v1.PlanningService"},
      {"motion", "visforce.v1.MotionService"},
      {"coordinator", "visforce.v1.CoordinatorService"},
      {"cellsim", "visforce.v1.CellSimService"},
  };
  return *all;
}

std::string BinaryPath(const std::string& name) {
  return absl::StrCat(VISFORCE_BIN_DIR, "/visforce-", name);
}

std::string WriteTemp(const std::string& file, const std::string& text) {
  const std::string path = absl::StrCat(::testing::TempDir(), "/", getpid(),
                                        "_", file);
  std::ofstream(path) << text;
  return path;
}

grpc::Status HealthCheck(grpc::Channel* channel, const std::string& service,
                         grpc::health::v1::HealthCheckResponse* response) {
  auto stub = grpc::health::v1::Health::NewStub(
      std::shared_ptr<grpc::Channel>(channel, [](grpc::Channel*) {}));
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() +
                       std::chrono::seconds(10));
  grpc::health::v1::HealthCheckRequest request;
  request.set_service(service);
  return stub->Check(&context, request, response);
}

class ServiceBinaryTest : public ::testing::TestWithParam<Binary> {};

TEST_P(ServiceBinaryTest, ServesHealthReflectionMetricsAndStopsOnSigterm) {
  const Binary& binary = GetParam();
  // The shipped loopback config (so it cannot rot), with the ports
  // overridden by flags so tests run in parallel.
  std::string config = absl::StrCat(
      VISFORCE_SOURCE_DIR, "/deploy/config/local/", binary.name, ".textproto");
  // Motion's RSI port too, so a demo or another test keeps 49152, and the
  // calibration and point-set stores in the test's temporary directory, not
  // the cwd.
  if (binary.name == "motion" || binary.name == "calibration" ||
      binary.name == "metrology" || binary.name == "coordinator") {
    std::stringstream text;
    text << std::ifstream(config).rdbuf();
    config = WriteTemp(
        binary.name + "_e2e.textproto",
        absl::StrReplaceAll(
            text.str(),
            {{"127.0.0.1:49152", "127.0.0.1:0"},
             {"\"visforce-calibration.db\"",
              absl::StrCat("\"", ::testing::TempDir(), "/", getpid(),
                           "_calibration.db\"")},
             {"\"visforce-metrology.db\"",
              absl::StrCat("\"", ::testing::TempDir(), "/", getpid(),
                           "_metrology.db\"")},
             {"\"visforce-coordinator.db\"",
              absl::StrCat("\"", ::testing::TempDir(), "/", getpid(),
                           "_coordinator.db\"")}}));
  }
  auto process = Subprocess::Start(
      {BinaryPath(binary.name), "--config=" + config,
       "--listen=127.0.0.1:0", "--metrics_listen=127.0.0.1:0"});
  ASSERT_TRUE(process.ok()) << process.status();
  auto line = (*process)->WaitForLine("serving grpc=", absl::Seconds(30));
  ASSERT_TRUE(line.ok()) << line.status();
  EXPECT_THAT(*line, HasSubstr("visforce-" + binary.name + " serving"));
  const ServingEndpoints endpoints = ParseServingLine(*line);
  auto channel = service_kit::CreateClientChannel(endpoints.grpc);

  // Health, for the server and for its service.
  for (const std::string& name : {std::string(), binary.service}) {
    grpc::health::v1::HealthCheckResponse response;
    const grpc::Status s = HealthCheck(channel.get(), name, &response);
    ASSERT_TRUE(s.ok()) << name << ": " << s.error_message();
    EXPECT_EQ(response.status(), grpc::health::v1::HealthCheckResponse::SERVING);
  }

  // Reflection lists and fully resolves every service, health included.
  service_kit::client::ReflectionClient reflection(channel);
  auto services = reflection.ListServices();
  ASSERT_TRUE(services.ok()) << services.status();
  EXPECT_THAT(*services, Contains(binary.service));
  EXPECT_THAT(*services, Contains("grpc.health.v1.Health"));
  EXPECT_THAT(*services, Contains("grpc.reflection.v1alpha.ServerReflection"));
  std::string unary_method;
  for (const std::string& service : *services) {
    auto methods = reflection.DescribeService(service);
    ASSERT_TRUE(methods.ok()) << service << ": " << methods.status();
    EXPECT_FALSE(methods->empty()) << service;
    if (service == binary.service) {
      for (const std::string& m : *methods) {
        if (unary_method.empty() && !absl::StrContains(m, "stream ")) {
          unary_method = m.substr(0, m.find('('));
        }
      }
    }
  }
  ASSERT_FALSE(unary_method.empty());

  // The first unary RPC with the default (empty) request: either not built
  // yet, saying so and naming itself, or answered; a refusal (bad request,
  // device not there) must say why.
  std::string unary_code;
  {
    grpc::GenericStub generic(channel);
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() +
                         std::chrono::seconds(10));
    // Zero bytes: the default request message.
    grpc::Slice empty_slice("");
    grpc::ByteBuffer request(&empty_slice, 1), response;
    std::promise<grpc::Status> done;
    generic.UnaryCall(&context,
                      absl::StrCat("/", binary.service, "/", unary_method),
                      grpc::StubOptions(), &request, &response,
                      [&](grpc::Status s) { done.set_value(s); });
    const grpc::Status s = done.get_future().get();
    unary_code = service_kit::StatusCodeName(s.error_code());
    if (s.error_code() == grpc::StatusCode::UNIMPLEMENTED) {
      EXPECT_THAT(s.error_message(),
                  HasSubstr(absl::StrCat(binary.service, "/", unary_method,
                                         " is not built yet: ")));
    } else if (!s.ok()) {
      EXPECT_FALSE(s.error_message().empty()) << unary_code;
      EXPECT_NE(s.error_code(), grpc::StatusCode::UNKNOWN) << s.error_message();
      EXPECT_NE(s.error_code(), grpc::StatusCode::INTERNAL) << s.error_message();
    }
  }

  // /metrics counts the RPCs just made.
  auto body = service_kit::client::HttpGet(endpoints.metrics_host,
                                            endpoints.metrics_port, "/metrics");
  ASSERT_TRUE(body.ok()) << body.status();
  const std::string prefix = absl::StrCat("visforce_", binary.name, "_");
  EXPECT_THAT(*body, HasSubstr(absl::StrCat(
                         prefix,
                         "grpc_requests_total{code=\"OK\",method=\"Check\","
                         "service=\"grpc.health.v1.Health\"} 2")));
  EXPECT_THAT(*body, HasSubstr(absl::StrCat(
                         prefix, "grpc_requests_total{code=\"", unary_code,
                         "\",method=\"", unary_method, "\",service=\"",
                         binary.service,
                         "\"} 1")));
  EXPECT_THAT(*body, HasSubstr(absl::StrCat(
                         prefix, "grpc_request_duration_seconds_bucket{")));

  // SIGTERM: clean exit 0.
  (*process)->Signal(SIGTERM);
  auto status = (*process)->Wait(absl::Seconds(20));
  ASSERT_TRUE(status.ok()) << status.status();
  ASSERT_TRUE(WIFEXITED(*status)) << "killed by signal " << WTERMSIG(*status);
  EXPECT_EQ(WEXITSTATUS(*status), 0) << (*process)->Stderr();
  EXPECT_THAT((*process)->Stderr(), HasSubstr("received SIGTERM"));
}

INSTANTIATE_TEST_SUITE_P(AllServices, ServiceBinaryTest,
                         ::testing::ValuesIn(AllBinaries()),
                         [](const auto& info) { return info.param.name; });

// Runs a binary that must refuse to start; returns (exit code, stderr).
std::pair<int, std::string> RunRefused(const std::vector<std::string>& argv) {
  auto process = Subprocess::Start(argv);
  EXPECT_TRUE(process.ok()) << process.status();
  if (!process.ok()) return {-1, ""};
  auto status = (*process)->Wait(absl::Seconds(20));
  EXPECT_TRUE(status.ok()) << status.status();
  if (!status.ok() || !WIFEXITED(*status)) return {-1, (*process)->Stderr()};
  return {WEXITSTATUS(*status), (*process)->Stderr()};
}

void ExpectOneLine(const std::string& text) {
  ASSERT_FALSE(text.empty());
  EXPECT_EQ(text.find('\n'), text.size() - 1) << text;
}

TEST(ServiceStartup, UnknownConfigFieldExitsWithOneLine) {
  const std::string config =
      WriteTemp("unknown.textproto", "server { listen: \"127.0.0.1:0\" }\nnatnett { }\n");
  const auto [code, err] =
      RunRefused({BinaryPath("tracking"), "--config=" + config});
  EXPECT_EQ(code, 2);
  ExpectOneLine(err);
  EXPECT_THAT(err, HasSubstr("visforce-tracking: "));
  EXPECT_THAT(err, HasSubstr(":2:"));
  EXPECT_THAT(err, HasSubstr("natnett"));
}

TEST(ServiceStartup, MalformedConfigExitsWithOneLine) {
  const std::string config = WriteTemp("malformed.textproto", "server { listen: ");
  const auto [code, err] =
      RunRefused({BinaryPath("sensor"), "--config=" + config});
  EXPECT_EQ(code, 2);
  ExpectOneLine(err);
  EXPECT_THAT(err, HasSubstr(config));
}

TEST(ServiceStartup, MalformedJsonConfigExitsWithOneLine) {
  const std::string config = WriteTemp("bad.json", "{\"server\": {\"listen\": 5");
  const auto [code, err] =
      RunRefused({BinaryPath("planning"), "--config=" + config});
  EXPECT_EQ(code, 2);
  ExpectOneLine(err);
  EXPECT_THAT(err, HasSubstr("bad.json"));
}

TEST(ServiceStartup, MissingConfigFileExitsWithOneLine) {
  const auto [code, err] = RunRefused(
      {BinaryPath("calibration"), "--config=/nonexistent/visforce.textproto"});
  EXPECT_EQ(code, 2);
  ExpectOneLine(err);
  EXPECT_THAT(err, HasSubstr("cannot open config file"));
}

// Issue 13's small ones: each a one-line refusal saying what is wrong.
TEST(ServiceStartup, DirectoryUnknownFlagAndForeignHostAreOneLineExit2) {
  {
    const auto [code, err] = RunRefused(
        {BinaryPath("tracking"), "--config=" + ::testing::TempDir()});
    EXPECT_EQ(code, 2);
    ExpectOneLine(err);
    EXPECT_THAT(err, HasSubstr("is a directory"));
  }
  {
    const std::string config = WriteTemp(
        "dir_scenario.textproto",
        absl::StrCat("scenario_path: \"", ::testing::TempDir(), "\"\n"));
    const auto [code, err] =
        RunRefused({BinaryPath("cellsim"), "--config=" + config,
                    "--listen=127.0.0.1:0", "--metrics_listen=127.0.0.1:0"});
    EXPECT_NE(code, 0);
    ExpectOneLine(err);
    EXPECT_THAT(err, HasSubstr("is a directory"));
  }
  {
    const auto [code, err] = RunRefused({BinaryPath("sensor"), "--bogus=1"});
    EXPECT_EQ(code, 2);
    ExpectOneLine(err);
    EXPECT_THAT(err, HasSubstr("unknown flag \"--bogus=1\""));
  }
  {
    const auto [code, err] = RunRefused({BinaryPath("sensor"), "--config"});
    EXPECT_EQ(code, 2);
    ExpectOneLine(err);
    EXPECT_THAT(err, HasSubstr("--config needs a value"));
  }
  {
    // TEST-NET-1: an address no host here has.
    const auto [code, err] =
        RunRefused({BinaryPath("planning"), "--listen=127.0.0.1:0",
                    "--metrics_listen=192.0.2.1:1"});
    EXPECT_EQ(code, 2);
    ExpectOneLine(err);
    EXPECT_THAT(err, HasSubstr("server.metrics_listen"));
    EXPECT_THAT(err, HasSubstr("is not a local address of this machine"));
  }
}

TEST(ServiceStartup, HelpPrintsTheFlagsAndExits0) {
  auto process = Subprocess::Start({BinaryPath("calibration"), "--help"});
  ASSERT_TRUE(process.ok()) << process.status();
  auto status = (*process)->Wait(absl::Seconds(20));
  ASSERT_TRUE(status.ok()) << status.status();
  ASSERT_TRUE(WIFEXITED(*status));
  EXPECT_EQ(WEXITSTATUS(*status), 0);
  const std::string out = (*process)->Stdout();
  for (const char* flag :
       {"--config=", "--listen=", "--metrics_listen=", "--log_level="}) {
    EXPECT_THAT(out, HasSubstr(flag));
  }
  EXPECT_THAT(out, Not(HasSubstr("No flags matched")));
}

TEST(ServiceStartup, InvalidOptionValueNamesTheField) {
  const std::string config =
      WriteTemp("cycle.textproto", "rsi { cycle_s: 0.005 }\n");
  const auto [code, err] =
      RunRefused({BinaryPath("motion"), "--config=" + config});
  EXPECT_EQ(code, 2);
  ExpectOneLine(err);
  EXPECT_THAT(err, HasSubstr("rsi.cycle_s"));
  const auto [code2, err2] =
      RunRefused({BinaryPath("coordinator"), "--listen=localhost"});
  EXPECT_EQ(code2, 2);
  ExpectOneLine(err2);
  EXPECT_THAT(err2, HasSubstr("server.listen"));
}

// A TCP port held open by the test.
class HeldPort {
 public:
  HeldPort() {
    fd_ = socket(AF_INET, SOCK_STREAM, 0);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    a.sin_port = 0;
    bind(fd_, reinterpret_cast<sockaddr*>(&a), sizeof a);
    listen(fd_, 1);
    socklen_t len = sizeof a;
    getsockname(fd_, reinterpret_cast<sockaddr*>(&a), &len);
    port_ = ntohs(a.sin_port);
  }
  ~HeldPort() { close(fd_); }
  std::string address() const { return absl::StrCat("127.0.0.1:", port_); }

 private:
  int fd_ = -1;
  uint16_t port_ = 0;
};

TEST(ServiceStartup, GrpcPortInUseExitsWithOneLine) {
  HeldPort held;
  // (Its point-set store in the temporary directory: the store opens
  // before the port is bound.)
  const std::string config = WriteTemp(
      "metrology_port.textproto",
      absl::StrCat("database_path: \"", ::testing::TempDir(), "/", getpid(),
                   "_port_metrology.db\""));
  const auto [code, err] = RunRefused({BinaryPath("metrology"),
                                       "--config=" + config,
                                       "--listen=" + held.address(),
                                       "--metrics_listen=127.0.0.1:0"});
  EXPECT_EQ(code, 1);
  ExpectOneLine(err);
  EXPECT_THAT(err, HasSubstr(held.address()));
  EXPECT_THAT(err, HasSubstr("port in use"));
}

TEST(ServiceStartup, RsiPortInUseExitsWithOneLine) {
  const int fd = socket(AF_INET, SOCK_DGRAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  ASSERT_EQ(bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a), 0);
  socklen_t len = sizeof a;
  getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len);
  const std::string held = absl::StrCat("127.0.0.1:", ntohs(a.sin_port));
  const std::string config = WriteTemp(
      "rsi_held.textproto", absl::StrCat("rsi { listen: \"", held, "\" }\n"));
  const auto [code, err] =
      RunRefused({BinaryPath("motion"), "--config=" + config,
                  "--listen=127.0.0.1:0", "--metrics_listen=127.0.0.1:0"});
  close(fd);
  EXPECT_EQ(code, 1);
  ExpectOneLine(err);
  EXPECT_THAT(err, HasSubstr("rsi.listen " + held));
}

TEST(ServiceStartup, MetricsPortInUseExitsWithOneLine) {
  HeldPort held;
  const auto [code, err] = RunRefused({BinaryPath("coordinator"),
                                       "--listen=127.0.0.1:0",
                                       "--metrics_listen=" + held.address()});
  EXPECT_EQ(code, 1);
  ExpectOneLine(err);
  EXPECT_THAT(err, HasSubstr("metrics"));
  EXPECT_THAT(err, HasSubstr(held.address()));
}

// Runs the CLI to completion; (exit code, stdout + stderr).
// build/bin/<binary> ARGS: its exit code and its output (stdout, stderr).
std::pair<int, std::string> RunCli(const std::vector<std::string>& args,
                                   const std::string& binary = "visforce") {
  std::vector<std::string> argv = {absl::StrCat(VISFORCE_BIN_DIR, "/", binary)};
  argv.insert(argv.end(), args.begin(), args.end());
  auto process = Subprocess::Start(argv);
  EXPECT_TRUE(process.ok()) << process.status();
  if (!process.ok()) return {-1, ""};
  auto status = (*process)->Wait(absl::Seconds(30));
  EXPECT_TRUE(status.ok()) << status.status();
  const std::string out = (*process)->Stdout() + (*process)->Stderr();
  if (!status.ok() || !WIFEXITED(*status)) return {-1, out};
  return {WEXITSTATUS(*status), out};
}

// visforce-coordinator with `config` on free ports, once it serves: the
// process and its gRPC address (null and "" if it does not start).
std::pair<std::unique_ptr<Subprocess>, std::string> StartCoordinator(
    const std::string& config) {
  auto process = Subprocess::Start({BinaryPath("coordinator"),
                                    "--config=" + config,
                                    "--listen=127.0.0.1:0",
                                    "--metrics_listen=127.0.0.1:0"});
  EXPECT_TRUE(process.ok()) << process.status();
  if (!process.ok()) return {nullptr, ""};
  auto line = (*process)->WaitForLine("serving grpc=", absl::Seconds(30));
  EXPECT_TRUE(line.ok()) << line.status() << (*process)->Stderr();
  if (!line.ok()) return {nullptr, ""};
  return {*std::move(process), ParseServingLine(*line).grpc};
}

TEST(Cli, HealthServicesAndCallAgainstARunningService) {
  const std::string config = WriteTemp(
      "cli_coordinator.textproto",
      absl::StrCat("database_path: \"", ::testing::TempDir(), "/", getpid(),
                   "_cli_coordinator.db\"\n"));
  auto [process, address] = StartCoordinator(config);
  ASSERT_NE(process, nullptr);

  auto [code, out] = RunCli({"health", address});
  EXPECT_EQ(code, 0) << out;
  EXPECT_THAT(out, HasSubstr("SERVING"));

  std::tie(code, out) = RunCli({"services", address});
  EXPECT_EQ(code, 0) << out;
  EXPECT_THAT(out, HasSubstr("rpc Check(grpc.health.v1.HealthCheckRequest) "
                             "returns (grpc.health.v1.HealthCheckResponse)"));
  EXPECT_THAT(out, HasSubstr("rpc CreateJob(visforce.v1.CreateJobRequest) "
                             "returns (visforce.v1.Job)"));

  std::tie(code, out) = RunCli({"call", address, "grpc.health.v1.Health/Check",
                                R"({"service": "visforce.v1.CoordinatorService"})"});
  EXPECT_EQ(code, 0) << out;
  EXPECT_THAT(out, HasSubstr("\"status\": \"SERVING\""));

  std::tie(code, out) =
      RunCli({"call", address, "visforce.v1.CoordinatorService/ListJobs",
              R"({"state": "JOB_STATE_RUNNING", "page_size": 10})"});
  EXPECT_EQ(code, 0) << out;
  std::tie(code, out) =
      RunCli({"call", address, "visforce.v1.CoordinatorService/GetJob",
              R"({"job_id": "job-000042"})"});
  EXPECT_EQ(code, 1) << out;
  EXPECT_THAT(out, HasSubstr("Code: NOT_FOUND"));
  EXPECT_THAT(out, HasSubstr("job_id: no job \"job-000042\""));

  // `visforce job`: a spec that is refused, then the jobs and a lookup.
  const std::string spec = WriteTemp(
      "cli_spec.json", R"({"hole_names": ["hole_01", "hole_02"], "pin_holes": ["hole_01"]})");
  std::tie(code, out) =
      RunCli({"job", "--coordinator=" + address, "run", spec});
  EXPECT_EQ(code, 1) << out;
  EXPECT_THAT(out, HasSubstr("CreateJob: INVALID_ARGUMENT: spec.hole_names: 2 "
                             "holes; a job needs at least 3"));
  std::tie(code, out) = RunCli({"job", "--coordinator=" + address, "list"});
  EXPECT_EQ(code, 0) << out;
  std::tie(code, out) =
      RunCli({"job", "--coordinator=" + address, "abort", "job-000042"});
  EXPECT_EQ(code, 1) << out;
  EXPECT_THAT(out, HasSubstr("AbortJob: NOT_FOUND: job_id: no job"));
  std::tie(code, out) =
      RunCli({"job", "--coordinator=" + address, "report", "job-000042"});
  EXPECT_EQ(code, 1) << out;
  EXPECT_THAT(out, HasSubstr("GetJobReport: NOT_FOUND: job_id: no job"));
  std::tie(code, out) = RunCli(
      {"job", "--coordinator=" + address, "report", "job-000042", "--pdf", "x"});
  EXPECT_EQ(code, 2) << out;
  EXPECT_THAT(out, HasSubstr("visforce job report JOB_ID [--html FILE]"));

  // A typo in the request JSON is refused before anything is sent.
  std::tie(code, out) = RunCli({"call", address, "grpc.health.v1.Health/Check",
                                R"({"servce": "x"})"});
  EXPECT_EQ(code, 2) << out;
  EXPECT_THAT(out, HasSubstr("servce"));
}

// `visforce job list` follows the pages: 55 jobs (the service's pages hold
// 50) all listed, each once, newest first.
TEST(Cli, JobListPrintsEveryPage) {
  const std::string config = WriteTemp(
      "cli_list_coordinator.textproto",
      absl::StrCat("database_path: \"", ::testing::TempDir(), "/", getpid(),
                   "_cli_list_coordinator.db\"\n"));
  auto [process, address] = StartCoordinator(config);
  ASSERT_NE(process, nullptr);
  constexpr int kJobs = 55;
  for (int i = 0; i < kJobs; ++i) {
    auto [code, out] = RunCli(
        {"call", address, "visforce.v1.CoordinatorService/CreateJob",
         absl::StrCat(R"({"request_id": "list-)", i, R"(", "spec": )",
                      R"({"hole_names": ["hole_01", "hole_02", "hole_03"], )",
                      R"("pin_holes": ["hole_01", "hole_03"]}})")});
    ASSERT_EQ(code, 0) << out;
  }
  auto [code, out] = RunCli({"job", "--coordinator=" + address, "list"});
  ASSERT_EQ(code, 0) << out;
  const std::vector<std::string> lines =
      absl::StrSplit(out, '\n', absl::SkipEmpty());
  ASSERT_EQ(lines.size(), static_cast<size_t>(kJobs)) << out;
  for (int i = 0; i < kJobs; ++i) {
    EXPECT_THAT(lines[i], ::testing::StartsWith(
                              absl::StrFormat("job-%06d  CREATED", kJobs - i)));
  }
}

// The CLI and its grpcurl mode over TLS, as the cell's identities, against
// a coordinator with client certificates and the default authorization.
TEST(Cli, SpeaksTlsAsTheCellsIdentities) {
  auto certs = service_kit::client::MakeDevCertificates("cli_tls");
  ASSERT_TRUE(certs.ok()) << certs.status();
  const std::string& c = *certs;
  const std::string config = WriteTemp(
      "cli_tls_coordinator.textproto",
      absl::StrCat("server { tls { cert_file: \"", c, "/coordinator.crt\" ",
                   "key_file: \"", c, "/coordinator.key\" client_ca_file: \"",
                   c, "/ca.crt\" } authorization { enabled: true } }\n",
                   "database_path: \"", ::testing::TempDir(), "/", getpid(),
                   "_cli_tls_coordinator.db\"\n"));
  auto [process, address] = StartCoordinator(config);
  ASSERT_NE(process, nullptr);
  const std::string ca = c + "/ca.crt";
  auto as = [&](const std::string& who) {
    return std::vector<std::string>{"-cert", c + "/" + who + ".crt", "-key",
                                    c + "/" + who + ".key"};
  };
  auto grpcurl = [&](std::vector<std::string> flags,
                     std::vector<std::string> rest) {
    std::vector<std::string> args = {"grpcurl"};
    args.insert(args.end(), flags.begin(), flags.end());
    args.insert(args.end(), rest.begin(), rest.end());
    return RunCli(args);
  };

  auto [code, out] = RunCli({"health", address});  // plain text: no answer
  EXPECT_EQ(code, 1) << out;
  std::tie(code, out) = RunCli({"--cacert=" + ca, "health", address});
  EXPECT_EQ(code, 0) << out;
  EXPECT_THAT(out, HasSubstr("SERVING"));
  std::tie(code, out) = grpcurl({"-cacert", ca}, {address, "list"});
  EXPECT_EQ(code, 0) << out;
  EXPECT_THAT(out, HasSubstr("visforce.v1.CoordinatorService"));

  std::vector<std::string> reader = as("reader");
  reader.insert(reader.begin(), {"-cacert", ca, "-d", "{}"});
  std::tie(code, out) = grpcurl(
      reader, {address, "visforce.v1.CoordinatorService/CreateJob"});
  EXPECT_EQ(code, 1) << out;
  EXPECT_THAT(out, HasSubstr("Code: PermissionDenied"));
  EXPECT_THAT(out, HasSubstr("\"reader\" may not call "
                             "visforce.v1.CoordinatorService/CreateJob"));
  std::tie(code, out) = grpcurl(
      {"-cacert", ca}, {address, "visforce.v1.CoordinatorService/ListJobs"});
  EXPECT_EQ(code, 1) << out;
  EXPECT_THAT(out, HasSubstr("Code: Unauthenticated"));

  std::vector<std::string> mes = as("mes");
  mes.insert(mes.begin(), {"-cacert", ca});
  std::tie(code, out) =
      grpcurl(mes, {address, "visforce.v1.CoordinatorService/ListJobs"});
  EXPECT_EQ(code, 0) << out;
  std::vector<std::string> insecure = as("mes");
  insecure.insert(insecure.begin(), "-insecure");
  std::tie(code, out) =
      grpcurl(insecure, {address, "visforce.v1.CoordinatorService/ListJobs"});
  EXPECT_EQ(code, 0) << out;
  std::tie(code, out) = RunCli({"--cacert=" + ca, "--cert=" + c + "/mes.crt",
                                "--key=" + c + "/mes.key", "job",
                                "--coordinator=" + address, "list"});
  EXPECT_EQ(code, 0) << out;

  std::tie(code, out) = grpcurl({"-plaintext", "-cacert", ca}, {address, "list"});
  EXPECT_EQ(code, 2) << out;
  std::tie(code, out) = RunCli({"--cert=" + c + "/mes.crt", "health", address});
  EXPECT_EQ(code, 2) << out;
  EXPECT_THAT(out, HasSubstr("need --cacert=FILE"));

  // The twin's operator takes the CLI's TLS options: as "reader" the
  // handshake holds and authorization refuses CreateJob by name.
  const std::string spec = WriteTemp(
      "cli_tls_spec.json",
      R"({"hole_names": ["hole_01", "hole_02", "hole_03"], "pin_holes": ["hole_01"]})");
  std::tie(code, out) = RunCli(
      {"--cacert=" + ca, "--cert=" + c + "/reader.crt",
       "--key=" + c + "/reader.key", "--coordinator=" + address, spec},
      "visforce-twin-operator");
  EXPECT_EQ(code, 1) << out;
  EXPECT_THAT(out, HasSubstr("CreateJob: \"reader\" may not call "
                             "visforce.v1.CoordinatorService/CreateJob"));
  std::tie(code, out) = RunCli(
      {"--cert=" + c + "/mes.crt", "--coordinator=" + address, spec},
      "visforce-twin-operator");
  EXPECT_EQ(code, 2) << out;
  EXPECT_THAT(out, HasSubstr("need --cacert=FILE"));
  process->Signal(SIGTERM);
  EXPECT_TRUE(process->Wait(absl::Seconds(20)).ok());
}

// The procedure shipped for users (the paper's Table 1 through SVD
// registration) gives the numbers the paper's data supports.
TEST(Cli, PaperTable1RegistrationProcedure) {
  auto process = Subprocess::Start({BinaryPath("planning"),
                                    "--listen=127.0.0.1:0",
                                    "--metrics_listen=127.0.0.1:0"});
  ASSERT_TRUE(process.ok()) << process.status();
  auto line = (*process)->WaitForLine("serving grpc=", absl::Seconds(30));
  ASSERT_TRUE(line.ok()) << line.status();
  const auto [code, out] = RunCli(
      {"call", ParseServingLine(*line).grpc,
       "visforce.v1.PlanningService/RegisterPointSets",
       absl::StrCat("@", VISFORCE_SOURCE_DIR,
                    "/clients/procedures/paper_table1_register.json")});
  ASSERT_EQ(code, 0) << out;
  const size_t at = out.find("\"rms_3d_m\": ");
  ASSERT_NE(at, std::string::npos) << out;
  const double rms = std::stod(out.substr(at + 12));
  EXPECT_GT(rms, 0.0005);  // 0.557 mm on the paper's data
  EXPECT_LT(rms, 0.0006);
  EXPECT_THAT(out, HasSubstr("\"name\": \"hole_08\""));
}

}  // namespace
}  // namespace visforce::testing
