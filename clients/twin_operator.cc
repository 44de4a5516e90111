#include "clients/twin_operator.h"

#include <chrono>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/strip.h"
#include "libs/service_kit/status.h"

namespace visforce::clients {
namespace {

absl::Status Failed(const grpc::Status& s, absl::string_view what) {
  return absl::Status(service_kit::FromGrpcStatus(s).code(),
                      absl::StrCat(what, ": ", s.error_message()));
}

bool Measuring(v1::StepKind step) {
  return step == v1::STEP_KIND_MEASURE_WORKPIECE ||
         step == v1::STEP_KIND_MEASURE_MOUNT;
}

}  // namespace

absl::StatusOr<std::string> TwinHoleOfPrompt(absl::string_view prompt) {
  for (const char* side : {"workpiece", "mount"}) {
    const std::string marker = absl::StrCat("the ", side, " hole \"");
    const size_t at = prompt.find(marker);
    if (at == absl::string_view::npos) continue;
    absl::string_view rest = prompt.substr(at + marker.size());
    const size_t end = rest.find('"');
    if (end == absl::string_view::npos || end == 0) break;
    return absl::StrCat(side, "_", rest.substr(0, end));
  }
  return absl::InvalidArgumentError(
      absl::StrCat("not a measurement prompt: \"", prompt, "\""));
}

TwinOperator::TwinOperator(std::shared_ptr<grpc::Channel> coordinator,
                           std::shared_ptr<grpc::Channel> cellsim,
                           TwinOperatorOptions options)
    : coordinator_(v1::CoordinatorService::NewStub(coordinator)),
      cellsim_(v1::CellSimService::NewStub(cellsim)),
      options_(std::move(options)) {}

absl::Status TwinOperator::Act(const v1::JobEvent& event) {
  if (event.job_state() != v1::JOB_STATE_WAITING_FOR_OPERATOR) {
    // The measurements are over: the hand takes the probe away.
    if (probe_out_ && !Measuring(event.step()) &&
        event.step() != v1::STEP_KIND_PROBE_CALIBRATION) {
      grpc::ClientContext c;
      v1::ProbeState state;
      grpc::Status s = cellsim_->RemoveProbe(&c, {}, &state);
      if (!s.ok()) return Failed(s, "CellSimService/RemoveProbe");
      probe_out_ = false;
    }
    return absl::OkStatus();
  }
  {
    // A replayed prompt that was answered already: nothing to do.
    grpc::ClientContext gc;
    v1::GetJobRequest get;
    get.set_job_id(event.job_id());
    v1::Job job;
    grpc::Status s = coordinator_->GetJob(&gc, get, &job);
    if (!s.ok()) return Failed(s, "CoordinatorService/GetJob");
    if (job.state() != v1::JOB_STATE_WAITING_FOR_OPERATOR ||
        job.operator_prompt() !=
            absl::StripPrefix(event.message(), "operator: ")) {
      return absl::OkStatus();
    }
  }
  grpc::ClientContext c;
  v1::ProbeState state;
  if (Measuring(event.step())) {
    absl::StatusOr<std::string> hole = TwinHoleOfPrompt(event.message());
    if (!hole.ok()) return hole.status();
    v1::PlaceProbeRequest place;
    place.set_hole(*hole);
    place.set_tremor_m(options_.tremor_m);
    grpc::Status s = cellsim_->PlaceProbe(&c, place, &state);
    if (!s.ok()) return Failed(s, "CellSimService/PlaceProbe " + *hole);
    probe_out_ = true;
    return absl::OkStatus();
  }
  if (event.step() == v1::STEP_KIND_PROBE_CALIBRATION) {
    v1::PlaceProbeRequest place;
    place.set_hole(options_.divot);
    place.set_tremor_m(options_.tremor_m);
    grpc::Status s = cellsim_->PlaceProbe(&c, place, &state);
    if (!s.ok()) return Failed(s, "CellSimService/PlaceProbe " + options_.divot);
    grpc::ClientContext pc;
    s = cellsim_->PivotProbe(&pc, {}, &state);
    if (!s.ok()) return Failed(s, "CellSimService/PivotProbe");
    probe_out_ = true;
  }
  grpc::ClientContext cc;
  v1::ConfirmOperatorStepRequest confirm;
  confirm.set_job_id(event.job_id());
  confirm.set_step(event.step());
  confirm.set_confirmed(true);
  confirm.set_note("twin operator");
  v1::Job job;
  grpc::Status s = coordinator_->ConfirmOperatorStep(&cc, confirm, &job);
  if (!s.ok()) return Failed(s, "CoordinatorService/ConfirmOperatorStep");
  return absl::OkStatus();
}

absl::StatusOr<v1::Job> TwinOperator::Run(
    const std::string& job_id,
    const std::function<void(const v1::JobEvent&)>& on_event) {
  grpc::ClientContext context;
  v1::WatchJobRequest request;
  request.set_job_id(job_id);
  auto reader = coordinator_->WatchJob(&context, request);
  v1::JobEvent event;
  absl::Status acted;
  while (reader->Read(&event)) {
    if (on_event) on_event(event);
    if (acted.ok()) acted = Act(event);
  }
  grpc::Status s = reader->Finish();
  if (!s.ok()) return Failed(s, "CoordinatorService/WatchJob");
  if (!acted.ok()) return acted;
  grpc::ClientContext gc;
  v1::GetJobRequest get;
  get.set_job_id(job_id);
  v1::Job job;
  s = coordinator_->GetJob(&gc, get, &job);
  if (!s.ok()) return Failed(s, "CoordinatorService/GetJob");
  return job;
}

}  // namespace visforce::clients
