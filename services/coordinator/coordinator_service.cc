#include "services/coordinator/coordinator_service.h"

#include <cmath>
#include <filesystem>
#include <string>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/escaping.h"
#include "libs/coordinator/job_machine.h"
#include "libs/coordinator/job_report.h"
#include "libs/service_kit/config.h"
#include "libs/service_kit/status.h"
#include "services/coordinator/job_reports.h"

namespace visforce::coordinator {
namespace {

absl::Status CheckJobId(const std::string& id) {
  if (id.empty()) {
    return absl::InvalidArgumentError(
        "job_id: empty; give the id CreateJob returned, e.g. job-000001");
  }
  if (id.size() > kMaxJobIdLength) {
    return absl::InvalidArgumentError(absl::StrCat(
        "job_id: ", id.size(), " characters; at most ", kMaxJobIdLength));
  }
  return absl::OkStatus();
}

absl::Status CheckNote(const std::string& text, const char* field) {
  if (text.size() > kMaxNoteLength) {
    return absl::InvalidArgumentError(absl::StrCat(
        field, ": ", text.size(), " characters; at most ", kMaxNoteLength));
  }
  return absl::OkStatus();
}

template <typename T>
grpc::Status Reply(const absl::StatusOr<T>& result, T* response) {
  if (!result.ok()) return service_kit::ToGrpcStatus(result.status());
  *response = *result;
  return grpc::Status::OK;
}

}  // namespace

CoordinatorOptions DefaultOptions() {
  CoordinatorOptions options;
  auto& server = *options.mutable_server();
  server.set_listen("127.0.0.1:50050");
  server.set_metrics_listen("127.0.0.1:9150");
  options.set_tracking_address("127.0.0.1:50051");
  options.set_sensor_address("127.0.0.1:50052");
  options.set_calibration_address("127.0.0.1:50053");
  options.set_metrology_address("127.0.0.1:50054");
  options.set_planning_address("127.0.0.1:50055");
  options.set_motion_address("127.0.0.1:50056");
  options.set_database_path("visforce-coordinator.db");
  options.set_call_timeout_s(10);
  options.set_long_call_timeout_s(600);
  options.set_probe_body("probe_body");
  options.set_ee_body("ee_body");
  options.set_min_frame_rate_hz(30);
  // The tracker scatters a body's rotation by ~0.3 deg per frame: average
  // a second of frames, refuse a body that moves.
  auto& pose = *options.mutable_pose();
  pose.mutable_window()->set_seconds(1);
  pose.set_max_position_stddev_m(0.002);
  pose.set_max_rotation_stddev_rad(0.03);
  options.set_max_marker_error_m(0.001);
  options.mutable_hand_eye_poses()->set_count(12);
  options.set_verify_pose_count(3);
  options.set_move_speed_fraction(0.2);
  options.mutable_probe_calibration()->mutable_duration()->set_seconds(30);
  auto& dwell = *options.mutable_dwell();
  dwell.mutable_dwell()->set_seconds(1);
  dwell.set_radius_m(0.0002);
  dwell.mutable_timeout()->set_seconds(120);
  options.set_registration_method(v1::REGISTRATION_METHOD_SVD);
  options.set_capture_radius_m(0.0035);
  options.set_go_margin_m(0.001);
  options.set_go_k_sigma(3);
  options.mutable_insertion_axis_tool()->set_z(1);
  options.set_standoff_m(0.05);
  options.set_hand_eye_backoff_m(0.1);
  options.set_plan_speed_fraction(0.2);
  return options;
}

absl::Status ValidateOptions(const CoordinatorOptions& options) {
  for (const auto& [value, field] :
       {std::pair{options.tracking_address(), "tracking_address"},
        std::pair{options.sensor_address(), "sensor_address"},
        std::pair{options.calibration_address(), "calibration_address"},
        std::pair{options.metrology_address(), "metrology_address"},
        std::pair{options.planning_address(), "planning_address"},
        std::pair{options.motion_address(), "motion_address"}}) {
    if (auto s = service_kit::CheckAddress(value, field); !s.ok()) return s;
  }
  if (options.database_path().empty()) {
    return absl::InvalidArgumentError(
        "database_path: empty; name the SQLite file of the job store");
  }
  for (const auto& [value, field] :
       {std::pair{options.call_timeout_s(), "call_timeout_s"},
        std::pair{options.long_call_timeout_s(), "long_call_timeout_s"},
        std::pair{options.capture_radius_m(), "capture_radius_m"},
        std::pair{options.go_k_sigma(), "go_k_sigma"},
        std::pair{options.move_speed_fraction(), "move_speed_fraction"},
        std::pair{options.plan_speed_fraction(), "plan_speed_fraction"}}) {
    if (!std::isfinite(value) || value <= 0) {
      return absl::InvalidArgumentError(
          absl::StrCat(field, ": ", value, " must be positive"));
    }
  }
  if (!(options.go_margin_m() >= 0) ||
      !(options.go_margin_m() < options.capture_radius_m())) {
    return absl::InvalidArgumentError(absl::StrCat(
        "go_margin_m: ", options.go_margin_m(),
        " must be at least 0 and below capture_radius_m ",
        options.capture_radius_m()));
  }
  if (options.move_speed_fraction() > 1 || options.plan_speed_fraction() > 1) {
    return absl::InvalidArgumentError(
        "move_speed_fraction / plan_speed_fraction: at most 1");
  }
  if (options.ee_body().empty() || options.probe_body().empty()) {
    return absl::InvalidArgumentError(
        "ee_body / probe_body: empty; name the tracked rigid bodies");
  }
  if (options.hand_eye_poses().count() < 3 || options.verify_pose_count() < 3) {
    return absl::InvalidArgumentError(
        "hand_eye_poses.count / verify_pose_count: at least 3 (the payload "
        "is identified from the same poses)");
  }
  if (!(options.hand_eye_backoff_m() >= 0 && options.hand_eye_backoff_m() <= 0.5)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "hand_eye_backoff_m: ", options.hand_eye_backoff_m(),
        " must be within 0-0.5 m"));
  }
  // The cell's guide pins (the Insert template): judged here, not by
  // motion at the INSERT step, after the approach has touched them.
  const v1::InsertRequest& insert = options.insert();
  for (const auto& [value, field] :
       {std::pair{insert.lead_in_length_m(), "insert.lead_in_length_m"},
        std::pair{insert.shank_length_m(), "insert.shank_length_m"},
        std::pair{insert.lead_in_half_angle_rad(),
                  "insert.lead_in_half_angle_rad"}}) {
    if (!(value >= 0)) {
      return absl::InvalidArgumentError(absl::StrCat(
          field, ": ", value, " must be at least 0 (0: the paper's pins)"));
    }
  }
  if (!(insert.lead_in_half_angle_rad() < M_PI / 2)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "insert.lead_in_half_angle_rad: ", insert.lead_in_half_angle_rad(),
        " rad; a cone's half-angle must be below pi/2"));
  }
  return absl::OkStatus();
}

CoordinatorServiceImpl::CoordinatorServiceImpl(
    const CoordinatorOptions& options, std::unique_ptr<JobStore> store,
    std::unique_ptr<CellServices> cell, service_kit::Metrics* metrics)
    : options_(options),
      store_(std::move(store)),
      cell_(std::move(cell)),
      runner_(options_, *store_, *cell_, metrics) {}

CoordinatorServiceImpl::~CoordinatorServiceImpl() { Shutdown(); }

absl::Status CoordinatorServiceImpl::Recover() {
  return runner_.Recover().status();
}

void CoordinatorServiceImpl::Shutdown() {
  shutdown_ = true;
  runner_.Shutdown();
}

grpc::Status CoordinatorServiceImpl::CreateJob(grpc::ServerContext*,
                                               const v1::CreateJobRequest* request,
                                               v1::Job* response) {
  if (auto s = ValidateSpec(request->spec()); !s.ok()) {
    return service_kit::ToGrpcStatus(s);
  }
  if (request->request_id().size() > kMaxRequestIdLength) {
    return service_kit::ToGrpcStatus(absl::InvalidArgumentError(absl::StrCat(
        "request_id: ", request->request_id().size(), " characters; at most ",
        kMaxRequestIdLength)));
  }
  absl::StatusOr<CreateResult> created =
      store_->Create(request->spec(), request->request_id(), absl::Now());
  if (!created.ok()) return service_kit::ToGrpcStatus(created.status());
  *response = created->job;
  return grpc::Status::OK;
}

grpc::Status CoordinatorServiceImpl::StartJob(grpc::ServerContext*,
                                              const v1::StartJobRequest* request,
                                              v1::Job* response) {
  if (auto s = CheckJobId(request->job_id()); !s.ok()) {
    return service_kit::ToGrpcStatus(s);
  }
  return Reply(runner_.Start(request->job_id()), response);
}

grpc::Status CoordinatorServiceImpl::WatchJob(
    grpc::ServerContext* context, const v1::WatchJobRequest* request,
    grpc::ServerWriter<v1::JobEvent>* writer) {
  if (auto s = CheckJobId(request->job_id()); !s.ok()) {
    return service_kit::ToGrpcStatus(s);
  }
  uint64_t next = std::max<uint64_t>(request->from_seq(), 1);
  for (;;) {
    const uint64_t generation = runner_.generation();
    absl::StatusOr<std::vector<v1::JobEvent>> events =
        store_->Events(request->job_id(), next);
    if (!events.ok()) return service_kit::ToGrpcStatus(events.status());
    for (const v1::JobEvent& e : *events) {
      if (!writer->Write(e)) return grpc::Status::CANCELLED;
      next = e.seq() + 1;
    }
    absl::StatusOr<v1::Job> job = store_->Get(request->job_id());
    if (!job.ok()) return service_kit::ToGrpcStatus(job.status());
    if (IsFinal(job->state())) {
      // Events committed between the read above and now.
      absl::StatusOr<std::vector<v1::JobEvent>> rest =
          store_->Events(request->job_id(), next);
      if (!rest.ok()) return service_kit::ToGrpcStatus(rest.status());
      for (const v1::JobEvent& e : *rest) {
        if (!writer->Write(e)) return grpc::Status::CANCELLED;
      }
      return grpc::Status::OK;
    }
    if (context->IsCancelled()) return grpc::Status::CANCELLED;
    if (shutdown_) {
      return service_kit::ToGrpcStatus(absl::UnavailableError(
          "the coordinator is shutting down; watch again from seq " +
          std::to_string(next)));
    }
    runner_.WaitForChange(generation, absl::Milliseconds(200));
  }
}

grpc::Status CoordinatorServiceImpl::GetJob(grpc::ServerContext*,
                                            const v1::GetJobRequest* request,
                                            v1::Job* response) {
  if (auto s = CheckJobId(request->job_id()); !s.ok()) {
    return service_kit::ToGrpcStatus(s);
  }
  return Reply(runner_.Get(request->job_id()), response);
}

grpc::Status CoordinatorServiceImpl::ListJobs(grpc::ServerContext*,
                                              const v1::ListJobsRequest* request,
                                              v1::ListJobsResponse* response) {
  absl::StatusOr<JobPage> page = store_->List(
      request->state(), request->page_size(), request->page_token());
  if (!page.ok()) return service_kit::ToGrpcStatus(page.status());
  for (v1::Job& job : page->jobs) *response->add_jobs() = std::move(job);
  response->set_next_page_token(page->next_page_token);
  return grpc::Status::OK;
}

grpc::Status CoordinatorServiceImpl::AbortJob(grpc::ServerContext*,
                                              const v1::AbortJobRequest* request,
                                              v1::Job* response) {
  if (auto s = CheckJobId(request->job_id()); !s.ok()) {
    return service_kit::ToGrpcStatus(s);
  }
  if (auto s = CheckNote(request->reason(), "reason"); !s.ok()) {
    return service_kit::ToGrpcStatus(s);
  }
  return Reply(runner_.Abort(request->job_id(), request->reason()), response);
}

grpc::Status CoordinatorServiceImpl::ConfirmOperatorStep(
    grpc::ServerContext*, const v1::ConfirmOperatorStepRequest* request,
    v1::Job* response) {
  if (auto s = CheckJobId(request->job_id()); !s.ok()) {
    return service_kit::ToGrpcStatus(s);
  }
  if (auto s = CheckNote(request->note(), "note"); !s.ok()) {
    return service_kit::ToGrpcStatus(s);
  }
  if (request->step() == v1::STEP_KIND_UNSPECIFIED) {
    return service_kit::ToGrpcStatus(absl::InvalidArgumentError(
        "step: unspecified; name the step that waits (Job.steps, "
        "e.g. STEP_KIND_FASTEN)"));
  }
  return Reply(runner_.Confirm(*request), response);
}

grpc::Status CoordinatorServiceImpl::GetJobReport(
    grpc::ServerContext*, const v1::GetJobReportRequest* request,
    v1::JobReport* response) {
  if (auto s = CheckJobId(request->job_id()); !s.ok()) {
    return service_kit::ToGrpcStatus(s);
  }
  if (!v1::ReportFormat_IsValid(request->format())) {
    return service_kit::ToGrpcStatus(absl::InvalidArgumentError(absl::StrCat(
        "format: ", request->format(),
        " is not a ReportFormat; REPORT_FORMAT_JSON, REPORT_FORMAT_HTML or "
        "unspecified for both")));
  }
  absl::StatusOr<v1::Job> job = runner_.Get(request->job_id());
  if (!job.ok()) return service_kit::ToGrpcStatus(job.status());
  absl::StatusOr<JobRecord> record = LoadJobRecord(*store_, *job);
  if (!record.ok()) return service_kit::ToGrpcStatus(record.status());
  JobReport report = BuildJobReport(*record);
  if (request->format() != v1::REPORT_FORMAT_HTML) {
    response->set_json(std::move(report.json));
  }
  if (request->format() != v1::REPORT_FORMAT_JSON) {
    response->set_html(std::move(report.html));
  }
  if (!options_.report_dir().empty() && IsFinal(job->state())) {
    const std::string path = ReportPath(options_.report_dir(), job->id());
    std::error_code ec;
    if (std::filesystem::exists(path, ec)) response->set_path(path);
  }
  return grpc::Status::OK;
}

absl::StatusOr<std::unique_ptr<service_kit::ServiceInstance>> Create(
    const CoordinatorOptions& options, service_kit::ServiceHost& host) {
  absl::StatusOr<std::unique_ptr<JobStore>> store =
      JobStore::Open(options.database_path());
  if (!store.ok()) return store.status();
  CellAddresses addresses{options.tracking_address(),
                          options.sensor_address(),
                          options.calibration_address(),
                          options.metrology_address(),
                          options.planning_address(), options.motion_address()};
  auto instance =
      std::make_unique<service_kit::OwningInstance<CoordinatorServiceImpl>>(
          options, *std::move(store),
          std::make_unique<RemoteCellServices>(
              addresses, absl::Seconds(options.call_timeout_s()),
              absl::Seconds(options.long_call_timeout_s())),
          &host.metrics());
  if (absl::Status s = instance->service.Recover(); !s.ok()) return s;
  host.AddService(&instance->service,
                  visforce::v1::CoordinatorService::service_full_name());
  host.OnShutdown([service = &instance->service] { service->Shutdown(); });
  return instance;
}

}  // namespace visforce::coordinator
