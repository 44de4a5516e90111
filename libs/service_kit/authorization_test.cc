// The authorization rules against the roles issue 12 asks for (written out
// here by hand, not derived from the defaults).
#include "libs/service_kit/authorization.h"

#include <gmock/gmock.h>
#include <google/protobuf/text_format.h>
#include <gtest/gtest.h>

namespace visforce::service_kit {
namespace {

using ::testing::HasSubstr;

AuthorizationPolicy Defaults() {
  auto policy = AuthorizationPolicy::Create(AuthorizationOptions());
  EXPECT_TRUE(policy.ok()) << policy.status();
  return *policy;
}

struct Case {
  const char* identity;
  const char* path;
  bool allowed;
};

TEST(Authorization, DefaultsAreTheCellsRoles) {
  const AuthorizationPolicy policy = Defaults();
  const std::string m = "/visforce.v1.MotionService/";
  const std::string c = "/visforce.v1.CoordinatorService/";
  const std::string cal = "/visforce.v1.CalibrationService/";
  const std::vector<Case> cases = {
      // Only the coordinator moves the robot.
      {"coordinator", "MoveJoints", true},
      {"coordinator", "MoveLinear", true},
      {"coordinator", "ExecuteTrajectory", true},
      {"coordinator", "Approach", true},
      {"coordinator", "Insert", true},
      {"mes", "MoveJoints", false},
      {"reader", "MoveLinear", false},
      {"planning", "ExecuteTrajectory", false},
      {"metrology", "Approach", false},
      {"sensor", "Insert", false},
      {"mes", "Insert", false},
      // Stop: every known client.
      {"reader", "Stop", true},
      {"mes", "Stop", true},
      {"tracking", "Stop", true},
      {"someone-else", "Stop", true},
      // Reads.
      {"reader", "GetState", true},
      {"reader", "StreamState", true},
      {"planning", "GetState", true},
      {"someone-else", "GetState", false},
  };
  for (const Case& k : cases) {
    EXPECT_EQ(policy.Allows({k.identity}, m + k.path), k.allowed)
        << k.identity << " " << k.path;
  }
  const std::vector<Case> jobs = {
      {"mes", "CreateJob", true},
      {"mes", "StartJob", true},
      {"mes", "AbortJob", true},
      {"mes", "ConfirmOperatorStep", true},
      {"mes", "GetJob", true},
      {"mes", "ListJobs", true},
      {"mes", "WatchJob", true},
      {"reader", "GetJob", true},
      {"reader", "WatchJob", true},
      {"reader", "CreateJob", false},
      {"reader", "StartJob", false},
      {"reader", "AbortJob", false},
      {"reader", "ConfirmOperatorStep", false},
      {"motion", "CreateJob", false},
  };
  for (const Case& k : jobs) {
    EXPECT_EQ(policy.Allows({k.identity}, c + k.path), k.allowed)
        << k.identity << " " << k.path;
  }
  // Calibration's writes: the coordinator only.
  for (const char* write : {"SolveHandEye", "SolvePivot", "VerifyHandEye",
                            "GenerateHandEyePoses", "ActivateCalibration"}) {
    EXPECT_TRUE(policy.Allows({"coordinator"}, cal + write)) << write;
    for (const char* other : {"mes", "reader", "metrology", "planning"}) {
      EXPECT_FALSE(policy.Allows({other}, cal + write)) << other << write;
    }
  }
  EXPECT_TRUE(policy.Allows({"metrology"}, cal + "GetCalibration"));
  EXPECT_TRUE(policy.Allows({"reader"}, cal + "ListCalibrations"));
  // Other writes of the suite: nobody but the coordinator.
  for (const char* path : {"/visforce.v1.SensorService/Tare",
                           "/visforce.v1.SensorService/SetPayload",
                           "/visforce.v1.TrackingService/DefineRigidBody",
                           "/visforce.v1.MetrologyService/DeletePointSet",
                           "/visforce.v1.MetrologyService/MeasurePoint"}) {
    EXPECT_FALSE(policy.Allows({"reader"}, path)) << path;
    EXPECT_FALSE(policy.Allows({"mes"}, path)) << path;
    EXPECT_TRUE(policy.Allows({"coordinator"}, path)) << path;
  }
}

TEST(Authorization, HealthAndReflectionAreOpenEvenWithoutIdentity) {
  const AuthorizationPolicy policy = Defaults();
  EXPECT_TRUE(policy.Allows({}, "/grpc.health.v1.Health/Check"));
  EXPECT_TRUE(policy.Allows(
      {}, "/grpc.reflection.v1alpha.ServerReflection/ServerReflectionInfo"));
  // "*" needs a verified client: no identity, no Stop.
  EXPECT_FALSE(policy.Allows({}, "/visforce.v1.MotionService/Stop"));
  EXPECT_FALSE(policy.Allows({}, "/visforce.v1.MotionService/GetState"));
}

TEST(Authorization, AnyOfTheCertificateNamesMatches) {
  const AuthorizationPolicy policy = Defaults();
  EXPECT_TRUE(policy.Allows({"cell7-coordinator", "coordinator"},
                            "/visforce.v1.MotionService/MoveJoints"));
}

TEST(Authorization, ReadGroupIsTheVerbsNotThePrefix) {
  for (const char* read : {"GetPose", "ListJobs", "StreamWrench", "WatchJob"}) {
    EXPECT_TRUE(IsReadMethod(read)) << read;
  }
  for (const char* write :
       {"Get", "Getaway", "Listen", "Streamline", "MoveJoints", "Tare"}) {
    EXPECT_FALSE(IsReadMethod(write)) << write;
  }
}

TEST(Authorization, ConfiguredRulesReplaceTheDefaults) {
  AuthorizationOptions options;
  ASSERT_TRUE(google::protobuf::TextFormat::ParseFromString(
      R"pb(enabled: true
           rule {
             identity: "cell7-mes"
             allow: "visforce.v1.CoordinatorService/*"
           }
           rule { identity: "*" allow: "visforce.v1.MotionService/Stop" })pb",
      &options));
  auto policy = AuthorizationPolicy::Create(options);
  ASSERT_TRUE(policy.ok()) << policy.status();
  EXPECT_TRUE(policy->Allows({"cell7-mes"},
                             "/visforce.v1.CoordinatorService/StartJob"));
  EXPECT_FALSE(
      policy->Allows({"cell7-mes"}, "/visforce.v1.MotionService/GetState"));
  EXPECT_FALSE(
      policy->Allows({"coordinator"}, "/visforce.v1.MotionService/MoveJoints"));
  EXPECT_TRUE(policy->Allows({"x"}, "/visforce.v1.MotionService/Stop"));
}

TEST(Authorization, BadRulesNameTheField) {
  const std::vector<std::pair<std::string, std::string>> cases = {
      {R"pb(rule { allow: "*" })pb", "server.authorization.rule[0].identity"},
      {R"pb(rule { identity: "mes" })pb",
       "server.authorization.rule[0].allow: empty"},
      {R"pb(rule { identity: "mes" allow: "*" }
            rule { identity: "x" allow: "*" allow: "MoveJoints" })pb",
       "server.authorization.rule[1].allow[1]: \"MoveJoints\" is not"},
      {R"pb(rule { identity: "x" allow: "visforce.v1.MotionService/Move*" })pb",
       "rule[0].allow[0]"},
  };
  for (const auto& [text, message] : cases) {
    AuthorizationOptions options;
    ASSERT_TRUE(google::protobuf::TextFormat::ParseFromString(text, &options));
    auto policy = AuthorizationPolicy::Create(options);
    ASSERT_FALSE(policy.ok()) << text;
    EXPECT_EQ(policy.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_THAT(policy.status().message(), HasSubstr(message));
  }
}

}  // namespace
}  // namespace visforce::service_kit
