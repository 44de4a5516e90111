// visforce-metrology: options, their checks, and the gRPC service.
#ifndef VISFORCE_SERVICES_METROLOGY_METROLOGY_SERVICE_H_
#define VISFORCE_SERVICES_METROLOGY_METROLOGY_SERVICE_H_

#include <memory>
#include <optional>
#include <string>

#include <Eigen/Core>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "libs/metrology/pivot_coverage.h"
#include "libs/metrology/point_measurement.h"
#include "libs/service_kit/metrics.h"
#include "libs/service_kit/service_host.h"
#include "libs/service_kit/service_main.h"
#include "services/metrology/metrology_options.pb.h"
#include "services/metrology/point_set_store.h"
#include "services/metrology/remote_services.h"
#include "visforce/v1/metrology.grpc.pb.h"

namespace visforce::metrology {

// Built-in defaults: loopback addresses and the default ports of README.md.
MetrologyOptions DefaultOptions();

// Checked once at start-up; the message names the offending field.
absl::Status ValidateOptions(const MetrologyOptions& options);

// The MetrologyService handlers: each checks the request (field-named
// INVALID_ARGUMENT), runs the procedure of libs/metrology on tracking's
// pose stream, asks calibration for the tip record or the pivot solve, and
// converts back (metrology.proto says what each RPC promises). Metrics:
//   visforce_metrology_points_measured_total        points taken
//   visforce_metrology_dwell_seconds                from start (or prompt)
//                                                   to the point taken
//   visforce_metrology_failures_total{reason}       refused or failed RPCs:
//     invalid_request, set_exists, no_probe_calibration, body_lost,
//     not_still, pivot_coverage, solver, tracking_unavailable,
//     calibration_unavailable, cancelled, store
//   visforce_metrology_point_sets                   sets stored
class MetrologyServiceImpl final : public visforce::v1::MetrologyService::Service {
 public:
  // `metrics` must outlive the service (the host's).
  MetrologyServiceImpl(const MetrologyOptions& options,
                       std::unique_ptr<PointSetStore> store,
                       std::unique_ptr<TrackingClient> tracking,
                       std::unique_ptr<CalibrationClient> calibration,
                       service_kit::Metrics& metrics);

  grpc::Status CalibrateProbe(grpc::ServerContext* context,
                              const v1::CalibrateProbeRequest* request,
                              v1::SolvePivotResponse* response) override;
  grpc::Status MeasurePoint(grpc::ServerContext* context,
                            const v1::MeasurePointRequest* request,
                            v1::MeasurePointResponse* response) override;
  grpc::Status MeasurePointSet(
      grpc::ServerContext* context, const v1::MeasurePointSetRequest* request,
      grpc::ServerWriter<v1::MeasurePointSetEvent>* writer) override;
  grpc::Status GetPointSet(grpc::ServerContext* context,
                           const v1::GetPointSetRequest* request,
                           v1::PointSet* response) override;
  grpc::Status ListPointSets(grpc::ServerContext* context,
                             const v1::ListPointSetsRequest* request,
                             v1::ListPointSetsResponse* response) override;
  grpc::Status DeletePointSet(grpc::ServerContext* context,
                              const v1::DeletePointSetRequest* request,
                              v1::DeletePointSetResponse* response) override;

  // Ends the open pose streams (before the server waits for RPCs).
  void Shutdown();

 private:
  // What one point is measured with.
  struct PointSetup {
    ProbeTipModel tip;
    std::string relative_to_body;
    PointMeasurementOptions options;
  };

  absl::Status DoCalibrateProbe(grpc::ServerContext& context,
                                const v1::CalibrateProbeRequest& request,
                                v1::SolvePivotResponse& response);
  absl::Status DoMeasurePointSet(
      grpc::ServerContext& context, const v1::MeasurePointSetRequest& request,
      grpc::ServerWriter<v1::MeasurePointSetEvent>& writer);
  // Request fields shared by MeasurePoint and MeasurePointSet: checks them,
  // the bodies against tracking and resolves the tip record.
  absl::StatusOr<PointSetup> Setup(const std::string& probe_body,
                                   const std::string& probe_calibration_id,
                                   const v1::DwellCriteria& dwell,
                                   const std::string& relative_to_body);
  // One point on its own pose stream. `previous` (judged frame) and
  // `judged` (out: this point in the judged frame) chain the points of a
  // set.
  absl::StatusOr<v1::MeasurePointResponse> Measure(
      grpc::ServerContext& context, const PointSetup& setup,
      const std::string& name, const std::optional<Eigen::Vector3d>& previous,
      Eigen::Vector3d* judged);
  // Counts a failure under `reason` (refined by the status code) and
  // returns it.
  absl::Status Failed(absl::string_view reason, absl::Status status);
  void UpdateSetGauge();

  const MetrologyOptions options_;
  std::unique_ptr<PointSetStore> store_;
  std::unique_ptr<TrackingClient> tracking_;
  std::unique_ptr<CalibrationClient> calibration_;
  const PivotCoverageOptions coverage_;
  service_kit::Counter points_measured_;
  service_kit::Histogram dwell_seconds_;
  service_kit::CounterFamily failures_;
  service_kit::Gauge point_sets_;
};

// Opens the store at options.database_path (a start-up failure names the
// path and why), builds the service and registers it with `host`.
absl::StatusOr<std::unique_ptr<service_kit::ServiceInstance>> Create(
    const MetrologyOptions& options, service_kit::ServiceHost& host);

}  // namespace visforce::metrology

#endif  // VISFORCE_SERVICES_METROLOGY_METROLOGY_SERVICE_H_
