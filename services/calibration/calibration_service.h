// visforce-calibration: options, their checks, and the gRPC service.
#ifndef VISFORCE_SERVICES_CALIBRATION_CALIBRATION_SERVICE_H_
#define VISFORCE_SERVICES_CALIBRATION_CALIBRATION_SERVICE_H_

#include <Eigen/Geometry>
#include <functional>
#include <memory>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "libs/kinematics/kr210.h"
#include "libs/service_kit/metrics.h"
#include "libs/service_kit/service_host.h"
#include "libs/service_kit/service_main.h"
#include "services/calibration/calibration_options.pb.h"
#include "services/calibration/calibration_store.h"
#include "services/common/tool_source.h"
#include "visforce/v1/calibration.grpc.pb.h"

namespace visforce::calibration {

// Built-in defaults: loopback addresses and the default ports of README.md.
CalibrationOptions DefaultOptions();

// What start-up parses out of CalibrationOptions and the service keeps.
struct ParsedOptions {
  Eigen::Isometry3d X_flange_tool = Eigen::Isometry3d::Identity();  // unset
  bool has_X_flange_tool = false;
};

// Checked once at start-up (the message names the offending field); returns
// what it parsed, for Create, so nothing is parsed twice.
absl::StatusOr<ParsedOptions> ValidateOptions(
    const CalibrationOptions& options);

// The CalibrationService handlers: each converts the request (field-named
// INVALID_ARGUMENT on bad input), calls libs/calibration or the store, and
// converts back. Request details the proto leaves open:
//  - SolveHandEye: HandEyeNoise fields left 0 take the library defaults
//    (tracker 0.2 mm per axis and 1 mrad, robot 0.05 mm and 0.01 deg); a
//    set tracker_position_stddev_m needs all three components > 0.
//    `activate` needs `store`.
//  - VerifyHandEye: residuals are normalized with the noise model of the
//    record's stored inputs; `outlier` marks a sample outside the limits.
//  - GenerateHandEyePoses: count > 27 adds the half-angle tilts (at most 53
//    candidates); fewer than `count` poses come back when the filters reject
//    more. The first pose's joints are the IK solution nearest KUKA HOME.
class CalibrationServiceImpl final
    : public visforce::v1::CalibrationService::Service {
 public:
  // `metrics` must outlive the service (the host's).
  CalibrationServiceImpl(std::unique_ptr<CalibrationStore> store,
                         kinematics::Kr210Kinematics kinematics,
                         std::shared_ptr<services::ToolSource> tool,
                         service_kit::Metrics& metrics);

  grpc::Status SolveHandEye(grpc::ServerContext* context,
                            const v1::SolveHandEyeRequest* request,
                            v1::SolveHandEyeResponse* response) override;
  grpc::Status SolvePivot(grpc::ServerContext* context,
                          const v1::SolvePivotRequest* request,
                          v1::SolvePivotResponse* response) override;
  grpc::Status VerifyHandEye(grpc::ServerContext* context,
                             const v1::VerifyHandEyeRequest* request,
                             v1::VerifyHandEyeResponse* response) override;
  grpc::Status GenerateHandEyePoses(
      grpc::ServerContext* context,
      const v1::GenerateHandEyePosesRequest* request,
      v1::GenerateHandEyePosesResponse* response) override;
  grpc::Status GetCalibration(grpc::ServerContext* context,
                              const v1::GetCalibrationRequest* request,
                              v1::GetCalibrationResponse* response) override;
  grpc::Status ListCalibrations(
      grpc::ServerContext* context, const v1::ListCalibrationsRequest* request,
      v1::ListCalibrationsResponse* response) override;
  grpc::Status ActivateCalibration(
      grpc::ServerContext* context,
      const v1::ActivateCalibrationRequest* request,
      v1::CalibrationRecord* response) override;

 private:
  absl::Status DoSolveHandEye(const v1::SolveHandEyeRequest& request,
                              std::function<absl::Status()> check_interrupt,
                              v1::SolveHandEyeResponse& response);
  absl::Status DoSolvePivot(const v1::SolvePivotRequest& request,
                            v1::SolvePivotResponse& response);
  absl::Status DoVerifyHandEye(const v1::VerifyHandEyeRequest& request,
                               v1::VerifyHandEyeResponse& response);
  absl::Status DoGenerateHandEyePoses(
      const v1::GenerateHandEyePosesRequest& request,
      v1::GenerateHandEyePosesResponse& response);
  absl::Status DoGetCalibration(const v1::GetCalibrationRequest& request,
                                v1::GetCalibrationResponse& response);

  // visforce_calibration_solves_total{kind, method, code}.
  void CountSolve(const char* kind, const std::string& method,
                  const absl::Status& status);
  // Refreshes visforce_calibration_records{kind}.
  void UpdateRecordGauges();
  // Stores a solved record (kind, method and result set) with its inputs
  // and the request's provenance; updates the gauges.
  absl::StatusOr<v1::CalibrationRecord> StoreSolved(
      v1::CalibrationRecord record, const v1::CalibrationInputs& inputs,
      const std::string& created_by, const std::string& note, bool activate);

  std::unique_ptr<CalibrationStore> store_;
  const kinematics::Kr210Kinematics kinematics_;
  // GenerateHandEyePoses' tool: motion's (motion_address) or the option.
  const std::shared_ptr<services::ToolSource> tool_;
  service_kit::CounterFamily solves_;
  service_kit::GaugeFamily records_;
};

// Opens the store at options.database_path (a start-up failure names the
// path and why), builds the service and registers it with `host`; `parsed`
// is what ValidateOptions returned for `options`.
absl::StatusOr<std::unique_ptr<service_kit::ServiceInstance>> Create(
    const CalibrationOptions& options, const ParsedOptions& parsed,
    service_kit::ServiceHost& host);

}  // namespace visforce::calibration

#endif  // VISFORCE_SERVICES_CALIBRATION_CALIBRATION_SERVICE_H_
