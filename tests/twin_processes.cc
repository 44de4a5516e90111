#include "tests/twin_processes.h"

#include <gtest/gtest.h>
#include <netinet/in.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <fstream>
#include <sstream>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_replace.h"
#include "libs/service_kit/client/http_get.h"
#include "libs/service_kit/grpc_client_env.h"
#include "visforce/v1/cellsim.grpc.pb.h"
#include "visforce/v1/motion.grpc.pb.h"
#include "visforce/v1/tracking.grpc.pb.h"

namespace visforce::testing {

std::string ReadFile(const std::string& path) {
  std::ifstream in(path);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

std::string WriteTempFile(const std::string& name, const std::string& text) {
  const std::string path =
      absl::StrCat(::testing::TempDir(), "/", getpid(), "_twin_", name);
  std::ofstream(path) << text;
  return path;
}

namespace {

// A loopback port of `type` (SOCK_DGRAM, SOCK_STREAM) free right now.
uint16_t FreePort(int type) {
  const int fd = socket(AF_INET, type, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a);
  socklen_t len = sizeof a;
  getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len);
  close(fd);
  return ntohs(a.sin_port);
}

}  // namespace

uint16_t FreeUdpPort() { return FreePort(SOCK_DGRAM); }
uint16_t FreeTcpPort() { return FreePort(SOCK_STREAM); }

std::string LocalConfig(const std::string& name) {
  return ReadFile(absl::StrCat(VISFORCE_SOURCE_DIR, "/deploy/config/local/",
                               name, ".textproto"));
}

Running StartService(const std::string& name, const std::string& config,
                     const std::string& listen) {
  Running r;
  auto p = Subprocess::Start(
      {absl::StrCat(VISFORCE_BIN_DIR, "/visforce-", name),
       "--config=" + WriteTempFile(name + ".textproto", config),
       "--listen=" + listen, "--metrics_listen=127.0.0.1:0"});
  EXPECT_TRUE(p.ok()) << p.status();
  if (!p.ok()) return r;
  r.process = std::move(*p);
  auto line = r.process->WaitForLine("serving grpc=", absl::Seconds(30));
  EXPECT_TRUE(line.ok()) << name << ": " << line.status() << "\n"
                         << r.process->Stderr();
  if (!line.ok()) return r;
  r.endpoints = ParseServingLine(*line);
  r.channel = service_kit::CreateClientChannel(r.endpoints.grpc);
  return r;
}

void StopAll(std::initializer_list<Running*> running) {
  for (Running* r : running) {
    r->process->Signal(SIGTERM);
    auto status = r->process->Wait(absl::Seconds(20));
    ASSERT_TRUE(status.ok());
    EXPECT_TRUE(WIFEXITED(*status) && WEXITSTATUS(*status) == 0)
        << r->process->Stderr();
  }
}

bool TrackingSees(const Running& tracking, const std::string& body) {
  auto stub = v1::TrackingService::NewStub(tracking.channel);
  return WaitFor([&] {
    grpc::ClientContext c;
    v1::ListRigidBodiesResponse list;
    if (!stub->ListRigidBodies(&c, {}, &list).ok()) return false;
    for (const auto& b : list.bodies()) {
      if (b.definition().name() == body && b.tracked()) return true;
    }
    return false;
  });
}

double MetricValue(const std::string& body, const std::string& series) {
  const size_t at = body.find("\n" + series + " ");
  if (at == std::string::npos) return -1;
  return std::stod(body.substr(at + series.size() + 2));
}

double ServiceMetric(const Running& service, const std::string& series) {
  auto body = service_kit::client::HttpGet(service.endpoints.metrics_host,
                                           service.endpoints.metrics_port,
                                           "/metrics");
  return body.ok() ? MetricValue(*body, series) : -1;
}

std::string TempPath(const std::string& name) {
  const std::string path =
      absl::StrCat(::testing::TempDir(), "/", getpid(), "_", name);
  for (const char* suffix : {"", "-wal", "-shm"}) {
    std::remove((path + suffix).c_str());
  }
  return path;
}

namespace {

bool MotionIdle(const Running& motion) {
  grpc::ClientContext c;
  v1::RobotState s;
  return v1::MotionService::NewStub(motion.channel)->GetState(&c, {}, &s).ok() &&
         s.mode() == v1::MOTION_MODE_IDLE;
}

}  // namespace

int64_t TwinLateReplies(const Running& cellsim) {
  grpc::ClientContext c;
  v1::SimStatus s;
  if (!v1::CellSimService::NewStub(cellsim.channel)
           ->GetSimStatus(&c, {}, &s)
           .ok()) {
    return -1;
  }
  return static_cast<int64_t>(s.rsi_late_replies());
}

bool MotionStreamsFresh(const Running& motion) {
  grpc::ClientContext c;
  v1::RobotState s;
  return v1::MotionService::NewStub(motion.channel)->GetState(&c, {}, &s).ok() &&
         s.wrench_stream_connected() && s.pose_stream_connected() &&
         s.wrench_age_s() >= -0.01 && s.wrench_age_s() < 0.05 &&
         s.pose_age_s() >= -0.01 && s.pose_age_s() < 0.1;
}

bool Twin::ok() const {
  for (const Running* r :
       {&motion, &cellsim, &sensor, &tracking, &calibration, &planning,
        &metrology}) {
    if (r->channel == nullptr) return false;
  }
  return true;
}

std::string Twin::CoordinatorConfig(const std::string& db,
                                    const std::string& report_dir,
                                    const std::string& extra) const {
  return absl::StrCat(
      absl::StrReplaceAll(LocalConfig("coordinator"),
                          {{"127.0.0.1:50051", tracking.endpoints.grpc},
                           {"127.0.0.1:50052", sensor.endpoints.grpc},
                           {"127.0.0.1:50053", calibration.endpoints.grpc},
                           {"127.0.0.1:50054", metrology.endpoints.grpc},
                           {"127.0.0.1:50055", planning.endpoints.grpc},
                           {"127.0.0.1:50056", motion.endpoints.grpc},
                           {"\"visforce-coordinator.db\"",
                            absl::StrCat("\"", db, "\"")},
                           {"\"visforce-reports\"",
                            absl::StrCat("\"", report_dir, "\"")}}),
      "\n", extra);
}

void Twin::Stop() {
  StopAll({&metrology, &planning, &calibration, &tracking, &sensor, &cellsim,
           &motion});
}

std::unique_ptr<Twin> StartTwin(const std::string& tag) {
  auto twin = std::make_unique<Twin>();
  // Calibration first: motion's Approach reads the hand-eye from it. It
  // asks motion for the tool (its owner) only when asked for hand-eye poses,
  // so motion's address is chosen now and motion starts next.
  const std::string motion_address = absl::StrCat("127.0.0.1:", FreeTcpPort());
  twin->calibration = StartService(
      "calibration",
      absl::StrReplaceAll(LocalConfig("calibration"),
                          {{"visforce-calibration.db",
                            TempPath(tag + "_cal.db")},
                           {"127.0.0.1:50056", motion_address}}));
  if (twin->calibration.channel == nullptr) return twin;
  // Motion subscribes to sensor's and tracking's streams (reconnecting
  // until they serve): their addresses are chosen now, they start after
  // cellsim.
  const std::string tracking_address =
      absl::StrCat("127.0.0.1:", FreeTcpPort());
  const std::string sensor_address = absl::StrCat("127.0.0.1:", FreeTcpPort());
  twin->motion = StartService(
      "motion", absl::StrReplaceAll(LocalConfig("motion"),
                                    {{"127.0.0.1:49152", "127.0.0.1:0"},
                                     {"127.0.0.1:50051", tracking_address},
                                     {"127.0.0.1:50052", sensor_address},
                                     {"127.0.0.1:50053",
                                      twin->calibration.endpoints.grpc}}),
      motion_address);
  if (twin->motion.channel == nullptr) return twin;
  grpc::ClientContext c;
  v1::RobotState state;
  EXPECT_TRUE(v1::MotionService::NewStub(twin->motion.channel)
                  ->GetState(&c, {}, &state)
                  .ok());
  const std::string natnet = absl::StrCat(FreeUdpPort());
  const std::string rdt = absl::StrCat("127.0.0.1:", FreeUdpPort());
  twin->cellsim = StartService(
      "cellsim",
      absl::StrReplaceAll(
          LocalConfig("cellsim"),
          {{"127.0.0.1:49152", state.rsi().listen_address()},
           {"127.0.0.1:49153", rdt},
           {"127.0.0.1:1510", "127.0.0.1:" + natnet}}));
  if (twin->cellsim.channel == nullptr) return twin;
  twin->sensor = StartService(
      "sensor",
      absl::StrReplaceAll(LocalConfig("sensor"), {{"127.0.0.1:49153", rdt}}),
      sensor_address);
  twin->tracking = StartService(
      "tracking",
      absl::StrReplaceAll(LocalConfig("tracking"),
                          {{"command_port: 1510", "command_port: " + natnet}}),
      tracking_address);
  twin->planning = StartService(
      "planning", absl::StrReplaceAll(LocalConfig("planning"),
                                      {{"127.0.0.1:50053",
                                        twin->calibration.endpoints.grpc},
                                       {"127.0.0.1:50056",
                                        twin->motion.endpoints.grpc}}));
  twin->metrology = StartService(
      "metrology",
      absl::StrReplaceAll(LocalConfig("metrology"),
                          {{"127.0.0.1:50051", twin->tracking.endpoints.grpc},
                           {"127.0.0.1:50053", twin->calibration.endpoints.grpc},
                           {"visforce-metrology.db", TempPath(tag + "_met.db")}}));
  if (!twin->ok()) return twin;
  EXPECT_TRUE(TrackingSees(twin->tracking, "ee_body"));
  EXPECT_TRUE(WaitFor([&] { return MotionIdle(twin->motion); }));
  EXPECT_TRUE(WaitFor([&] { return MotionStreamsFresh(twin->motion); }))
      << "motion has no fresh samples from sensor's and tracking's streams";
  return twin;
}

}  // namespace visforce::testing
