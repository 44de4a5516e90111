#include "services/coordinator/cell_services.h"

#include <chrono>
#include <utility>

#include "absl/strings/str_cat.h"
#include "libs/service_kit/grpc_client_env.h"
#include "libs/service_kit/status.h"

namespace visforce::coordinator {

absl::Status RemoteError(const grpc::Status& s, absl::string_view service,
                         absl::string_view address, absl::string_view what) {
  const std::string where =
      absl::StrCat(service, " at ", address, " (", service, "_address)");
  switch (s.error_code()) {
    case grpc::StatusCode::UNAVAILABLE:
      return absl::UnavailableError(
          absl::StrCat(where, " is unreachable (", what,
                       "): ", s.error_message()));
    case grpc::StatusCode::DEADLINE_EXCEEDED:
      return absl::UnavailableError(
          absl::StrCat(where, " did not answer ", what, " in time"));
    case grpc::StatusCode::ABORTED:
      // Ran and ended short (a move that stopped, an insertion that did
      // not seat): not a refusal.
      return absl::AbortedError(
          absl::StrCat(what, " at ", where, " failed: ", s.error_message()));
    case grpc::StatusCode::CANCELLED:
      return absl::CancelledError(absl::StrCat(what, " at ", where,
                                               " was cancelled"));
    default:
      return absl::Status(service_kit::FromGrpcStatus(s).code(),
                          absl::StrCat(what, " refused by ", where, ": ",
                                       s.error_message()));
  }
}

class RemoteCellServices::Call {
 public:
  Call(RemoteCellServices& owner, absl::Duration timeout) : owner_(owner) {
    context.set_deadline(std::chrono::system_clock::now() +
                         absl::ToChronoMilliseconds(timeout));
    absl::MutexLock lock(&owner_.mu_);
    owner_.open_.insert(&context);
    if (owner_.refusing_) context.TryCancel();
  }
  ~Call() {
    absl::MutexLock lock(&owner_.mu_);
    owner_.open_.erase(&context);
  }
  grpc::ClientContext context;

 private:
  RemoteCellServices& owner_;
};

RemoteCellServices::RemoteCellServices(const CellAddresses& addresses,
                                       absl::Duration call_timeout,
                                       absl::Duration long_call_timeout)
    : addresses_(addresses),
      call_timeout_(call_timeout),
      long_call_timeout_(long_call_timeout),
      tracking_(v1::TrackingService::NewStub(
          service_kit::CreateClientChannel(addresses.tracking))),
      sensor_(v1::SensorService::NewStub(
          service_kit::CreateClientChannel(addresses.sensor))),
      calibration_(v1::CalibrationService::NewStub(
          service_kit::CreateClientChannel(addresses.calibration))),
      metrology_(v1::MetrologyService::NewStub(
          service_kit::CreateClientChannel(addresses.metrology))),
      planning_(v1::PlanningService::NewStub(
          service_kit::CreateClientChannel(addresses.planning))),
      motion_(v1::MotionService::NewStub(
          service_kit::CreateClientChannel(addresses.motion))) {}

template <typename Response, typename Stub, typename Request>
absl::StatusOr<Response> RemoteCellServices::Unary(
    Stub& stub,
    grpc::Status (Stub::*method)(grpc::ClientContext*, const Request&,
                                 Response*),
    const Request& request, const char* service, const std::string& address,
    const char* what, absl::Duration timeout) {
  Call call(*this, timeout);
  Response response;
  grpc::Status s = (stub.*method)(&call.context, request, &response);
  if (!s.ok()) return RemoteError(s, service, address, what);
  return response;
}

template <typename Event, typename Stub, typename Request>
absl::StatusOr<Event> RemoteCellServices::Stream(
    Stub& stub,
    std::unique_ptr<grpc::ClientReader<Event>> (Stub::*method)(
        grpc::ClientContext*, const Request&),
    const Request& request, const char* service, const std::string& address,
    const char* what, const std::function<void(const Event&)>& on_event) {
  Call call(*this, long_call_timeout_);
  std::unique_ptr<grpc::ClientReader<Event>> reader =
      (stub.*method)(&call.context, request);
  Event event, last;
  bool any = false;
  while (reader->Read(&event)) {
    on_event(event);
    last = event;
    any = true;
  }
  grpc::Status s = reader->Finish();
  if (!s.ok()) return RemoteError(s, service, address, what);
  if (!any) {
    return absl::UnavailableError(absl::StrCat(
        service, " at ", address, " ended ", what, " without an event"));
  }
  return last;
}

absl::StatusOr<v1::TrackingStatus> RemoteCellServices::TrackingStatus() {
  return Unary(*tracking_, &v1::TrackingService::Stub::GetStatus,
               v1::GetTrackingStatusRequest(), "tracking", addresses_.tracking,
               "GetStatus", call_timeout_);
}

absl::StatusOr<v1::ListRigidBodiesResponse>
RemoteCellServices::ListRigidBodies() {
  return Unary(*tracking_, &v1::TrackingService::Stub::ListRigidBodies,
               v1::ListRigidBodiesRequest(), "tracking", addresses_.tracking,
               "ListRigidBodies", call_timeout_);
}

absl::StatusOr<v1::GetPoseResponse> RemoteCellServices::GetPose(
    const v1::GetPoseRequest& request) {
  return Unary(*tracking_, &v1::TrackingService::Stub::GetPose, request,
               "tracking", addresses_.tracking, "GetPose", long_call_timeout_);
}

absl::StatusOr<v1::GetWrenchResponse> RemoteCellServices::GetWrench(
    const v1::GetWrenchRequest& request) {
  return Unary(*sensor_, &v1::SensorService::Stub::GetWrench, request,
               "sensor", addresses_.sensor, "GetWrench", call_timeout_);
}

absl::StatusOr<v1::IdentifyPayloadResponse> RemoteCellServices::IdentifyPayload(
    const v1::IdentifyPayloadRequest& request) {
  return Unary(*sensor_, &v1::SensorService::Stub::IdentifyPayload, request,
               "sensor", addresses_.sensor, "IdentifyPayload", call_timeout_);
}

absl::StatusOr<v1::PayloadModel> RemoteCellServices::GetPayload() {
  return Unary(*sensor_, &v1::SensorService::Stub::GetPayload,
               v1::GetPayloadRequest(), "sensor", addresses_.sensor,
               "GetPayload", call_timeout_);
}

absl::StatusOr<v1::GenerateHandEyePosesResponse>
RemoteCellServices::GenerateHandEyePoses(
    const v1::GenerateHandEyePosesRequest& request) {
  return Unary(*calibration_, &v1::CalibrationService::Stub::GenerateHandEyePoses,
               request, "calibration", addresses_.calibration,
               "GenerateHandEyePoses", call_timeout_);
}

absl::StatusOr<v1::SolveHandEyeResponse> RemoteCellServices::SolveHandEye(
    const v1::SolveHandEyeRequest& request) {
  return Unary(*calibration_, &v1::CalibrationService::Stub::SolveHandEye,
               request, "calibration", addresses_.calibration, "SolveHandEye",
               long_call_timeout_);
}

absl::StatusOr<v1::VerifyHandEyeResponse> RemoteCellServices::VerifyHandEye(
    const v1::VerifyHandEyeRequest& request) {
  return Unary(*calibration_, &v1::CalibrationService::Stub::VerifyHandEye,
               request, "calibration", addresses_.calibration, "VerifyHandEye",
               call_timeout_);
}

absl::StatusOr<v1::GetCalibrationResponse> RemoteCellServices::GetCalibration(
    const v1::GetCalibrationRequest& request) {
  return Unary(*calibration_, &v1::CalibrationService::Stub::GetCalibration,
               request, "calibration", addresses_.calibration, "GetCalibration",
               call_timeout_);
}

absl::StatusOr<v1::SolvePivotResponse> RemoteCellServices::CalibrateProbe(
    const v1::CalibrateProbeRequest& request) {
  return Unary(*metrology_, &v1::MetrologyService::Stub::CalibrateProbe,
               request, "metrology", addresses_.metrology, "CalibrateProbe",
               long_call_timeout_);
}

absl::StatusOr<v1::PointSet> RemoteCellServices::MeasurePointSet(
    const v1::MeasurePointSetRequest& request,
    const std::function<void(const v1::MeasurePointSetEvent&)>& on_event) {
  absl::StatusOr<v1::MeasurePointSetEvent> last =
      Stream(*metrology_, &v1::MetrologyService::Stub::MeasurePointSet,
             request, "metrology", addresses_.metrology, "MeasurePointSet",
             on_event);
  if (!last.ok()) return last.status();
  if (!last->has_completed()) {
    return absl::UnavailableError(absl::StrCat(
        "metrology at ", addresses_.metrology,
        " ended MeasurePointSet without the completed set"));
  }
  return last->completed();
}

absl::StatusOr<v1::RegisterPointSetsResponse>
RemoteCellServices::RegisterPointSets(
    const v1::RegisterPointSetsRequest& request) {
  return Unary(*planning_, &v1::PlanningService::Stub::RegisterPointSets,
               request, "planning", addresses_.planning, "RegisterPointSets",
               call_timeout_);
}

absl::StatusOr<v1::TargetPose> RemoteCellServices::ComputeTargetPose(
    const v1::ComputeTargetPoseRequest& request) {
  return Unary(*planning_, &v1::PlanningService::Stub::ComputeTargetPose,
               request, "planning", addresses_.planning, "ComputeTargetPose",
               call_timeout_);
}

absl::StatusOr<v1::ApproachPlan> RemoteCellServices::PlanApproach(
    const v1::PlanApproachRequest& request) {
  return Unary(*planning_, &v1::PlanningService::Stub::PlanApproach, request,
               "planning", addresses_.planning, "PlanApproach", call_timeout_);
}

absl::StatusOr<v1::RobotState> RemoteCellServices::GetState() {
  return Unary(*motion_, &v1::MotionService::Stub::GetState,
               v1::GetStateRequest(), "motion", addresses_.motion, "GetState",
               call_timeout_);
}

absl::StatusOr<v1::MoveResult> RemoteCellServices::MoveJoints(
    const v1::MoveJointsRequest& request) {
  return Unary(*motion_, &v1::MotionService::Stub::MoveJoints, request,
               "motion", addresses_.motion, "MoveJoints", long_call_timeout_);
}

absl::StatusOr<v1::MoveResult> RemoteCellServices::ExecuteTrajectory(
    const v1::ExecuteTrajectoryRequest& request) {
  return Unary(*motion_, &v1::MotionService::Stub::ExecuteTrajectory, request,
               "motion", addresses_.motion, "ExecuteTrajectory",
               long_call_timeout_);
}

absl::StatusOr<v1::ApproachEvent> RemoteCellServices::Approach(
    const v1::ApproachRequest& request,
    const std::function<void(const v1::ApproachEvent&)>& on_event) {
  return Stream(*motion_, &v1::MotionService::Stub::Approach, request,
                "motion", addresses_.motion, "Approach", on_event);
}

absl::StatusOr<v1::InsertEvent> RemoteCellServices::Insert(
    const v1::InsertRequest& request,
    const std::function<void(const v1::InsertEvent&)>& on_event) {
  return Stream(*motion_, &v1::MotionService::Stub::Insert, request, "motion",
                addresses_.motion, "Insert", on_event);
}

absl::StatusOr<v1::StopResponse> RemoteCellServices::Stop(
    const std::string& reason) {
  // Not registered: CancelCalls must never cancel a Stop.
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() +
                       absl::ToChronoMilliseconds(call_timeout_));
  v1::StopRequest request;
  request.set_reason(reason);
  v1::StopResponse response;
  grpc::Status s = motion_->Stop(&context, request, &response);
  if (!s.ok()) return RemoteError(s, "motion", addresses_.motion, "Stop");
  return response;
}

void RemoteCellServices::CancelCalls() {
  absl::MutexLock lock(&mu_);
  refusing_ = true;
  for (grpc::ClientContext* c : open_) c->TryCancel();
}

void RemoteCellServices::ResumeCalls() {
  absl::MutexLock lock(&mu_);
  refusing_ = false;
}

}  // namespace visforce::coordinator
