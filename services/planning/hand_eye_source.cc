#include "services/planning/hand_eye_source.h"

#include <grpcpp/client_context.h>
#include <grpcpp/create_channel.h>
#include <grpcpp/security/credentials.h>

#include <chrono>
#include <utility>

#include "absl/strings/str_cat.h"
#include "libs/geometry/proto_conversions.h"
#include "libs/service_kit/grpc_client_env.h"
#include "libs/service_kit/status.h"

namespace visforce::planning {
namespace {

constexpr char kUsePoses[] =
    "; or pass X_world_base and X_tool_eebody in the request";

}  // namespace

CalibrationServiceHandEyeSource::CalibrationServiceHandEyeSource(
    const std::string& address, absl::Duration timeout)
    : CalibrationServiceHandEyeSource(service_kit::CreateClientChannel(address),
                                      address, timeout) {}

CalibrationServiceHandEyeSource::CalibrationServiceHandEyeSource(
    std::shared_ptr<grpc::Channel> channel, std::string address,
    absl::Duration timeout)
    : address_(std::move(address)),
      timeout_(timeout),
      stub_(visforce::v1::CalibrationService::NewStub(std::move(channel))) {}

absl::StatusOr<HandEye> CalibrationServiceHandEyeSource::Get(
    const std::string& calibration_id) {
  const bool active = calibration_id.empty();
  const std::string where =
      absl::StrCat("the calibration service at ", address_);
  const std::string no_active =
      absl::StrCat("no active hand-eye calibration in ", where,
                   ": solve one with store and activate", kUsePoses);

  visforce::v1::GetCalibrationRequest request;
  if (active) {
    request.set_kind(visforce::v1::CALIBRATION_KIND_HAND_EYE);
  } else {
    request.set_id(calibration_id);
  }
  visforce::v1::GetCalibrationResponse response;
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() +
                       absl::ToChronoMilliseconds(timeout_));
  const grpc::Status s = stub_->GetCalibration(&context, request, &response);
  if (!s.ok()) {
    const std::string asked =
        active ? std::string("the active hand-eye calibration")
               : absl::StrCat("calibration record \"", calibration_id, "\"");
    switch (s.error_code()) {
      case grpc::StatusCode::UNAVAILABLE:
        return absl::UnavailableError(absl::StrCat(
            where,
            " is unreachable (calibration_address): ", s.error_message()));
      case grpc::StatusCode::DEADLINE_EXCEEDED:
        return absl::UnavailableError(absl::StrCat(
            where, " did not answer within ", absl::FormatDuration(timeout_),
            " (calibration_address, calibration_timeout_s)"));
      case grpc::StatusCode::NOT_FOUND:
        if (!active) {
          return absl::NotFoundError(
              absl::StrCat("hand_eye_calibration_id: ", where, " has no ",
                           asked, " (", s.error_message(), ")"));
        }
        return absl::FailedPreconditionError(
            absl::StrCat(no_active, " (", s.error_message(), ")"));
      case grpc::StatusCode::FAILED_PRECONDITION:
        if (active) {
          return absl::FailedPreconditionError(
              absl::StrCat(no_active, " (", s.error_message(), ")"));
        }
        return absl::FailedPreconditionError(absl::StrCat(
            where, " cannot give ", asked, ": ", s.error_message()));
      case grpc::StatusCode::UNIMPLEMENTED:
        return absl::FailedPreconditionError(
            absl::StrCat(where, " cannot serve ", asked, " (",
                         s.error_message(), ")", kUsePoses));
      default:
        return absl::Status(service_kit::FromGrpcStatus(s).code(),
                            absl::StrCat("GetCalibration of ", asked, " from ",
                                         where, ": ", s.error_message()));
    }
  }

  if (!response.has_record() || response.record().id().empty()) {
    if (active) return absl::FailedPreconditionError(no_active);
    return absl::FailedPreconditionError(absl::StrCat(
        where, " returned no record for \"", calibration_id, "\""));
  }
  const visforce::v1::CalibrationRecord& record = response.record();
  if (!record.has_hand_eye()) {
    const std::string message = absl::StrCat(
        "calibration record \"", record.id(), "\" from ", where, " is a ",
        visforce::v1::CalibrationKind_Name(record.kind()),
        " record, not a hand-eye calibration");
    if (active) return absl::FailedPreconditionError(message);
    return absl::InvalidArgumentError(
        absl::StrCat("hand_eye_calibration_id: ", message));
  }
  const std::string prefix =
      absl::StrCat("calibration record \"", record.id(), "\" hand_eye.");
  auto X_world_base = geometry::FromProto(record.hand_eye().x_world_base(),
                                          absl::StrCat(prefix, "X_world_base"),
                                          "world", "base");
  auto X_tool_eebody = geometry::FromProto(
      record.hand_eye().x_tool_eebody(), absl::StrCat(prefix, "X_tool_eebody"),
      "tool", "ee_body");
  for (const absl::Status& bad :
       {X_world_base.status(), X_tool_eebody.status()}) {
    if (!bad.ok()) {
      // A stored record that does not convert is not the caller's fault.
      return absl::FailedPreconditionError(
          absl::StrCat(bad.message(), " (from ", where, ")"));
    }
  }
  return HandEye{record.id(), *X_world_base, *X_tool_eebody};
}

}  // namespace visforce::planning
