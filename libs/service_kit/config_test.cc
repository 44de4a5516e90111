#include "libs/service_kit/config.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cstdio>
#include <fstream>

#include "libs/service_kit/server_options.pb.h"

namespace visforce::service_kit {
namespace {

using ::testing::HasSubstr;

TEST(ParseOptionsText, TextProtoSetsFields) {
  ServerOptions options;
  ASSERT_TRUE(ParseOptionsText("listen: \"0.0.0.0:50051\"\nlog_level: \"debug\"",
                               "t", false, &options)
                  .ok());
  EXPECT_EQ(options.listen(), "0.0.0.0:50051");
  EXPECT_EQ(options.log_level(), "debug");
}

TEST(ParseOptionsText, UnknownFieldNamesLineAndField) {
  ServerOptions options;
  const absl::Status s = ParseOptionsText(
      "listen: \"a:1\"\nlisten_port: 5", "cfg.textproto", false, &options);
  ASSERT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(s.message()), HasSubstr("cfg.textproto:2:"));
  EXPECT_THAT(std::string(s.message()), HasSubstr("listen_port"));
  EXPECT_EQ(std::string(s.message()).find('\n'), std::string::npos);
}

TEST(ParseOptionsText, MalformedTextIsAnError) {
  ServerOptions options;
  const absl::Status s =
      ParseOptionsText("listen: {", "cfg", false, &options);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(s.message()), HasSubstr("cfg:1:"));
}

TEST(ParseOptionsText, JsonAcceptedAndUnknownRejected) {
  ServerOptions options;
  ASSERT_TRUE(ParseOptionsText(R"({"listen": "127.0.0.1:1", "metricsListen": "127.0.0.1:2"})",
                               "c.json", true, &options)
                  .ok());
  EXPECT_EQ(options.metrics_listen(), "127.0.0.1:2");
  const absl::Status s =
      ParseOptionsText(R"({"lisen": "x"})", "c.json", true, &options);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(s.message()), HasSubstr("c.json"));
}

TEST(LoadOptionsFile, MissingFileIsNotFound) {
  ServerOptions options;
  EXPECT_EQ(LoadOptionsFile("/nonexistent/x.textproto", &options).code(),
            absl::StatusCode::kNotFound);
}

// Issue 13: a directory was read as an empty file; missing and unreadable
// said the same.
TEST(LoadOptionsFile, ADirectoryOrAnUnreadableFileIsRefusedSayingWhich) {
  ServerOptions options;
  const absl::Status dir = LoadOptionsFile(::testing::TempDir(), &options);
  EXPECT_EQ(dir.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(dir.message()),
              HasSubstr(": is a directory; give the config file in it"));
  const absl::Status missing =
      LoadOptionsFile("/nonexistent/x.textproto", &options);
  EXPECT_THAT(std::string(missing.message()), HasSubstr("no such file"));
  // A path through a file: there is something, it is not readable as asked.
  const std::string file = ::testing::TempDir() + "/config_test_plain";
  std::ofstream(file) << "";
  const absl::Status through = LoadOptionsFile(file + "/x", &options);
  EXPECT_EQ(through.code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(std::string(through.message()), HasSubstr("Not a directory"));
  if (geteuid() != 0) {  // root reads anything
    const std::string locked = ::testing::TempDir() + "/config_test_locked";
    std::ofstream(locked) << "";
    chmod(locked.c_str(), 0);
    const absl::Status denied = LoadOptionsFile(locked, &options);
    EXPECT_EQ(denied.code(), absl::StatusCode::kFailedPrecondition);
    EXPECT_THAT(std::string(denied.message()), HasSubstr("Permission denied"));
    std::remove(locked.c_str());
  }
  std::remove(file.c_str());
}

TEST(LoadOptionsFile, ChoosesJsonByExtension) {
  const std::string path = ::testing::TempDir() + "/config_test_opts.json";
  std::ofstream(path) << R"({"logLevel": "warn"})";
  ServerOptions options;
  ASSERT_TRUE(LoadOptionsFile(path, &options).ok());
  EXPECT_EQ(options.log_level(), "warn");
  std::remove(path.c_str());
}

TEST(ParseHostPort, AcceptsHostPortAndIpv6) {
  auto a = ParseHostPort("127.0.0.1:50051", "f");
  ASSERT_TRUE(a.ok());
  EXPECT_EQ(a->host, "127.0.0.1");
  EXPECT_EQ(a->port, 50051);
  auto b = ParseHostPort("[::1]:0", "f");
  ASSERT_TRUE(b.ok());
  EXPECT_EQ(b->host, "::1");
  EXPECT_EQ(b->port, 0);
}

TEST(ParseHostPort, RejectsWithFieldName) {
  for (const char* bad : {"localhost", ":50051", "h:65536", "h:x", "::1:5",
                          "[::1]5", ""}) {
    auto r = ParseHostPort(bad, "server.listen");
    ASSERT_FALSE(r.ok()) << bad;
    EXPECT_THAT(std::string(r.status().message()), HasSubstr("server.listen"))
        << bad;
  }
}

}  // namespace
}  // namespace visforce::service_kit
