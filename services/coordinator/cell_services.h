// What visforce-coordinator asks of the other services, as one C++
// interface (DESIGN.md §5): RemoteCellServices implements it over gRPC;
// the unit tests implement it in-process. Errors come back as absl::Status
// whose message names the service and its address option, e.g.
// `motion at 127.0.0.1:50056 (motion_address) is unreachable: ...`; a
// refusal keeps its code and says who refused.
#ifndef VISFORCE_SERVICES_COORDINATOR_CELL_SERVICES_H_
#define VISFORCE_SERVICES_COORDINATOR_CELL_SERVICES_H_

#include <grpcpp/channel.h>
#include <grpcpp/client_context.h>

#include <functional>
#include <memory>
#include <set>
#include <string>

#include "absl/base/thread_annotations.h"
#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/time.h"
#include "visforce/v1/calibration.grpc.pb.h"
#include "visforce/v1/metrology.grpc.pb.h"
#include "visforce/v1/motion.grpc.pb.h"
#include "visforce/v1/planning.grpc.pb.h"
#include "visforce/v1/sensor.grpc.pb.h"
#include "visforce/v1/tracking.grpc.pb.h"

namespace visforce::coordinator {

class CellServices {
 public:
  virtual ~CellServices() = default;

  // tracking
  virtual absl::StatusOr<v1::TrackingStatus> TrackingStatus() = 0;
  virtual absl::StatusOr<v1::ListRigidBodiesResponse> ListRigidBodies() = 0;
  virtual absl::StatusOr<v1::GetPoseResponse> GetPose(
      const v1::GetPoseRequest& request) = 0;
  // sensor
  virtual absl::StatusOr<v1::GetWrenchResponse> GetWrench(
      const v1::GetWrenchRequest& request) = 0;
  virtual absl::StatusOr<v1::IdentifyPayloadResponse> IdentifyPayload(
      const v1::IdentifyPayloadRequest& request) = 0;
  // NOT_FOUND while sensor has no payload model.
  virtual absl::StatusOr<v1::PayloadModel> GetPayload() = 0;
  // calibration
  virtual absl::StatusOr<v1::GenerateHandEyePosesResponse> GenerateHandEyePoses(
      const v1::GenerateHandEyePosesRequest& request) = 0;
  virtual absl::StatusOr<v1::SolveHandEyeResponse> SolveHandEye(
      const v1::SolveHandEyeRequest& request) = 0;
  virtual absl::StatusOr<v1::VerifyHandEyeResponse> VerifyHandEye(
      const v1::VerifyHandEyeRequest& request) = 0;
  virtual absl::StatusOr<v1::GetCalibrationResponse> GetCalibration(
      const v1::GetCalibrationRequest& request) = 0;
  // metrology; `on_event` sees each streamed event (prompts, points).
  virtual absl::StatusOr<v1::SolvePivotResponse> CalibrateProbe(
      const v1::CalibrateProbeRequest& request) = 0;
  virtual absl::StatusOr<v1::PointSet> MeasurePointSet(
      const v1::MeasurePointSetRequest& request,
      const std::function<void(const v1::MeasurePointSetEvent&)>& on_event) = 0;
  // planning
  virtual absl::StatusOr<v1::RegisterPointSetsResponse> RegisterPointSets(
      const v1::RegisterPointSetsRequest& request) = 0;
  virtual absl::StatusOr<v1::TargetPose> ComputeTargetPose(
      const v1::ComputeTargetPoseRequest& request) = 0;
  virtual absl::StatusOr<v1::ApproachPlan> PlanApproach(
      const v1::PlanApproachRequest& request) = 0;
  // motion; the streams return their last event.
  virtual absl::StatusOr<v1::RobotState> GetState() = 0;
  virtual absl::StatusOr<v1::MoveResult> MoveJoints(
      const v1::MoveJointsRequest& request) = 0;
  virtual absl::StatusOr<v1::MoveResult> ExecuteTrajectory(
      const v1::ExecuteTrajectoryRequest& request) = 0;
  virtual absl::StatusOr<v1::ApproachEvent> Approach(
      const v1::ApproachRequest& request,
      const std::function<void(const v1::ApproachEvent&)>& on_event) = 0;
  virtual absl::StatusOr<v1::InsertEvent> Insert(
      const v1::InsertRequest& request,
      const std::function<void(const v1::InsertEvent&)>& on_event) = 0;
  virtual absl::StatusOr<v1::StopResponse> Stop(const std::string& reason) = 0;

  // Cancels every call in flight and refuses new ones (CANCELLED) until
  // ResumeCalls: after AbortJob nothing reaches the robot but Stop, which
  // is never refused.
  virtual void CancelCalls() = 0;
  virtual void ResumeCalls() = 0;
};

struct CellAddresses {
  std::string tracking, sensor, calibration, metrology, planning, motion;
};

class RemoteCellServices final : public CellServices {
 public:
  // `call_timeout` bounds the short calls; moves, measurements and the
  // streams get `long_call_timeout`.
  RemoteCellServices(const CellAddresses& addresses, absl::Duration call_timeout,
                     absl::Duration long_call_timeout);

  absl::StatusOr<v1::TrackingStatus> TrackingStatus() override;
  absl::StatusOr<v1::ListRigidBodiesResponse> ListRigidBodies() override;
  absl::StatusOr<v1::GetPoseResponse> GetPose(
      const v1::GetPoseRequest& request) override;
  absl::StatusOr<v1::GetWrenchResponse> GetWrench(
      const v1::GetWrenchRequest& request) override;
  absl::StatusOr<v1::IdentifyPayloadResponse> IdentifyPayload(
      const v1::IdentifyPayloadRequest& request) override;
  absl::StatusOr<v1::PayloadModel> GetPayload() override;
  absl::StatusOr<v1::GenerateHandEyePosesResponse> GenerateHandEyePoses(
      const v1::GenerateHandEyePosesRequest& request) override;
  absl::StatusOr<v1::SolveHandEyeResponse> SolveHandEye(
      const v1::SolveHandEyeRequest& request) override;
  absl::StatusOr<v1::VerifyHandEyeResponse> VerifyHandEye(
      const v1::VerifyHandEyeRequest& request) override;
  absl::StatusOr<v1::GetCalibrationResponse> GetCalibration(
      const v1::GetCalibrationRequest& request) override;
  absl::StatusOr<v1::SolvePivotResponse> CalibrateProbe(
      const v1::CalibrateProbeRequest& request) override;
  absl::StatusOr<v1::PointSet> MeasurePointSet(
      const v1::MeasurePointSetRequest& request,
      const std::function<void(const v1::MeasurePointSetEvent&)>& on_event)
      override;
  absl::StatusOr<v1::RegisterPointSetsResponse> RegisterPointSets(
      const v1::RegisterPointSetsRequest& request) override;
  absl::StatusOr<v1::TargetPose> ComputeTargetPose(
      const v1::ComputeTargetPoseRequest& request) override;
  absl::StatusOr<v1::ApproachPlan> PlanApproach(
      const v1::PlanApproachRequest& request) override;
  absl::StatusOr<v1::RobotState> GetState() override;
  absl::StatusOr<v1::MoveResult> MoveJoints(
      const v1::MoveJointsRequest& request) override;
  absl::StatusOr<v1::MoveResult> ExecuteTrajectory(
      const v1::ExecuteTrajectoryRequest& request) override;
  absl::StatusOr<v1::ApproachEvent> Approach(
      const v1::ApproachRequest& request,
      const std::function<void(const v1::ApproachEvent&)>& on_event) override;
  absl::StatusOr<v1::InsertEvent> Insert(
      const v1::InsertRequest& request,
      const std::function<void(const v1::InsertEvent&)>& on_event) override;
  absl::StatusOr<v1::StopResponse> Stop(const std::string& reason) override;
  void CancelCalls() override;
  void ResumeCalls() override;

 private:
  // A registered context for one call: CancelCalls reaches it.
  class Call;
  template <typename Response, typename Stub, typename Request>
  absl::StatusOr<Response> Unary(
      Stub& stub,
      grpc::Status (Stub::*method)(grpc::ClientContext*, const Request&,
                                   Response*),
      const Request& request, const char* service, const std::string& address,
      const char* what, absl::Duration timeout);
  template <typename Event, typename Stub, typename Request>
  absl::StatusOr<Event> Stream(
      Stub& stub,
      std::unique_ptr<grpc::ClientReader<Event>> (Stub::*method)(
          grpc::ClientContext*, const Request&),
      const Request& request, const char* service, const std::string& address,
      const char* what, const std::function<void(const Event&)>& on_event);

  const CellAddresses addresses_;
  const absl::Duration call_timeout_;
  const absl::Duration long_call_timeout_;
  std::unique_ptr<v1::TrackingService::Stub> tracking_;
  std::unique_ptr<v1::SensorService::Stub> sensor_;
  std::unique_ptr<v1::CalibrationService::Stub> calibration_;
  std::unique_ptr<v1::MetrologyService::Stub> metrology_;
  std::unique_ptr<v1::PlanningService::Stub> planning_;
  std::unique_ptr<v1::MotionService::Stub> motion_;
  absl::Mutex mu_;
  std::set<grpc::ClientContext*> open_ ABSL_GUARDED_BY(mu_);
  bool refusing_ ABSL_GUARDED_BY(mu_) = false;
};

// A failed call to another service as a status naming it: unreachable or
// slow is UNAVAILABLE (naming the address option), anything else keeps its
// code.
absl::Status RemoteError(const grpc::Status& status, absl::string_view service,
                         absl::string_view address, absl::string_view what);

}  // namespace visforce::coordinator

#endif  // VISFORCE_SERVICES_COORDINATOR_CELL_SERVICES_H_
