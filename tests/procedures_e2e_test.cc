// The grpcurl procedure scripts (clients/procedures/) run as an operator
// runs them, against the services on the cell twin, with GRPCURL pointed at
// the CLI's grpcurl-compatible mode (`visforce grpcurl`), so the script
// lines real grpcurl would take are exercised: reflection only, -d inline
// and -d @ from stdin, server answers as JSON, errors as grpcurl prints
// them.
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_replace.h"
#include "tests/twin_processes.h"

namespace visforce::testing {
namespace {

using ::testing::HasSubstr;

struct Result {
  int exit_code = -1;
  std::string out, err;
};

class Procedures : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    const std::string natnet = absl::StrCat(FreeUdpPort());
    cellsim_ = new Running(StartService(
        "cellsim",
        absl::StrReplaceAll(
            LocalConfig("cellsim"),
            {{"127.0.0.1:49152", absl::StrCat("127.0.0.1:", FreeUdpPort())},
             {"127.0.0.1:49153", absl::StrCat("127.0.0.1:", FreeUdpPort())},
             {"127.0.0.1:1510", "127.0.0.1:" + natnet}})));
    tracking_ = new Running(StartService(
        "tracking", absl::StrReplaceAll(LocalConfig("tracking"),
                                        {{"command_port: 1510",
                                          "command_port: " + natnet}})));
    const std::string dir = absl::StrCat(::testing::TempDir(), "/", getpid());
    calibration_ = new Running(StartService(
        "calibration",
        absl::StrReplaceAll(LocalConfig("calibration"),
                            {{"visforce-calibration.db", dir + "_proc_cal.db"}})));
    planning_ = new Running(StartService(
        "planning", absl::StrReplaceAll(LocalConfig("planning"),
                                        {{"127.0.0.1:50053",
                                          calibration_->endpoints.grpc}})));
    metrology_ = new Running(StartService(
        "metrology",
        absl::StrReplaceAll(LocalConfig("metrology"),
                            {{"127.0.0.1:50051", tracking_->endpoints.grpc},
                             {"127.0.0.1:50053", calibration_->endpoints.grpc},
                             {"visforce-metrology.db", dir + "_proc_met.db"}})));
  }
  static void TearDownTestSuite() {
    StopAll({metrology_, planning_, calibration_, tracking_, cellsim_});
    for (Running* r : {metrology_, planning_, calibration_, tracking_, cellsim_}) {
      delete r;
    }
  }
  void SetUp() override {
    for (Running* r : {cellsim_, tracking_, calibration_, planning_, metrology_}) {
      ASSERT_NE(r->channel, nullptr);
    }
    ASSERT_TRUE(TrackingSees(*tracking_, "ee_body"));
  }

  // clients/procedures/<script> with the services' addresses and
  // GRPCURL="visforce grpcurl".
  static Result Run(const std::string& script,
                    const std::vector<std::string>& args = {},
                    double timeout_s = 60) {
    std::vector<std::string> argv = {
        "/usr/bin/env",
        absl::StrCat("GRPCURL=", VISFORCE_BIN_DIR, "/visforce grpcurl"),
        "TRACKING=" + tracking_->endpoints.grpc,
        "CALIBRATION=" + calibration_->endpoints.grpc,
        "PLANNING=" + planning_->endpoints.grpc,
        "METROLOGY=" + metrology_->endpoints.grpc,
        "CELLSIM=" + cellsim_->endpoints.grpc,
        "bash",
        absl::StrCat(VISFORCE_SOURCE_DIR, "/clients/procedures/", script)};
    argv.insert(argv.end(), args.begin(), args.end());
    Result r;
    auto p = Subprocess::Start(argv);
    EXPECT_TRUE(p.ok()) << p.status();
    if (!p.ok()) return r;
    auto status = (*p)->Wait(absl::Seconds(timeout_s));
    EXPECT_TRUE(status.ok()) << script << ": " << status.status();
    r.out = (*p)->Stdout();
    r.err = (*p)->Stderr();
    if (status.ok() && WIFEXITED(*status)) r.exit_code = WEXITSTATUS(*status);
    return r;
  }

  static Running* cellsim_;
  static Running* tracking_;
  static Running* calibration_;
  static Running* planning_;
  static Running* metrology_;
};

Running* Procedures::cellsim_ = nullptr;
Running* Procedures::tracking_ = nullptr;
Running* Procedures::calibration_ = nullptr;
Running* Procedures::planning_ = nullptr;
Running* Procedures::metrology_ = nullptr;

TEST_F(Procedures, CheckTrackerShowsTheBodiesAndAStillPose) {
  const Result r = Run("check_tracker.sh");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_THAT(r.out, HasSubstr("\"status\": \"SERVING\""));
  EXPECT_THAT(r.out, HasSubstr("\"name\": \"probe_body\""));
  EXPECT_THAT(r.out, HasSubstr("\"childFrame\": \"ee_body\""));
}

// The paper's Table 1 through -d @ (stdin): rms 0.557 mm as the paper's
// Table 3 gives.
TEST_F(Procedures, RegisterSetsGivesThePapersMatchingError) {
  const Result r = Run("register_sets.sh");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_THAT(r.out, HasSubstr("\"rms3dM\": 0.000556"));
}

// Calibrate the tip (15 s of pivoting on the twin), then measure a hole
// with it; a hole the twin does not have is NOT_FOUND, printed as grpcurl
// prints it.
TEST_F(Procedures, ProbeTipThenMeasureAHole) {
  const Result tip = Run("probe_tip.sh", {"15"}, 90);
  ASSERT_EQ(tip.exit_code, 0) << tip.err;
  EXPECT_THAT(tip.out, HasSubstr("\"id\": \"probe_tip-"));
  EXPECT_THAT(tip.out, HasSubstr("\"active\": true"));
  const Result point = Run("measure_point.sh", {"mount_hole_03"});
  ASSERT_EQ(point.exit_code, 0) << point.err;
  EXPECT_THAT(point.out, HasSubstr("\"pointWorld\""));
  EXPECT_THAT(point.out, HasSubstr("\"name\": \"mount_hole_03\""));
  const Result bad = Run("measure_point.sh", {"mount_hole_99"});
  EXPECT_EQ(bad.exit_code, 1);
  EXPECT_THAT(bad.err, HasSubstr("Code: NotFound"));
  EXPECT_THAT(bad.err, HasSubstr("hole_99"));
}

}  // namespace
}  // namespace visforce::testing
