#include "services/planning/planning_service.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <cmath>
#include <optional>
#include <string>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/string_view.h"
#include "libs/geometry/proto_conversions.h"
#include "libs/geometry/rotation.h"
#include "libs/geometry/transform.h"
#include "libs/registration/registration.h"
#include "libs/registration/target_pose.h"
#include "libs/service_kit/config.h"
#include "libs/service_kit/request_limits.h"
#include "libs/service_kit/status.h"
#include "libs/trajectory/approach.h"
#include "libs/trajectory/joint_trajectory.h"

namespace visforce::planning {
namespace {

namespace v1 = ::visforce::v1;
using registration::RegistrationMethod;

// Request defaults (proto3 0 = unset), as planning.proto documents them.
constexpr double kDefaultOutlierThresholdM = 2e-3;
constexpr double kDefaultStandoffM = 0.05;
constexpr double kDefaultSpeedFraction = 0.2;
// A hole's name, as echoed back in its HoleMatchError.
constexpr size_t kMaxPointNameBytes = 64;

absl::StatusOr<RegistrationMethod> MethodFromProto(v1::RegistrationMethod m) {
  switch (m) {
    case v1::REGISTRATION_METHOD_UNSPECIFIED:
    case v1::REGISTRATION_METHOD_SVD:
      return RegistrationMethod::kSvd;
    case v1::REGISTRATION_METHOD_PAPER_AXIS_ANGLE:
      return RegistrationMethod::kPaperAxisAngle;
    case v1::REGISTRATION_METHOD_WEIGHTED:
      return RegistrationMethod::kWeighted;
    case v1::REGISTRATION_METHOD_ROBUST:
      return RegistrationMethod::kRobust;
    default:
      return absl::InvalidArgumentError(absl::StrCat(
          "method: ", static_cast<int>(m), " is not a RegistrationMethod"));
  }
}

v1::RegistrationMethod MethodToProto(RegistrationMethod m) {
  switch (m) {
    case RegistrationMethod::kPaperAxisAngle:
      return v1::REGISTRATION_METHOD_PAPER_AXIS_ANGLE;
    case RegistrationMethod::kSvd:
      return v1::REGISTRATION_METHOD_SVD;
    case RegistrationMethod::kWeighted:
      return v1::REGISTRATION_METHOD_WEIGHTED;
    case RegistrationMethod::kRobust:
      return v1::REGISTRATION_METHOD_ROBUST;
  }
  return v1::REGISTRATION_METHOD_UNSPECIFIED;
}

struct PointSet {
  registration::PointList points;
  registration::CovarianceList covariances;  // empty or one per point
};

// Positions (and, with `covariances`, all-or-none covariances) of one set;
// every point in world.
absl::StatusOr<PointSet> PointsFromProto(
    const google::protobuf::RepeatedPtrField<v1::MeasuredPoint>& points,
    absl::string_view field, bool covariances) {
  PointSet out;
  bool first_has_covariance = false;
  for (int i = 0; i < points.size(); ++i) {
    const v1::MeasuredPoint& p = points[i];
    const std::string name = absl::StrCat(field, "[", i, "]");
    // Names are echoed back per hole (HoleMatchError): bounded.
    if (absl::Status s = service_kit::CheckLength(absl::StrCat(name, ".name"),
                                                  p.name(), kMaxPointNameBytes);
        !s.ok()) {
      return s;
    }
    if (!p.frame().empty() && p.frame() != "world") {
      return absl::InvalidArgumentError(absl::StrCat(
          name, ".frame is \"", service_kit::Echo(p.frame()),
          "\", expected \"world\" (both hole sets in the tracker world)"));
    }
    auto position = geometry::FromProto(p.position(), name + ".position");
    if (!position.ok()) return position.status();
    out.points.push_back(*position);
    if (!covariances) continue;
    const bool has = p.covariance().row_major_size() > 0;
    if (i == 0) first_has_covariance = has;
    if (has != first_has_covariance) {
      return absl::InvalidArgumentError(absl::StrCat(
          name, ".covariance is ", has ? "given" : "empty", " but ", field,
          "[0].covariance is ", has ? "empty" : "given",
          ": give a covariance for every point of the set or for none"));
    }
    if (!has) continue;
    auto cov = geometry::FromProto(p.covariance(), name + ".covariance");
    if (!cov.ok()) return cov.status();
    out.covariances.push_back(*cov);
  }
  return out;
}

// A RigidMotion (planning.proto) from its Quaternion and Vector3 parts.
absl::StatusOr<Eigen::Isometry3d> MotionFromProto(const v1::RigidMotion& m,
                                                  absl::string_view field) {
  if (!m.frame().empty() && m.frame() != "world") {
    return absl::InvalidArgumentError(absl::StrCat(field, ".frame is \"",
                                                   service_kit::Echo(m.frame()),
                                                   "\", expected \"world\""));
  }
  auto q = geometry::FromProto(m.rotation(), absl::StrCat(field, ".rotation"));
  if (!q.ok()) return q.status();
  auto t =
      geometry::FromProto(m.translation(), absl::StrCat(field, ".translation"));
  if (!t.ok()) return t.status();
  return geometry::MakeTransform(*q, *t);
}

absl::Status NotSet(absl::string_view field, absl::string_view what) {
  return absl::InvalidArgumentError(
      absl::StrCat(field, ": not set (", what, ")"));
}

template <typename Response>
grpc::Status Reply(absl::StatusOr<Response> result, Response* response) {
  if (!result.ok()) return service_kit::ToGrpcStatus(result.status());
  *response = std::move(*result);
  return grpc::Status::OK;
}

}  // namespace

PlanningOptions DefaultOptions() {
  PlanningOptions options;
  auto& server = *options.mutable_server();
  server.set_listen("127.0.0.1:50055");
  server.set_metrics_listen("127.0.0.1:9155");
  options.set_calibration_address("127.0.0.1:50053");
  options.set_calibration_timeout_s(5.0);
  options.set_trajectory_sample_period_s(0.012);
  options.set_joint_acceleration_per_speed(
      trajectory::kDefaultAccelerationPerSpeed);
  return options;
}

absl::StatusOr<ParsedOptions> ValidateOptions(const PlanningOptions& options) {
  if (absl::Status s = service_kit::CheckAddress(options.calibration_address(),
                                                 "calibration_address");
      !s.ok()) {
    return s;
  }
  const double timeout = options.calibration_timeout_s();
  if (!std::isfinite(timeout) || !(timeout > 0) || timeout > 600) {
    return absl::InvalidArgumentError(absl::StrCat(
        "calibration_timeout_s: ", timeout, " is outside (0, 600] s"));
  }
  const double period = options.trajectory_sample_period_s();
  if (!std::isfinite(period) || !(period >= 0.001) || period > 1) {
    return absl::InvalidArgumentError(absl::StrCat(
        "trajectory_sample_period_s: ", period, " is outside [0.001, 1] s"));
  }
  const double accel = options.joint_acceleration_per_speed();
  if (!std::isfinite(accel) || !(accel > 0) || accel > 100) {
    return absl::InvalidArgumentError(absl::StrCat(
        "joint_acceleration_per_speed: ", accel, " is outside (0, 100] 1/s"));
  }
  ParsedOptions parsed;
  if (options.has_x_flange_tool()) {
    auto X = geometry::FromProto(options.x_flange_tool(), "X_flange_tool",
                                 "flange", "tool");
    if (!X.ok()) return X.status();
    parsed.X_flange_tool = *X;
    parsed.has_X_flange_tool = true;
  }
  if (!options.motion_address().empty()) {
    if (auto s = service_kit::CheckAddress(options.motion_address(),
                                           "motion_address");
        !s.ok()) {
      return s;
    }
  }
  return parsed;
}

absl::StatusOr<std::unique_ptr<PlanningServiceImpl>>
PlanningServiceImpl::Create(const PlanningOptions& options,
                            const ParsedOptions& parsed,
                            std::shared_ptr<HandEyeSource> hand_eye,
                            std::shared_ptr<ToolSource> tool) {
  if (hand_eye == nullptr) {
    return absl::InvalidArgumentError("PlanningServiceImpl: no HandEyeSource");
  }
  auto kinematics = kinematics::Kr210Kinematics::Create();
  if (!kinematics.ok()) return kinematics.status();
  if (tool == nullptr) {
    tool = services::MakeToolSource(
        options.motion_address(),
        absl::Seconds(options.calibration_timeout_s()),
        parsed.has_X_flange_tool
            ? std::optional<Eigen::Isometry3d>(parsed.X_flange_tool)
            : std::nullopt,
        "planning");
  }
  return std::unique_ptr<PlanningServiceImpl>(new PlanningServiceImpl(
      options, std::move(hand_eye), *kinematics, std::move(tool)));
}

PlanningServiceImpl::PlanningServiceImpl(
    const PlanningOptions& options, std::shared_ptr<HandEyeSource> hand_eye,
    kinematics::Kr210Kinematics kinematics,
    std::shared_ptr<ToolSource> tool)
    : options_(options),
      hand_eye_(std::move(hand_eye)),
      kinematics_(std::move(kinematics)),
      tool_(std::move(tool)) {}

grpc::Status PlanningServiceImpl::RegisterPointSets(
    grpc::ServerContext* context, const v1::RegisterPointSetsRequest* request,
    v1::RegisterPointSetsResponse* response) {
  return Reply(DoRegister(*request, service_kit::InterruptOf(
                                        *context, "RegisterPointSets")),
               response);
}

grpc::Status PlanningServiceImpl::ComputeTargetPose(
    grpc::ServerContext*, const v1::ComputeTargetPoseRequest* request,
    v1::TargetPose* response) {
  return Reply(DoComputeTargetPose(*request), response);
}

grpc::Status PlanningServiceImpl::PlanApproach(
    grpc::ServerContext*, const v1::PlanApproachRequest* request,
    v1::ApproachPlan* response) {
  return Reply(DoPlanApproach(*request), response);
}

absl::StatusOr<v1::RegisterPointSetsResponse> PlanningServiceImpl::DoRegister(
    const v1::RegisterPointSetsRequest& request,
    std::function<absl::Status()> check_interrupt) const {
  auto method = MethodFromProto(request.method());
  if (!method.ok()) return method.status();
  const int n = request.workpiece_points_size();
  if (request.mount_points_size() != n) {
    return absl::InvalidArgumentError(
        absl::StrCat("mount_points: ", request.mount_points_size(),
                     " points but workpiece_points has ", n,
                     " (the sets correspond index by index)"));
  }
  if (n < 3) {
    return absl::InvalidArgumentError(
        absl::StrCat("workpiece_points: ", n,
                     " points, registration needs at least 3 corresponding "
                     "holes (and mount_points the same)"));
  }
  // Before converting them: the registration's own limit.
  if (absl::Status s = service_kit::CheckCount(
          "workpiece_points", n, registration::kMaxRegistrationPoints);
      !s.ok()) {
    return s;
  }
  double threshold = request.outlier_threshold_m();
  if (threshold == 0) threshold = kDefaultOutlierThresholdM;
  if (!std::isfinite(threshold) || !(threshold > 0)) {
    return absl::InvalidArgumentError(
        absl::StrCat("outlier_threshold_m: ", request.outlier_threshold_m(),
                     " m must be positive (0 = default 2 mm)"));
  }

  const bool weighted = *method == RegistrationMethod::kWeighted;
  auto wp =
      PointsFromProto(request.workpiece_points(), "workpiece_points", weighted);
  if (!wp.ok()) return wp.status();
  auto mount =
      PointsFromProto(request.mount_points(), "mount_points", weighted);
  if (!mount.ok()) return mount.status();

  registration::RegistrationOptions options;
  options.method = *method;
  options.check_interrupt = std::move(check_interrupt);
  if (weighted) {
    if (wp->covariances.empty() && mount->covariances.empty()) {
      return absl::InvalidArgumentError(
          "method REGISTRATION_METHOD_WEIGHTED needs point covariances: "
          "workpiece_points[].covariance and mount_points[].covariance are "
          "all empty");
    }
    options.workpiece_covariances = wp->covariances;
    options.mount_covariances = mount->covariances;
  }
  if (*method == RegistrationMethod::kRobust) {
    // A fixed threshold in metres, as planning.proto promises: the median
    // scaling of the library is switched off (its factor made negligible).
    options.min_outlier_threshold_m = threshold;
    options.outlier_threshold_factor = 1e-12;
  }
  auto result =
      registration::RegisterPointSets(wp->points, mount->points, options);
  if (!result.ok()) return result.status();
  for (const std::string& w : result->warnings) {
    spdlog::warn("RegisterPointSets ({}): {}",
                 registration::RegistrationMethodName(result->method), w);
  }
  for (const registration::OutlierReport& o : result->outliers) {
    spdlog::warn("RegisterPointSets: {}", o.reason);
  }

  v1::RegisterPointSetsResponse response;
  v1::RigidMotion& motion = *response.mutable_workpiece_to_mount();
  motion.set_frame("world");
  *motion.mutable_rotation() = geometry::ToProto(
      geometry::CanonicalQuaternion(Eigen::Quaterniond(result->R_wp_to_mount)));
  *motion.mutable_translation() = geometry::ToProto(result->t_wp_to_mount_m);
  *response.mutable_paper_rotation() = geometry::ToProto(result->R_paper);
  *response.mutable_paper_translation() = geometry::ToProto(result->T_paper_m);

  std::vector<bool> outlier(n, false);
  for (int i : result->outlier_indices) outlier[i] = true;
  double max_distance = 0;
  Eigen::Vector3d max_abs = Eigen::Vector3d::Zero();
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector3d& e = result->error_m[i];
    v1::HoleMatchError& out = *response.add_errors();
    const std::string& name = request.workpiece_points(i).name();
    out.set_name(name.empty() ? absl::StrCat("workpiece_points[", i, "]")
                              : name);
    *out.mutable_error() = geometry::ToProto(e);
    out.set_distance_m(e.norm());
    out.set_outlier(outlier[i]);
    if (outlier[i]) continue;
    max_distance = std::max(max_distance, e.norm());
    max_abs = max_abs.cwiseMax(e.cwiseAbs());
  }
  response.set_rms_3d_m(result->inlier_rms_3d_m);
  response.set_max_distance_m(max_distance);
  *response.mutable_max_abs_per_axis_m() = geometry::ToProto(max_abs);
  response.set_method(MethodToProto(result->method));
  return response;
}

absl::StatusOr<v1::TargetPose> PlanningServiceImpl::DoComputeTargetPose(
    const v1::ComputeTargetPoseRequest& request) const {
  if (!request.has_workpiece_to_mount()) {
    return NotSet("workpiece_to_mount", "the motion from RegisterPointSets");
  }
  auto motion =
      MotionFromProto(request.workpiece_to_mount(), "workpiece_to_mount");
  if (!motion.ok()) return motion.status();
  if (!request.has_x_world_eebody()) {
    return NotSet("X_world_eebody", "ee_body in world at the current pose");
  }
  auto X_world_eebody = geometry::FromProto(
      request.x_world_eebody(), "X_world_eebody", "world", "ee_body");
  if (!X_world_eebody.ok()) return X_world_eebody.status();

  // IK reference: the current joints, else HOME.
  geometry::Joints reference = kinematics::HomeJoints();
  if (request.current_joints().positions_size() > 0) {
    auto q = geometry::FromProto(request.current_joints(), "current_joints");
    if (!q.ok()) return q.status();
    reference = *q;
  }

  // Hand-eye: explicit, or from the calibration service.
  const bool has_base = request.has_x_world_base();
  const bool has_tool = request.has_x_tool_eebody();
  const std::string& id = request.hand_eye_calibration_id();
  if (!id.empty() && (has_base || has_tool)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "hand_eye_calibration_id: \"", service_kit::Echo(id),
        "\" given together with ", has_base ? "X_world_base" : "X_tool_eebody",
        "; give the calibration id or the two transforms, not both"));
  }
  if (has_base != has_tool) {
    return absl::InvalidArgumentError(absl::StrCat(
        has_base ? "X_tool_eebody" : "X_world_base",
        ": not set; give both X_world_base and X_tool_eebody, or neither to "
        "use the active hand-eye calibration"));
  }
  HandEye hand_eye;
  if (has_base) {
    auto base = geometry::FromProto(request.x_world_base(), "X_world_base",
                                    "world", "base");
    if (!base.ok()) return base.status();
    auto tool = geometry::FromProto(request.x_tool_eebody(), "X_tool_eebody",
                                    "tool", "ee_body");
    if (!tool.ok()) return tool.status();
    hand_eye.X_world_base = *base;
    hand_eye.X_tool_eebody = *tool;
  } else {
    auto fetched = hand_eye_->Get(id);
    if (!fetched.ok()) return fetched.status();
    hand_eye = std::move(*fetched);
  }

  auto target = registration::ComputeTargetPose(
      *X_world_eebody, *motion, hand_eye.X_world_base, hand_eye.X_tool_eebody);
  if (!target.ok()) return target.status();

  v1::TargetPose response;
  *response.mutable_x_world_eebody_target() =
      geometry::ToProto(target->X_world_eebody_target, "world", "ee_body");
  *response.mutable_x_base_tool_target() =
      geometry::ToProto(target->X_base_tool_target, "base", "tool");
  *response.mutable_kuka_target() =
      geometry::ToProto(target->kuka_base_tool_target);
  absl::StatusOr<Eigen::Isometry3d> X_flange_tool = tool_->X_flange_tool();
  if (!X_flange_tool.ok()) return X_flange_tool.status();
  kinematics::IkOptions ik;
  ik.X_flange_tool = *X_flange_tool;
  auto joints =
      kinematics_.InverseNearest(target->X_base_tool_target, reference, ik);
  if (joints.ok()) {
    response.set_reachable(true);
    *response.mutable_joints() = geometry::ToProto(*joints);
  } else if (joints.status().code() == absl::StatusCode::kOutOfRange) {
    response.set_reachable(false);
    response.set_unreachable_reason(std::string(joints.status().message()));
  } else {
    return joints.status();
  }
  return response;
}

absl::StatusOr<v1::ApproachPlan> PlanningServiceImpl::DoPlanApproach(
    const v1::PlanApproachRequest& request) const {
  if (!request.has_x_base_tool_target()) {
    return NotSet("X_base_tool_target",
                  "the tool in base at pin contact, e.g. "
                  "TargetPose.X_base_tool_target");
  }
  auto X_target = geometry::FromProto(request.x_base_tool_target(),
                                      "X_base_tool_target", "base", "tool");
  if (!X_target.ok()) return X_target.status();
  if (request.current_joints().positions_size() == 0) {
    return NotSet("current_joints",
                  "the robot's joints now; the trajectory starts from them");
  }
  auto current =
      geometry::FromProto(request.current_joints(), "current_joints");
  if (!current.ok()) return current.status();
  std::optional<Eigen::Isometry3d> X_current;
  if (request.has_x_base_tool_current()) {
    auto X = geometry::FromProto(request.x_base_tool_current(),
                                 "X_base_tool_current", "base", "tool");
    if (!X.ok()) return X.status();
    X_current = *X;
  }

  absl::StatusOr<Eigen::Isometry3d> X_flange_tool = tool_->X_flange_tool();
  if (!X_flange_tool.ok()) return X_flange_tool.status();
  trajectory::ApproachOptions options;
  options.X_flange_tool = *X_flange_tool;
  const v1::Vector3& axis = request.insertion_axis_tool();
  if (axis.x() != 0 || axis.y() != 0 || axis.z() != 0) {
    auto n = geometry::FromProto(axis, "insertion_axis_tool");
    if (!n.ok()) return n.status();
    options.insertion_axis_tool = *n;
  }
  options.standoff_m =
      request.standoff_m() == 0 ? kDefaultStandoffM : request.standoff_m();
  options.speed_fraction = request.speed_fraction() == 0
                               ? kDefaultSpeedFraction
                               : request.speed_fraction();
  options.acceleration_per_speed = options_.joint_acceleration_per_speed();
  options.sample_period_s = options_.trajectory_sample_period_s();

  auto plan = trajectory::PlanApproach(kinematics_, *current, X_current,
                                       *X_target, options);
  if (!plan.ok()) return plan.status();

  v1::ApproachPlan response;
  for (const trajectory::ApproachWaypoint& w : plan->waypoints) {
    v1::Waypoint& out = *response.add_waypoints();
    out.set_name(w.name);
    *out.mutable_x_base_tool() =
        geometry::ToProto(w.X_base_tool, "base", "tool");
    *out.mutable_kuka() = geometry::ToProto(w.kuka);
    *out.mutable_joints() = geometry::ToProto(w.joints);
  }
  for (const trajectory::JointState& s : plan->samples) {
    v1::JointTrajectoryPoint& p = *response.mutable_trajectory()->add_points();
    p.set_time_from_start_s(s.time_s);
    for (int i = 0; i < s.position_rad.size(); ++i) {
      p.add_positions(s.position_rad(i));
      p.add_velocities(s.velocity_rad_s(i));
    }
  }
  response.set_duration_s(plan->duration_s);
  return response;
}

absl::StatusOr<std::unique_ptr<service_kit::ServiceInstance>> Create(
    const PlanningOptions& options, const ParsedOptions& parsed,
    service_kit::ServiceHost& host) {
  auto source = std::make_shared<CalibrationServiceHandEyeSource>(
      options.calibration_address(),
      absl::Seconds(options.calibration_timeout_s()));
  auto service =
      PlanningServiceImpl::Create(options, parsed, std::move(source));
  if (!service.ok()) return service.status();
  auto instance = std::make_unique<
      service_kit::OwningInstance<std::unique_ptr<PlanningServiceImpl>>>(
      std::move(*service));
  host.AddService(instance->service.get(),
                  visforce::v1::PlanningService::service_full_name());
  return instance;
}

}  // namespace visforce::planning
