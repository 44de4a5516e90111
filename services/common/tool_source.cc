#include "services/common/tool_source.h"

#include <chrono>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "libs/geometry/proto_conversions.h"
#include "libs/geometry/transform.h"
#include "libs/service_kit/grpc_client_env.h"

namespace visforce::services {

MotionToolSource::MotionToolSource(const std::string& address,
                                   absl::Duration timeout,
                                   std::optional<Eigen::Isometry3d> expected,
                                   std::string service)
    : MotionToolSource(service_kit::CreateClientChannel(address), address,
                       timeout, std::move(expected), std::move(service)) {}

MotionToolSource::MotionToolSource(std::shared_ptr<grpc::Channel> channel,
                                   std::string address, absl::Duration timeout,
                                   std::optional<Eigen::Isometry3d> expected,
                                   std::string service)
    : service_(std::move(service)),
      address_(std::move(address)),
      timeout_(timeout),
      expected_(std::move(expected)),
      stub_(v1::MotionService::NewStub(std::move(channel))) {}

absl::StatusOr<Eigen::Isometry3d> MotionToolSource::X_flange_tool() {
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() +
                       absl::ToChronoMilliseconds(timeout_));
  v1::RobotState state;
  const grpc::Status s = stub_->GetState(&context, {}, &state);
  if (!s.ok()) {
    return absl::UnavailableError(absl::StrCat(
        "motion at ", address_, " (motion_address), which owns the tool: ",
        "GetState failed: ", s.error_message()));
  }
  if (!state.has_x_flange_tool()) {
    return absl::UnavailableError(
        absl::StrCat("motion at ", address_,
                     " reports no X_flange_tool (an older "
                     "visforce-motion?)"));
  }
  absl::StatusOr<Eigen::Isometry3d> X = geometry::FromProto(
      state.x_flange_tool(), "motion's X_flange_tool", "flange", "tool");
  if (!X.ok()) return X.status();
  if (expected_.has_value()) {
    const geometry::PoseError e = geometry::PoseDifference(*expected_, *X);
    if (e.translation_m > 1e-6 || e.rotation_rad > 1e-6) {
      return absl::FailedPreconditionError(absl::StrFormat(
          "%s's X_flange_tool option (%.4f, %.4f, %.4f) m differs from "
          "motion's (%.4f, %.4f, %.4f) m by %.3f mm / %.4f deg: motion owns "
          "the tool; remove %s's X_flange_tool or make it equal",
          service_, expected_->translation().x(), expected_->translation().y(),
          expected_->translation().z(), X->translation().x(),
          X->translation().y(), X->translation().z(), e.translation_m * 1e3,
          e.rotation_rad * 180 / M_PI, service_));
    }
  }
  return *X;
}

std::shared_ptr<ToolSource> MakeToolSource(
    const std::string& motion_address, absl::Duration timeout,
    const std::optional<Eigen::Isometry3d>& configured,
    const std::string& service) {
  if (!motion_address.empty()) {
    return std::make_shared<MotionToolSource>(motion_address, timeout,
                                              configured, service);
  }
  return std::make_shared<FixedToolSource>(
      configured.value_or(Eigen::Isometry3d::Identity()));
}

}  // namespace visforce::services
