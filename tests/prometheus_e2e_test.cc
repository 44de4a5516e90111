// A real Prometheus (Debian's `prometheus`) scraping the whole suite on the
// cell twin: the shipped scrape config and alerts (deploy/prometheus/) with
// each target moved to where this test's processes serve, then through
// Prometheus's HTTP API: all eight targets up (seven services and the twin), the eight alert rules loaded,
// the RSI, tracking and sensor series with values, and every PromQL
// expression of the Grafana dashboard (deploy/grafana/dashboards/cell.json)
// answering with data.
#include <google/protobuf/struct.pb.h>
#include <google/protobuf/util/json_util.h>
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <csignal>
#include <fstream>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/match.h"
#include "absl/strings/str_replace.h"
#include "absl/strings/str_split.h"
#include "grpc/health/v1/health.grpc.pb.h"
#include "libs/service_kit/client/http_get.h"
#include "tests/twin_processes.h"

namespace visforce::testing {
namespace {

using google::protobuf::Struct;
using google::protobuf::Value;

constexpr char kPrometheus[] = "/usr/bin/prometheus";

std::string UrlEncode(const std::string& s) {
  std::string out;
  for (unsigned char c : s) {
    if (isalnum(c) || c == '-' || c == '_' || c == '.' || c == '~') {
      out += static_cast<char>(c);
    } else {
      out += absl::StrFormat("%%%02X", c);
    }
  }
  return out;
}

class Prometheus {
 public:
  explicit Prometheus(uint16_t port) : port_(port) {}
  // The parsed JSON of GET path, or an empty Struct.
  Struct Get(const std::string& path) const {
    Struct out;
    auto body = service_kit::client::HttpGet("127.0.0.1", port_, path);
    if (!body.ok()) return out;
    if (!google::protobuf::util::JsonStringToMessage(*body, &out).ok()) {
      return Struct();
    }
    return out;
  }
  // The result vector of an instant query (empty on error).
  std::vector<Value> Query(const std::string& promql) const {
    const Struct r = Get("/api/v1/query?query=" + UrlEncode(promql));
    std::vector<Value> out;
    auto status = r.fields().find("status");
    if (status == r.fields().end() || status->second.string_value() != "success") {
      return out;
    }
    const Value& result =
        r.fields().at("data").struct_value().fields().at("result");
    for (const Value& v : result.list_value().values()) out.push_back(v);
    return out;
  }
  bool Ready() const {
    return service_kit::client::HttpGet("127.0.0.1", port_, "/-/ready").ok();
  }

 private:
  uint16_t port_;
};

double SampleValue(const Value& v) {
  const auto& pair = v.struct_value().fields().at("value").list_value();
  return std::stod(pair.values(1).string_value());
}

TEST(PrometheusE2E, ScrapesTheSuiteOnTheTwinAndAnswersTheDashboard) {
  ASSERT_EQ(access(kPrometheus, X_OK), 0)
      << kPrometheus << " missing: scripts/setup installs Debian's prometheus";
  const std::string rsi = absl::StrCat("127.0.0.1:", FreeUdpPort());
  const std::string netft = absl::StrCat("127.0.0.1:", FreeUdpPort());
  const std::string natnet = absl::StrCat(FreeUdpPort());
  // Motion first (the twin's controller stops RSI when nobody answers).
  Running motion = StartService(
      "motion", absl::StrReplaceAll(LocalConfig("motion"),
                                    {{"127.0.0.1:49152", rsi}}));
  ASSERT_NE(motion.channel, nullptr);
  Running cellsim = StartService(
      "cellsim", absl::StrReplaceAll(LocalConfig("cellsim"),
                                     {{"127.0.0.1:49152", rsi},
                                      {"127.0.0.1:49153", netft},
                                      {"127.0.0.1:1510", "127.0.0.1:" + natnet}}));
  ASSERT_NE(cellsim.channel, nullptr);
  Running tracking = StartService(
      "tracking", absl::StrReplaceAll(LocalConfig("tracking"),
                                      {{"command_port: 1510",
                                        "command_port: " + natnet}}));
  Running sensor = StartService(
      "sensor", absl::StrReplaceAll(LocalConfig("sensor"),
                                    {{"127.0.0.1:49153", netft}}));
  const std::string dir = ::testing::TempDir();
  const std::string pid = absl::StrCat(getpid());
  Running calibration = StartService(
      "calibration",
      absl::StrReplaceAll(LocalConfig("calibration"),
                          {{"visforce-calibration.db",
                            absl::StrCat(dir, "/", pid, "_prom_cal.db")}}));
  Running metrology = StartService(
      "metrology",
      absl::StrReplaceAll(LocalConfig("metrology"),
                          {{"visforce-metrology.db",
                            absl::StrCat(dir, "/", pid, "_prom_met.db")}}));
  Running planning = StartService("planning", LocalConfig("planning"));
  Running coordinator = StartService(
      "coordinator",
      absl::StrReplaceAll(LocalConfig("coordinator"),
                          {{"visforce-coordinator.db",
                            absl::StrCat(dir, "/", pid, "_prom_coord.db")}}));
  for (const Running* r : {&tracking, &sensor, &calibration, &metrology,
                           &planning, &coordinator}) {
    ASSERT_NE(r->channel, nullptr);
  }

  // An RPC on every server (health), so each has its RPC series.
  for (const auto* r : {&motion, &cellsim, &tracking, &sensor, &calibration,
                        &metrology, &planning, &coordinator}) {
    auto stub = grpc::health::v1::Health::NewStub(r->channel);
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() +
                         std::chrono::seconds(10));
    grpc::health::v1::HealthCheckResponse response;
    ASSERT_TRUE(stub->Check(&context, {}, &response).ok());
  }

  // The shipped config, every target where this test's process serves it,
  // scraped every second instead of 5 s.
  const std::string source = VISFORCE_SOURCE_DIR "/deploy/prometheus/";
  std::string config = ReadFile(source + "prometheus.yml");
  const std::vector<std::pair<std::string, const Running*>> targets = {
      {"127.0.0.1:9150", &coordinator}, {"127.0.0.1:9151", &tracking},
      {"127.0.0.1:9152", &sensor},      {"127.0.0.1:9153", &calibration},
      {"127.0.0.1:9154", &metrology},   {"127.0.0.1:9155", &planning},
      {"127.0.0.1:9156", &motion},      {"127.0.0.1:9159", &cellsim}};
  for (const auto& [shipped, running] : targets) {
    ASSERT_THAT(config, ::testing::HasSubstr("\"" + shipped + "\""));
    config = absl::StrReplaceAll(
        config, {{"\"" + shipped + "\"",
                  absl::StrCat("\"", running->endpoints.metrics_host, ":",
                               running->endpoints.metrics_port, "\"")}});
  }
  config = absl::StrReplaceAll(config, {{"scrape_interval: 5s", "scrape_interval: 1s"},
                                        {"evaluation_interval: 5s",
                                         "evaluation_interval: 1s"}});
  const std::string config_path = WriteTempFile("prometheus.yml", config);
  // rule_files are relative to the config's directory.
  const std::string config_dir = config_path.substr(0, config_path.rfind('/'));
  {
    std::ofstream(config_dir + "/alerts.yml") << ReadFile(source + "alerts.yml");
  }
  const uint16_t port = FreeTcpPort();
  auto server = Subprocess::Start(
      {kPrometheus, "--config.file=" + config_path,
       absl::StrCat("--storage.tsdb.path=", dir, "/", pid, "_prom_data"),
       absl::StrCat("--web.listen-address=127.0.0.1:", port),
       "--log.level=warn"});
  ASSERT_TRUE(server.ok()) << server.status();
  const Prometheus prometheus(port);
  ASSERT_TRUE(WaitFor([&] { return prometheus.Ready(); }, 30));

  // All eight targets up.
  ASSERT_TRUE(WaitFor(
      [&] { return prometheus.Query("up == 1").size() == targets.size(); }, 30))
      << "targets up: " << prometheus.Query("up == 1").size();
  for (const Value& v : prometheus.Query("up")) {
    EXPECT_EQ(SampleValue(v), 1)
        << v.struct_value().fields().at("metric").DebugString();
  }

  // The alerts are loaded and healthy.
  const Struct rules = prometheus.Get("/api/v1/rules");
  int alert_rules = 0;
  for (const Value& g : rules.fields().at("data").struct_value().fields().at(
           "groups").list_value().values()) {
    for (const Value& r :
         g.struct_value().fields().at("rules").list_value().values()) {
      ++alert_rules;
      EXPECT_EQ(r.struct_value().fields().at("health").string_value(), "ok")
          << r.struct_value().fields().at("name").string_value();
    }
  }
  EXPECT_EQ(alert_rules, 9);
  // Every series an alert reads exists (a renamed metric would leave its
  // alert silent for ever; promtool's unit tests cannot see that).
  const std::string alerts = ReadFile(source + "alerts.yml");
  std::vector<std::string> names;
  for (absl::string_view line : absl::StrSplit(alerts, '\n')) {
    if (!absl::StrContains(line, "expr:")) continue;
    for (size_t at = line.find("visforce_"); at != absl::string_view::npos;
         at = line.find("visforce_", at + 1)) {
      size_t end = at;
      while (end < line.size() && (isalnum(line[end]) || line[end] == '_')) ++end;
      names.emplace_back(line.substr(at, end - at));
    }
  }
  EXPECT_GE(names.size(), 8u);
  for (const std::string& name : names) {
    EXPECT_TRUE(WaitFor(
        [&] { return !prometheus.Query("count(" + name + ")").empty(); }, 10))
        << "alerts.yml reads " << name << ", which no target exports";
  }

  // RSI, tracking and sensor series with live values (rates need two
  // scrapes).
  for (const std::string& expr :
       {std::string("visforce_motion_rsi_telegrams_total > 100"),
        std::string("rate(visforce_motion_rsi_telegrams_total[10s]) > 150"),
        std::string("visforce_motion_rsi_connected == 1"),
        std::string("rate(visforce_tracking_frames_total[10s]) > 100"),
        std::string("rate(visforce_sensor_samples_total[10s]) > 100"),
        // RPC series: every server counted its health check.
        std::string("count(count by (job) ({__name__=~\"visforce_.*_grpc_requests_total\", service=\"grpc.health.v1.Health\", method=\"Check\"})) == 8")}) {
    EXPECT_TRUE(WaitFor([&] { return !prometheus.Query(expr).empty(); }, 30))
        << expr;
  }

  // Every expression of the dashboard parses and has data.
  Struct dashboard;
  ASSERT_TRUE(google::protobuf::util::JsonStringToMessage(
                  ReadFile(VISFORCE_SOURCE_DIR
                           "/deploy/grafana/dashboards/cell.json"),
                  &dashboard)
                  .ok());
  int expressions = 0;
  for (const Value& panel :
       dashboard.fields().at("panels").list_value().values()) {
    for (const Value& target :
         panel.struct_value().fields().at("targets").list_value().values()) {
      const std::string expr =
          target.struct_value().fields().at("expr").string_value();
      ++expressions;
      EXPECT_TRUE(WaitFor([&] { return !prometheus.Query(expr).empty(); }, 20))
          << panel.struct_value().fields().at("title").string_value() << ": "
          << expr;
    }
  }
  EXPECT_GE(expressions, 15);

  (*server)->Signal(SIGTERM);
  EXPECT_TRUE((*server)->Wait(absl::Seconds(20)).ok());
  StopAll({&coordinator, &planning, &metrology, &calibration, &sensor,
           &tracking, &cellsim, &motion});
}

}  // namespace
}  // namespace visforce::testing
