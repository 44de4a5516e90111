// Where a service gets the robot tool (X_flange_tool) its inverse
// kinematics solves with (planning's targets, calibration's hand-eye poses).
// The tool has one owner, visforce-motion (its X_flange_tool option, checked
// live against the controller's RIst); the others ask motion for it on every
// request that needs it, so a tool changed in motion cannot leave them
// answering joints for another one.
#ifndef VISFORCE_SERVICES_COMMON_TOOL_SOURCE_H_
#define VISFORCE_SERVICES_COMMON_TOOL_SOURCE_H_

#include <Eigen/Geometry>
#include <memory>
#include <optional>
#include <string>

#include "absl/status/statusor.h"
#include "absl/time/time.h"
#include "grpcpp/channel.h"
#include "visforce/v1/motion.grpc.pb.h"

namespace visforce::services {

class ToolSource {
 public:
  virtual ~ToolSource() = default;
  // X_flange_tool now. UNAVAILABLE when the owner cannot be reached;
  // FAILED_PRECONDITION when it disagrees with a configured fallback.
  virtual absl::StatusOr<Eigen::Isometry3d> X_flange_tool() = 0;
};

// A fixed tool (the service's own X_flange_tool option, when no
// motion_address is configured: tests and cells without motion).
class FixedToolSource final : public ToolSource {
 public:
  explicit FixedToolSource(const Eigen::Isometry3d& X_flange_tool)
      : X_flange_tool_(X_flange_tool) {}
  absl::StatusOr<Eigen::Isometry3d> X_flange_tool() override {
    return X_flange_tool_;
  }

 private:
  const Eigen::Isometry3d X_flange_tool_;
};

// Asks visforce-motion's GetState (RobotState.X_flange_tool) at `address`,
// each call with `timeout`. With `expected` (the asking service's own
// X_flange_tool option, kept only as an explicit cross-check) a difference
// of more than 1 µm / 1 µrad is FAILED_PRECONDITION naming both; `service`
// names the asker in that message ("planning", "calibration").
class MotionToolSource final : public ToolSource {
 public:
  MotionToolSource(const std::string& address, absl::Duration timeout,
                   std::optional<Eigen::Isometry3d> expected,
                   std::string service);
  MotionToolSource(std::shared_ptr<grpc::Channel> channel, std::string address,
                   absl::Duration timeout,
                   std::optional<Eigen::Isometry3d> expected,
                   std::string service);
  absl::StatusOr<Eigen::Isometry3d> X_flange_tool() override;

 private:
  const std::string service_;
  const std::string address_;
  const absl::Duration timeout_;
  const std::optional<Eigen::Isometry3d> expected_;
  std::unique_ptr<v1::MotionService::Stub> stub_;
};

// The tool source a service's options name: motion's when `motion_address`
// is set (`configured`, the service's own X_flange_tool option if set, then
// only a cross-check), else the configured tool (the bare flange if unset).
std::shared_ptr<ToolSource> MakeToolSource(
    const std::string& motion_address, absl::Duration timeout,
    const std::optional<Eigen::Isometry3d>& configured,
    const std::string& service);

}  // namespace visforce::services

#endif  // VISFORCE_SERVICES_COMMON_TOOL_SOURCE_H_
