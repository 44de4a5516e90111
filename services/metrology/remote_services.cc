#include "services/metrology/remote_services.h"

#include <chrono>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "libs/geometry/proto_conversions.h"
#include "libs/service_kit/status.h"

namespace visforce::metrology {
namespace {

std::chrono::system_clock::time_point Deadline(absl::Duration timeout) {
  return std::chrono::system_clock::now() +
         absl::ToChronoMilliseconds(timeout);
}

absl::Time WallTime(const v1::SampleTime& time) {
  return absl::FromUnixSeconds(time.wall_time().seconds()) +
         absl::Nanoseconds(time.wall_time().nanos());
}

// A failed call to another service: unreachable or slow is UNAVAILABLE
// (naming the address option), anything else keeps its code.
absl::Status Remote(const grpc::Status& s, absl::string_view service,
                    absl::string_view address, absl::string_view what) {
  const std::string where =
      absl::StrCat(service, " at ", address, " (", service, "_address)");
  switch (s.error_code()) {
    case grpc::StatusCode::UNAVAILABLE:
      return absl::UnavailableError(
          absl::StrCat(where, " is unreachable: ", s.error_message()));
    case grpc::StatusCode::DEADLINE_EXCEEDED:
      return absl::UnavailableError(
          absl::StrCat(where, " did not answer ", what, " in time"));
    default:
      return absl::Status(service_kit::FromGrpcStatus(s).code(),
                          absl::StrCat(what, " by ", where, ": ",
                                       s.error_message()));
  }
}

}  // namespace

// ------------------------------------------------------------- streams --

void StreamRegistry::Add(grpc::ClientContext* context) {
  absl::MutexLock lock(&mu_);
  open_.insert(context);
  if (cancelled_) context->TryCancel();
}

void StreamRegistry::Remove(grpc::ClientContext* context) {
  absl::MutexLock lock(&mu_);
  open_.erase(context);
}

void StreamRegistry::CancelAll() {
  absl::MutexLock lock(&mu_);
  cancelled_ = true;
  for (grpc::ClientContext* c : open_) c->TryCancel();
}

bool StreamRegistry::cancelled() const {
  absl::MutexLock lock(&mu_);
  return cancelled_;
}

PoseStream::PoseStream(v1::TrackingService::Stub& stub,
                       const std::vector<std::string>& bodies,
                       absl::Duration deadline, std::string address,
                       StreamRegistry& registry)
    : address_(std::move(address)), registry_(registry), start_(absl::Now()) {
  context_.set_deadline(Deadline(deadline));
  v1::StreamPosesRequest request;
  for (const std::string& b : bodies) request.add_bodies(b);
  registry_.Add(&context_);
  reader_ = stub.StreamPoses(&context_, request);
}

PoseStream::~PoseStream() {
  if (reader_ != nullptr) {
    Cancel();
    reader_->Finish().IgnoreError();
  }
  registry_.Remove(&context_);
}

bool PoseStream::Next(BodyPose* pose, v1::SampleTime* time) {
  v1::PoseSample sample;
  while (reader_->Read(&sample)) {
    if (WallTime(sample.time()) < start_) continue;  // from before the call
    pose->body = sample.body();
    pose->frame = static_cast<int64_t>(sample.time().source_sequence());
    pose->time_s = sample.time().receive_monotonic_s();
    pose->valid = sample.tracking_valid() && sample.has_x_world_body();
    pose->X_world_body = Eigen::Isometry3d::Identity();
    if (pose->valid) {
      absl::StatusOr<Eigen::Isometry3d> X = geometry::FromProto(
          sample.x_world_body(), "X_world_body", "world", sample.body());
      if (X.ok()) {
        pose->X_world_body = *X;
      } else {
        pose->valid = false;  // a pose that does not convert is no pose
      }
    }
    *time = sample.time();
    return true;
  }
  return false;
}

void PoseStream::Cancel() {
  cancelled_ = true;
  context_.TryCancel();
}

absl::Status PoseStream::Finish() {
  const grpc::Status s = reader_->Finish();
  reader_.reset();
  if (cancelled_ && s.error_code() == grpc::StatusCode::CANCELLED) {
    return absl::OkStatus();
  }
  if (registry_.cancelled()) {
    return absl::UnavailableError("metrology is shutting down");
  }
  if (s.ok()) {
    return absl::UnavailableError(absl::StrCat(
        "tracking at ", address_, " ended the pose stream (shutting down?)"));
  }
  if (s.error_code() == grpc::StatusCode::DEADLINE_EXCEEDED) {
    return absl::UnavailableError(absl::StrCat(
        "tracking at ", address_, " stopped sending poses (no tracker "
        "frames?); see its GetStatus"));
  }
  return Remote(s, "tracking", address_, "StreamPoses");
}

// ------------------------------------------------------------ tracking --

TrackingClient::TrackingClient(std::shared_ptr<grpc::Channel> channel,
                               std::string address, absl::Duration call_timeout)
    : address_(std::move(address)),
      call_timeout_(call_timeout),
      stub_(v1::TrackingService::NewStub(std::move(channel))) {}

absl::Status TrackingClient::CheckBodies(
    const std::map<std::string, std::string>& bodies) {
  grpc::ClientContext context;
  context.set_deadline(Deadline(call_timeout_));
  v1::ListRigidBodiesResponse list;
  const grpc::Status s = stub_->ListRigidBodies(&context, {}, &list);
  if (!s.ok()) return Remote(s, "tracking", address_, "ListRigidBodies");
  std::set<std::string> known;
  for (const v1::RigidBodyState& b : list.bodies()) {
    known.insert(b.definition().name());
  }
  for (const auto& [field, name] : bodies) {
    if (known.count(name) == 0) {
      return absl::InvalidArgumentError(absl::StrCat(
          field, ": tracking at ", address_, " has no rigid body \"", name,
          "\"; it has \"", absl::StrJoin(known, "\", \""),
          "\" (define it in tracking's rigid_bodies or with DefineRigidBody)"));
    }
  }
  return absl::OkStatus();
}

std::unique_ptr<PoseStream> TrackingClient::Stream(
    const std::vector<std::string>& bodies, absl::Duration deadline) {
  return std::make_unique<PoseStream>(*stub_, bodies, deadline, address_,
                                      registry_);
}

// --------------------------------------------------------- calibration --

CalibrationClient::CalibrationClient(std::shared_ptr<grpc::Channel> channel,
                                     std::string address,
                                     absl::Duration call_timeout,
                                     double pivot_variance_factor)
    : address_(std::move(address)),
      call_timeout_(call_timeout),
      pivot_variance_factor_(pivot_variance_factor),
      stub_(v1::CalibrationService::NewStub(std::move(channel))) {}

absl::Status CalibrationClient::CallError(const grpc::Status& status,
                                          absl::string_view what) {
  return Remote(status, "calibration", address_, what);
}

absl::StatusOr<ProbeTipModel> CalibrationClient::ProbeTip(
    const std::string& id, const std::string& probe_body) {
  const bool active = id.empty();
  v1::GetCalibrationRequest request;
  if (active) {
    request.set_kind(v1::CALIBRATION_KIND_PROBE_TIP);
  } else {
    request.set_id(id);
  }
  bool cached = false;
  if (!active) {
    absl::MutexLock lock(&mu_);
    cached = tip_covariance_.count(id) > 0;
  }
  request.set_include_inputs(!cached);
  grpc::ClientContext context;
  context.set_deadline(Deadline(call_timeout_));
  v1::GetCalibrationResponse response;
  const grpc::Status s = stub_->GetCalibration(&context, request, &response);
  if (!s.ok()) {
    if (s.error_code() == grpc::StatusCode::NOT_FOUND) {
      if (active) {
        return absl::FailedPreconditionError(absl::StrCat(
            "no active probe tip calibration in calibration at ", address_,
            ": run CalibrateProbe with solver.store and solver.activate, or "
            "give probe_calibration_id"));
      }
      return absl::NotFoundError(
          absl::StrCat("probe_calibration_id: calibration at ", address_,
                       " has no record \"", id, "\""));
    }
    return CallError(s, "GetCalibration");
  }
  const v1::CalibrationRecord& record = response.record();
  if (!record.has_probe_tip()) {
    const std::string message = absl::StrCat(
        "probe_calibration_id: \"", record.id(), "\" is a ",
        v1::CalibrationKind_Name(record.kind()),
        " record, not a probe tip calibration");
    return absl::InvalidArgumentError(message);
  }
  const v1::ProbeTipCalibration& tip = record.probe_tip();
  if (tip.probe_body() != probe_body) {
    return absl::InvalidArgumentError(absl::StrCat(
        "probe_body: \"", probe_body, "\", but probe tip record \"",
        record.id(), "\" calibrates \"", tip.probe_body(),
        "\"; calibrate this probe or name its record"));
  }
  ProbeTipModel model;
  model.calibration_id = record.id();
  model.probe_body = tip.probe_body();
  absl::StatusOr<Eigen::Vector3d> p_tip = geometry::FromProto(
      tip.p_probebody_tip(), "probe_tip.p_probebody_tip");
  absl::StatusOr<Eigen::Vector3d> p_pivot =
      geometry::FromProto(tip.p_world_pivot(), "probe_tip.p_world_pivot");
  if (!p_tip.ok() || !p_pivot.ok()) {
    return absl::FailedPreconditionError(
        absl::StrCat("probe tip record \"", record.id(), "\" from ", address_,
                     " is unusable: ",
                     (!p_tip.ok() ? p_tip.status() : p_pivot.status()).message()));
  }
  model.p_probebody_tip = *p_tip;

  absl::MutexLock lock(&mu_);
  auto it = tip_covariance_.find(record.id());
  if (it == tip_covariance_.end()) {
    std::set<int> trimmed(tip.trimmed_samples().begin(),
                          tip.trimmed_samples().end());
    std::vector<Eigen::Isometry3d> used;
    const auto& samples = response.inputs().probe_tip().samples();
    for (int i = 0; i < samples.size(); ++i) {
      if (trimmed.count(i) > 0) continue;
      absl::StatusOr<Eigen::Isometry3d> X =
          geometry::FromProto(samples[i], "samples", "world");
      if (X.ok()) used.push_back(*X);
    }
    it = tip_covariance_
             .emplace(record.id(), PivotTipCovariance(used, *p_tip, *p_pivot,
                                                 pivot_variance_factor_))
             .first;
  }
  model.covariance_probebody = it->second;
  return model;
}

absl::StatusOr<v1::SolvePivotResponse> CalibrationClient::SolvePivot(
    const v1::SolvePivotRequest& request) {
  grpc::ClientContext context;
  context.set_deadline(Deadline(call_timeout_));
  v1::SolvePivotResponse response;
  const grpc::Status s = stub_->SolvePivot(&context, request, &response);
  if (!s.ok()) return CallError(s, "SolvePivot");
  return response;
}

}  // namespace visforce::metrology
