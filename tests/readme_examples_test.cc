// The grpcurl and `visforce call` examples in README.md, checked against the
// API: each names a method that exists, on the port of the service that
// serves it, and its -d JSON (inline or the @file) parses into the method's
// request message with no unknown field. So a renamed field or RPC breaks
// this test, not a user's script.
#include <google/protobuf/descriptor.h>
#include <google/protobuf/dynamic_message.h>
#include <google/protobuf/util/json_util.h>
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "grpc/health/v1/health.pb.h"
#include "visforce/v1/calibration.pb.h"
#include "visforce/v1/cellsim.pb.h"
#include "visforce/v1/coordinator.pb.h"
#include "visforce/v1/metrology.pb.h"
#include "visforce/v1/motion.pb.h"
#include "visforce/v1/planning.pb.h"
#include "visforce/v1/sensor.pb.h"
#include "visforce/v1/tracking.pb.h"

namespace visforce::testing {
namespace {

namespace pb = google::protobuf;

std::string Read(const std::string& path) {
  std::ifstream in(path);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

// Splits a shell command line: whitespace-separated words, '...' quoted.
std::vector<std::string> ShellWords(const std::string& line) {
  std::vector<std::string> words;
  std::string word;
  bool in_word = false, quoted = false;
  for (char c : line) {
    if (quoted) {
      if (c == '\'') {
        quoted = false;
      } else {
        word += c;
      }
    } else if (c == '\'') {
      quoted = in_word = true;
    } else if (c == ' ' || c == '\t') {
      if (in_word) words.push_back(word);
      word.clear();
      in_word = false;
    } else {
      word += c;
      in_word = true;
    }
  }
  if (in_word) words.push_back(word);
  return words;
}

struct Example {
  std::string line;
  std::string address;  // HOST:PORT
  std::string method;   // pkg.Service/Method, or "" for list/describe
  std::optional<std::string> json;
  std::vector<std::string> files;  // -cacert, -cert, -key, --cacert=, ...
};

// Parses `grpcurl -plaintext [-d DATA] ADDRESS METHOD [< FILE]` (or with
// -cacert/-cert/-key FILE instead of -plaintext, kept in `files`) and
// `build/bin/visforce call ADDRESS METHOD [JSON|@FILE]`.
Example Parse(const std::string& line) {
  Example e;
  e.line = line;
  const std::vector<std::string> w = ShellWords(line);
  std::vector<std::string> positional;
  std::string data, redirect;
  for (size_t i = 1; i < w.size(); ++i) {
    if (w[i] == "-plaintext") continue;
    if ((w[i] == "-cacert" || w[i] == "-cert" || w[i] == "-key") &&
        i + 1 < w.size()) {
      e.files.push_back(w[++i]);
      continue;
    }
    if (absl::StartsWith(w[i], "--cacert=") ||
        absl::StartsWith(w[i], "--cert=") || absl::StartsWith(w[i], "--key=")) {
      e.files.push_back(w[i].substr(w[i].find('=') + 1));
      continue;
    }
    if (w[i] == "-d" && i + 1 < w.size()) {
      data = w[++i];
    } else if (w[i] == "<" && i + 1 < w.size()) {
      redirect = w[++i];
    } else {
      positional.push_back(w[i]);
    }
  }
  if (w[0] == "grpcurl") {
    if (data == "@") data = "@" + redirect;
    if (!positional.empty()) e.address = positional[0];
    if (positional.size() > 1 && absl::StrContains(positional[1], "/")) {
      e.method = positional[1];
    }
  } else {  // visforce call ADDRESS METHOD [DATA]
    if (positional.size() >= 3 && positional[0] == "call") {
      e.address = positional[1];
      e.method = positional[2];
      if (positional.size() > 3) data = positional[3];
    }
  }
  if (!data.empty()) {
    e.json = data[0] == '@'
                 ? Read(absl::StrCat(VISFORCE_SOURCE_DIR, "/", data.substr(1)))
                 : data;
  }
  return e;
}

const std::map<std::string, std::string>& DefaultPorts() {
  static const auto* ports = new std::map<std::string, std::string>{
      {"visforce.v1.CoordinatorService", "50050"},
      {"visforce.v1.TrackingService", "50051"},
      {"visforce.v1.SensorService", "50052"},
      {"visforce.v1.CalibrationService", "50053"},
      {"visforce.v1.MetrologyService", "50054"},
      {"visforce.v1.PlanningService", "50055"},
      {"visforce.v1.MotionService", "50056"},
      {"visforce.v1.CellSimService", "50059"},
  };
  return *ports;
}

TEST(ReadmeExamples, EveryCallNamesARealMethodOnItsPortWithValidJson) {
  // Link every generated file into the pool.
  for (const pb::Descriptor* d :
       {v1::GetStateRequest::descriptor(), v1::GetPoseRequest::descriptor(),
        v1::GetWrenchRequest::descriptor(),
        v1::ListCalibrationsRequest::descriptor(),
        v1::RegisterPointSetsRequest::descriptor(),
        v1::GetGroundTruthRequest::descriptor(),
        v1::ListJobsRequest::descriptor(),
        v1::ListPointSetsRequest::descriptor(),
        grpc::health::v1::HealthCheckRequest::descriptor()}) {
    ASSERT_NE(d, nullptr);
  }
  const std::string readme = Read(absl::StrCat(VISFORCE_SOURCE_DIR, "/README.md"));
  ASSERT_FALSE(readme.empty());
  std::vector<Example> examples;
  for (absl::string_view raw : absl::StrSplit(readme, '\n')) {
    const std::string line(absl::StripLeadingAsciiWhitespace(raw));
    if (absl::StartsWith(line, "grpcurl -plaintext") ||
        absl::StartsWith(line, "grpcurl -cacert") ||
        absl::StartsWith(line, "build/bin/visforce call ") ||
        absl::StartsWith(line, "build/bin/visforce --cacert")) {
      examples.push_back(Parse(line));
    }
  }
  // The README has 17 of them; fewer means this parser lost them.
  ASSERT_GE(examples.size(), 15u);
  int methods = 0;
  pb::DynamicMessageFactory factory;
  const std::string dev_ca =
      Read(absl::StrCat(VISFORCE_SOURCE_DIR, "/scripts/dev-ca"));
  int tls = 0;
  for (const Example& e : examples) {
    SCOPED_TRACE(e.line);
    // TLS examples name the files scripts/dev-ca makes (and both halves of
    // a client identity).
    for (const std::string& file : e.files) {
      ASSERT_THAT(file, ::testing::StartsWith("deploy/certs/"));
      const std::string stem =
          file.substr(13, file.rfind('.') - 13);  // "deploy/certs/" = 13
      EXPECT_TRUE(stem == "ca" ||
                  absl::StrContains(dev_ca, absl::StrCat(" ", stem, " ")) ||
                  absl::StrContains(dev_ca, absl::StrCat("(", stem, " ")) ||
                  absl::StrContains(dev_ca, absl::StrCat(" ", stem, ")")))
          << stem << " is not an identity scripts/dev-ca makes";
    }
    if (!e.files.empty()) ++tls;
    if (absl::StartsWith(e.line, "build/bin/visforce --cacert")) continue;
    ASSERT_THAT(e.address, ::testing::StartsWith("127.0.0.1:"));
    if (e.method.empty()) continue;
    ++methods;
    const std::vector<std::string> parts = absl::StrSplit(e.method, '/');
    ASSERT_EQ(parts.size(), 2u);
    const pb::ServiceDescriptor* service =
        pb::DescriptorPool::generated_pool()->FindServiceByName(parts[0]);
    ASSERT_NE(service, nullptr) << "no service " << parts[0];
    const pb::MethodDescriptor* method = service->FindMethodByName(parts[1]);
    ASSERT_NE(method, nullptr) << "no method " << e.method;
    const auto port = DefaultPorts().find(parts[0]);
    if (port != DefaultPorts().end()) {
      EXPECT_EQ(e.address, "127.0.0.1:" + port->second)
          << parts[0] << " is served on port " << port->second;
    }
    if (e.json.has_value()) {
      std::unique_ptr<pb::Message> request(
          factory.GetPrototype(method->input_type())->New());
      const auto status = pb::util::JsonStringToMessage(*e.json, request.get());
      EXPECT_TRUE(status.ok()) << status.ToString();
    }
  }
  EXPECT_GE(methods, 13);
  EXPECT_GE(tls, 4);
}

TEST(ReadmeExamples, TheParserSeesWhatGrpcurlSees) {
  const Example e = Parse(
      "grpcurl -plaintext -d '{\"reason\": \"a b\"}' 127.0.0.1:50056 "
      "visforce.v1.MotionService/Stop");
  EXPECT_EQ(e.address, "127.0.0.1:50056");
  EXPECT_EQ(e.method, "visforce.v1.MotionService/Stop");
  EXPECT_EQ(e.json, "{\"reason\": \"a b\"}");
  const Example f = Parse(
      "grpcurl -plaintext -d @ 127.0.0.1:50055 "
      "visforce.v1.PlanningService/RegisterPointSets < "
      "clients/procedures/paper_table1_register.json");
  ASSERT_TRUE(f.json.has_value());
  EXPECT_THAT(*f.json, ::testing::HasSubstr("hole_01"));
  // A misspelt field is caught.
  pb::DynamicMessageFactory factory;
  std::unique_ptr<pb::Message> m(
      factory.GetPrototype(v1::StopRequest::descriptor())->New());
  EXPECT_FALSE(pb::util::JsonStringToMessage("{\"raison\": \"x\"}", m.get()).ok());
}

}  // namespace
}  // namespace visforce::testing
