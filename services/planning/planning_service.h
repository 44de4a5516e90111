// visforce-planning: options, their checks, and the gRPC service.
#ifndef VISFORCE_SERVICES_PLANNING_PLANNING_SERVICE_H_
#define VISFORCE_SERVICES_PLANNING_PLANNING_SERVICE_H_

#include <Eigen/Geometry>
#include <functional>
#include <memory>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "libs/kinematics/kr210.h"
#include "libs/service_kit/service_host.h"
#include "libs/service_kit/service_main.h"
#include "services/planning/hand_eye_source.h"
#include "services/common/tool_source.h"
#include "services/planning/planning_options.pb.h"
#include "visforce/v1/planning.grpc.pb.h"

namespace visforce::planning {

// The tool's owner is motion (services/common/tool_source.h).
using services::MotionToolSource;
using services::ToolSource;

// Built-in defaults: loopback addresses and the default ports of README.md,
// 5 s calibration deadline, tool = flange, 12 ms samples, accelerations
// 2.5 x max speed per second.
PlanningOptions DefaultOptions();

// What start-up parses out of PlanningOptions and the service keeps.
struct ParsedOptions {
  Eigen::Isometry3d X_flange_tool = Eigen::Isometry3d::Identity();  // unset
  bool has_X_flange_tool = false;
};

// Checked once at start-up (the message names the offending field); returns
// what it parsed, for Create, so nothing is parsed twice.
absl::StatusOr<ParsedOptions> ValidateOptions(const PlanningOptions& options);

// The PlanningService handlers: convert the request (field-named
// INVALID_ARGUMENT on bad input), call libs/registration, libs/kinematics
// and libs/trajectory, convert the result back.
//  RegisterPointSets: method UNSPECIFIED = SVD; WEIGHTED uses the points'
//    covariances; ROBUST flags a hole whose error exceeds
//    outlier_threshold_m (default 2 mm; metres, so covariances are not used
//    there). errors[i].error = moved workpiece hole minus mount hole, world;
//    rms_3d_m, max_distance_m and max_abs_per_axis_m over the inliers.
//  ComputeTargetPose: hand-eye from the request's X_world_base and
//    X_tool_eebody, or (hand_eye_calibration_id set, or neither given) from
//    the HandEyeSource; joints nearest current_joints (HOME when absent).
//  PlanApproach: current_joints required; see libs/trajectory/approach.h.
class PlanningServiceImpl final
    : public visforce::v1::PlanningService::Service {
 public:
  // `options` have passed ValidateOptions, which returned `parsed`.
  // InvalidArgument without a HandEyeSource. `tool` null = a
  // MotionToolSource on options.motion_address when set (parsed's
  // X_flange_tool, if given, as its cross-check), else parsed's
  // X_flange_tool fixed.
  static absl::StatusOr<std::unique_ptr<PlanningServiceImpl>> Create(
      const PlanningOptions& options, const ParsedOptions& parsed,
      std::shared_ptr<HandEyeSource> hand_eye,
      std::shared_ptr<ToolSource> tool = nullptr);

  grpc::Status RegisterPointSets(
      grpc::ServerContext* context,
      const visforce::v1::RegisterPointSetsRequest* request,
      visforce::v1::RegisterPointSetsResponse* response) override;
  grpc::Status ComputeTargetPose(
      grpc::ServerContext* context,
      const visforce::v1::ComputeTargetPoseRequest* request,
      visforce::v1::TargetPose* response) override;
  grpc::Status PlanApproach(grpc::ServerContext* context,
                            const visforce::v1::PlanApproachRequest* request,
                            visforce::v1::ApproachPlan* response) override;

 private:
  PlanningServiceImpl(const PlanningOptions& options,
                      std::shared_ptr<HandEyeSource> hand_eye,
                      kinematics::Kr210Kinematics kinematics,
                      std::shared_ptr<ToolSource> tool);

  absl::StatusOr<visforce::v1::RegisterPointSetsResponse> DoRegister(
      const visforce::v1::RegisterPointSetsRequest& request,
      std::function<absl::Status()> check_interrupt) const;
  absl::StatusOr<visforce::v1::TargetPose> DoComputeTargetPose(
      const visforce::v1::ComputeTargetPoseRequest& request) const;
  absl::StatusOr<visforce::v1::ApproachPlan> DoPlanApproach(
      const visforce::v1::PlanApproachRequest& request) const;

  const PlanningOptions options_;
  const std::shared_ptr<HandEyeSource> hand_eye_;
  const kinematics::Kr210Kinematics kinematics_;
  const std::shared_ptr<ToolSource> tool_;
};

// Builds the service with a CalibrationServiceHandEyeSource on
// options.calibration_address and registers it with `host`; `parsed` is what
// ValidateOptions returned for `options`.
absl::StatusOr<std::unique_ptr<service_kit::ServiceInstance>> Create(
    const PlanningOptions& options, const ParsedOptions& parsed,
    service_kit::ServiceHost& host);

}  // namespace visforce::planning

#endif  // VISFORCE_SERVICES_PLANNING_PLANNING_SERVICE_H_
