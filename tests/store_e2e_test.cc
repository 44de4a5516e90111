// visforce-calibration's store across process deaths: a damaged file is
// refused at start (one line, exit 2), and every acknowledged record (and
// the active one) survives kill -9 followed by the loss of the -wal file.
#include <gmock/gmock.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cmath>
#include <fstream>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "libs/geometry/proto_conversions.h"
#include "tests/twin_processes.h"
#include "visforce/v1/calibration.grpc.pb.h"

namespace visforce::testing {
namespace {

using ::testing::HasSubstr;

std::string DbPath(const std::string& name) {
  return absl::StrCat(::testing::TempDir(), "/", getpid(), "_", name, ".db");
}

std::string ConfigFor(const std::string& db) {
  return absl::StrCat("database_path: \"", db, "\"\n");
}

// Poses of a probe pivoting about its tip p_world_pivot, tip 0.1 m along
// the body's z: a well-posed pivot calibration, stored (and activated).
v1::SolvePivotRequest PivotRequest(int index, bool activate) {
  v1::SolvePivotRequest request;
  request.set_probe_body("probe");
  request.set_store(true);
  request.set_activate(activate);
  request.set_created_by("store_e2e_test");
  request.set_note(absl::StrCat("record ", index));
  const Eigen::Vector3d p_probebody_tip(0, 0, 0.1 + 1e-4 * index);
  const Eigen::Vector3d p_world_pivot(0.5, 0.2, 1.0);
  for (int i = 0; i < 12; ++i) {
    const double a = 2 * M_PI * i / 12;
    const Eigen::Matrix3d R =
        (Eigen::AngleAxisd(0.5 * std::cos(a), Eigen::Vector3d::UnitX()) *
         Eigen::AngleAxisd(0.5 * std::sin(a), Eigen::Vector3d::UnitY()))
            .toRotationMatrix();
    Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
    X.linear() = R;
    X.translation() = p_world_pivot - R * p_probebody_tip;
    *request.add_samples() = geometry::ToProto(X, "world", "probe");
  }
  return request;
}

std::unique_ptr<v1::CalibrationService::Stub> Stub(const Running& r) {
  return v1::CalibrationService::NewStub(r.channel);
}

std::vector<v1::CalibrationRecord> ListAll(v1::CalibrationService::Stub& stub) {
  std::vector<v1::CalibrationRecord> all;
  v1::ListCalibrationsRequest request;
  do {
    grpc::ClientContext context;
    v1::ListCalibrationsResponse response;
    const grpc::Status s = stub.ListCalibrations(&context, request, &response);
    EXPECT_TRUE(s.ok()) << s.error_message();
    if (!s.ok()) break;
    all.insert(all.end(), response.records().begin(), response.records().end());
    request.set_page_token(response.next_page_token());
  } while (!request.page_token().empty());
  return all;
}

TEST(CalibrationStore, DamagedFileIsRefusedWithOneLineAndExit2) {
  const std::string db = DbPath("damaged");
  unlink(db.c_str());
  const std::string config = ConfigFor(db);
  {
    Running calibration = StartService("calibration", config);
    ASSERT_NE(calibration.channel, nullptr);
    auto stub = Stub(calibration);
    for (int i = 0; i < 40; ++i) {
      grpc::ClientContext context;
      v1::SolvePivotResponse response;
      const grpc::Status s =
          stub->SolvePivot(&context, PivotRequest(i, true), &response);
      ASSERT_TRUE(s.ok()) << s.error_message();
    }
    StopAll({&calibration});
  }
  // Garbage over the second page (a b-tree page of the records table).
  {
    std::fstream file(db, std::ios::in | std::ios::out | std::ios::binary);
    ASSERT_TRUE(file.good());
    file.seekp(4096 + 8);
    const std::string garbage(512, '\x5a');
    file.write(garbage.data(), garbage.size());
  }
  auto process = Subprocess::Start(
      {absl::StrCat(VISFORCE_BIN_DIR, "/visforce-calibration"),
       "--config=" + WriteTempFile("damaged.textproto", config),
       "--listen=127.0.0.1:0", "--metrics_listen=127.0.0.1:0"});
  ASSERT_TRUE(process.ok()) << process.status();
  auto status = (*process)->Wait(absl::Seconds(20));
  ASSERT_TRUE(status.ok()) << status.status();
  ASSERT_TRUE(WIFEXITED(*status));
  EXPECT_EQ(WEXITSTATUS(*status), 2);
  const std::string err = (*process)->Stderr();
  ASSERT_FALSE(err.empty());
  EXPECT_EQ(err.find('\n'), err.size() - 1) << err;
  EXPECT_THAT(err, HasSubstr("visforce-calibration: "));
  EXPECT_THAT(err, HasSubstr(db));
  EXPECT_THAT(err, HasSubstr("damaged"));
  EXPECT_TRUE((*process)->Stdout().empty()) << "it must not serve";
}

TEST(CalibrationStore, KillNineThenLostWalKeepsEveryAcknowledgedRecord) {
  const std::string db = DbPath("killed");
  unlink(db.c_str());
  const std::string config = ConfigFor(db);
  constexpr int kRecords = 30;
  std::string active_id;
  {
    Running calibration = StartService("calibration", config);
    ASSERT_NE(calibration.channel, nullptr);
    auto stub = Stub(calibration);
    for (int i = 0; i < kRecords; ++i) {
      grpc::ClientContext context;
      v1::SolvePivotResponse response;
      // Record 17 is the last one activated: the active one must stay it.
      const grpc::Status s =
          stub->SolvePivot(&context, PivotRequest(i, i <= 17), &response);
      ASSERT_TRUE(s.ok()) << s.error_message();
      if (i == 17) active_id = response.record().id();
    }
    calibration.process->Signal(SIGKILL);
    ASSERT_TRUE(calibration.process->Wait(absl::Seconds(10)).ok());
  }
  // The -wal file (if any) is lost: what was acknowledged is in the main
  // file.
  const std::string wal = db + "-wal";
  if (std::ifstream(wal).good()) {
    ASSERT_EQ(truncate(wal.c_str(), 0), 0);
  }
  Running calibration = StartService("calibration", config);
  ASSERT_NE(calibration.channel, nullptr);
  auto stub = Stub(calibration);
  const std::vector<v1::CalibrationRecord> all = ListAll(*stub);
  EXPECT_EQ(all.size(), static_cast<size_t>(kRecords));
  grpc::ClientContext context;
  v1::GetCalibrationRequest request;
  request.set_kind(v1::CALIBRATION_KIND_PROBE_TIP);
  v1::GetCalibrationResponse response;
  const grpc::Status s = stub->GetCalibration(&context, request, &response);
  ASSERT_TRUE(s.ok()) << s.error_message();
  EXPECT_EQ(response.record().id(), active_id);
  EXPECT_TRUE(response.record().active());
  StopAll({&calibration});
}

}  // namespace
}  // namespace visforce::testing
