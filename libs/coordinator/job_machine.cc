#include "libs/coordinator/job_machine.h"

#include <cmath>
#include <set>

#include "absl/strings/ascii.h"
#include "absl/strings/escaping.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/strip.h"

namespace visforce::coordinator {
namespace {

bool GoodName(absl::string_view name) {
  if (name.empty() || name.size() > kMaxNameLength) return false;
  for (char c : name) {
    if (!absl::ascii_isalnum(c) && c != '_' && c != '.' && c != '-') {
      return false;
    }
  }
  return true;
}

absl::Status CheckLimit(double v, double max, const char* field,
                        const char* unit) {
  if (!std::isfinite(v) || v < 0 || v > max) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "spec.%s: %g %s is outside [0, %g] (0 = the default)", field, v, unit,
        max));
  }
  return absl::OkStatus();
}

absl::Status NotNow(const v1::Job& job, absl::string_view what) {
  return absl::FailedPreconditionError(
      absl::StrCat("job ", job.id(), " is ", StateName(job.state()),
                   ": cannot ", what));
}

}  // namespace

const std::vector<v1::StepKind>& StepOrder() {
  static const auto* order = new std::vector<v1::StepKind>{
      v1::STEP_KIND_CHECK_TRACKER,     v1::STEP_KIND_HAND_EYE,
      v1::STEP_KIND_PROBE_CALIBRATION, v1::STEP_KIND_MEASURE_WORKPIECE,
      v1::STEP_KIND_MEASURE_MOUNT,     v1::STEP_KIND_COMPUTE_TARGET,
      v1::STEP_KIND_PLAN,              v1::STEP_KIND_APPROACH,
      v1::STEP_KIND_INSERT,            v1::STEP_KIND_FASTEN};
  return *order;
}

std::string StepName(v1::StepKind kind) {
  return std::string(absl::StripPrefix(v1::StepKind_Name(kind), "STEP_KIND_"));
}

std::string StateName(v1::JobState state) {
  return std::string(absl::StripPrefix(v1::JobState_Name(state), "JOB_STATE_"));
}

bool IsFinal(v1::JobState state) {
  return state == v1::JOB_STATE_SUCCEEDED || state == v1::JOB_STATE_FAILED ||
         state == v1::JOB_STATE_ABORTED;
}

absl::Status ValidateSpec(const v1::JobSpec& spec) {
  if (spec.workpiece_id().size() > kMaxIdLength ||
      spec.mount_id().size() > kMaxIdLength) {
    return absl::InvalidArgumentError(absl::StrCat(
        "spec.workpiece_id / spec.mount_id: at most ", kMaxIdLength,
        " characters"));
  }
  if (spec.hole_names_size() < kMinHoles) {
    return absl::InvalidArgumentError(absl::StrCat(
        "spec.hole_names: ", spec.hole_names_size(),
        " holes; a job needs at least ", kMinHoles,
        " (the holes probed on workpiece and mount, e.g. hole_01)"));
  }
  if (spec.hole_names_size() > kMaxHoles) {
    return absl::InvalidArgumentError(absl::StrCat(
        "spec.hole_names: ", spec.hole_names_size(), " holes; at most ",
        kMaxHoles));
  }
  std::set<std::string> holes;
  for (const std::string& h : spec.hole_names()) {
    if (!GoodName(h)) {
      return absl::InvalidArgumentError(absl::StrCat(
          "spec.hole_names: \"", absl::CHexEscape(h.substr(0, 80)),
          "\" is not 1-", kMaxNameLength, " characters of [A-Za-z0-9_.-]"));
    }
    if (!holes.insert(h).second) {
      return absl::InvalidArgumentError(
          absl::StrCat("spec.hole_names: \"", h, "\" is named twice"));
    }
  }
  if (spec.pin_holes().empty()) {
    return absl::InvalidArgumentError(
        "spec.pin_holes: none; name the holes that carry guide pins");
  }
  std::set<std::string> pins;
  for (const std::string& p : spec.pin_holes()) {
    if (holes.count(p) == 0) {
      return absl::InvalidArgumentError(absl::StrCat(
          "spec.pin_holes: \"", absl::CHexEscape(p.substr(0, 80)),
          "\" is not among spec.hole_names"));
    }
    if (!pins.insert(p).second) {
      return absl::InvalidArgumentError(
          absl::StrCat("spec.pin_holes: \"", p, "\" is named twice"));
    }
  }
  if (auto s = CheckLimit(spec.contact_force_n(), kMaxForceN,
                          "contact_force_n", "N");
      !s.ok()) {
    return s;
  }
  if (auto s = CheckLimit(spec.force_threshold_n(), kMaxForceN,
                          "force_threshold_n", "N");
      !s.ok()) {
    return s;
  }
  if (auto s = CheckLimit(spec.torque_threshold_nm(), kMaxTorqueNm,
                          "torque_threshold_nm", "N·m");
      !s.ok()) {
    return s;
  }
  return CheckLimit(spec.max_registration_rms_m(), kMaxRegistrationRmsM,
                    "max_registration_rms_m", "m");
}

v1::JobSpec WithDefaults(v1::JobSpec spec) {
  if (spec.contact_force_n() == 0) {
    spec.set_contact_force_n(kDefaultContactForceN);
  }
  if (spec.force_threshold_n() == 0) {
    spec.set_force_threshold_n(kDefaultForceThresholdN);
  }
  if (spec.torque_threshold_nm() == 0) {
    spec.set_torque_threshold_nm(kDefaultTorqueThresholdNm);
  }
  if (spec.max_registration_rms_m() == 0) {
    spec.set_max_registration_rms_m(kDefaultMaxRegistrationRmsM);
  }
  return spec;
}

google::protobuf::Timestamp ToTimestamp(absl::Time t) {
  google::protobuf::Timestamp ts;
  const int64_t us = absl::ToUnixMicros(t);
  ts.set_seconds(us / 1000000);
  ts.set_nanos(static_cast<int32_t>(us % 1000000) * 1000);
  return ts;
}

absl::Time FromTimestamp(const google::protobuf::Timestamp& t) {
  return absl::FromUnixSeconds(t.seconds()) + absl::Nanoseconds(t.nanos());
}

v1::Job NewJob(absl::string_view id, const v1::JobSpec& spec, absl::Time now) {
  v1::Job job;
  job.set_id(std::string(id));
  *job.mutable_spec() = WithDefaults(spec);
  job.set_state(v1::JOB_STATE_CREATED);
  *job.mutable_created_at() = ToTimestamp(now);
  for (v1::StepKind kind : StepOrder()) {
    v1::JobStep* step = job.add_steps();
    step->set_kind(kind);
    step->set_state(v1::JOB_STATE_CREATED);
  }
  return job;
}

v1::JobStep* JobMachine::Step(v1::StepKind kind) {
  for (v1::JobStep& s : *job_->mutable_steps()) {
    if (s.kind() == kind) return &s;
  }
  return nullptr;
}

v1::JobStep* JobMachine::Current() {
  for (v1::JobStep& s : *job_->mutable_steps()) {
    if (s.state() == v1::JOB_STATE_RUNNING ||
        s.state() == v1::JOB_STATE_WAITING_FOR_OPERATOR) {
      return &s;
    }
  }
  return nullptr;
}

v1::StepKind JobMachine::current_step() const {
  for (const v1::JobStep& s : job_->steps()) {
    if (s.state() == v1::JOB_STATE_RUNNING ||
        s.state() == v1::JOB_STATE_WAITING_FOR_OPERATOR) {
      return s.kind();
    }
  }
  return v1::STEP_KIND_UNSPECIFIED;
}

v1::StepKind JobMachine::next_step() const {
  for (const v1::JobStep& s : job_->steps()) {
    if (s.state() == v1::JOB_STATE_CREATED) return s.kind();
  }
  return v1::STEP_KIND_UNSPECIFIED;
}

v1::JobEvent JobMachine::Event(absl::string_view message, v1::StepKind step,
                               absl::Time now) const {
  v1::JobEvent e;
  e.set_job_id(job_->id());
  *e.mutable_time() = ToTimestamp(now);
  e.set_step(step);
  e.set_job_state(job_->state());
  e.set_message(std::string(message));
  return e;
}

absl::StatusOr<v1::JobEvent> JobMachine::Start(absl::Time now) {
  if (job_->state() != v1::JOB_STATE_CREATED) return NotNow(*job_, "start");
  job_->set_state(v1::JOB_STATE_RUNNING);
  return Event("job started", v1::STEP_KIND_UNSPECIFIED, now);
}

absl::StatusOr<v1::JobEvent> JobMachine::BeginStep(v1::StepKind kind,
                                                   absl::Time now) {
  if (job_->state() != v1::JOB_STATE_RUNNING || Current() != nullptr) {
    return NotNow(*job_, absl::StrCat("begin ", StepName(kind)));
  }
  if (kind != next_step()) {
    return absl::FailedPreconditionError(
        absl::StrCat("job ", job_->id(), ": the next step is ",
                     StepName(next_step()), ", not ", StepName(kind)));
  }
  v1::JobStep* step = Step(kind);
  step->set_state(v1::JOB_STATE_RUNNING);
  *step->mutable_started_at() = ToTimestamp(now);
  return Event(absl::StrCat(StepName(kind), " started"), kind, now);
}

absl::StatusOr<v1::JobEvent> JobMachine::Note(absl::string_view message,
                                              absl::Time now) {
  v1::JobStep* step = Current();
  if (step == nullptr) return NotNow(*job_, "note progress without a step");
  return Event(message, step->kind(), now);
}

absl::StatusOr<v1::JobEvent> JobMachine::WaitForOperator(
    absl::string_view prompt, absl::Time now) {
  v1::JobStep* step = Current();
  if (job_->state() != v1::JOB_STATE_RUNNING || step == nullptr) {
    return NotNow(*job_, "wait for the operator");
  }
  job_->set_state(v1::JOB_STATE_WAITING_FOR_OPERATOR);
  step->set_state(v1::JOB_STATE_WAITING_FOR_OPERATOR);
  job_->set_operator_prompt(std::string(prompt));
  return Event(absl::StrCat("operator: ", prompt), step->kind(), now);
}

absl::StatusOr<v1::JobEvent> JobMachine::Confirm(v1::StepKind kind,
                                                 bool confirmed,
                                                 absl::string_view note,
                                                 absl::Time now) {
  v1::JobStep* step = Current();
  if (job_->state() != v1::JOB_STATE_WAITING_FOR_OPERATOR || step == nullptr) {
    return absl::FailedPreconditionError(absl::StrCat(
        "job ", job_->id(), " is ", StateName(job_->state()),
        ", not waiting for the operator (step ", StepName(kind), ")"));
  }
  if (step->kind() != kind) {
    return absl::FailedPreconditionError(
        absl::StrCat("step: job ", job_->id(), " waits for the operator at ",
                     StepName(step->kind()), ", not at ", StepName(kind)));
  }
  job_->clear_operator_prompt();
  if (!confirmed) {
    step->set_state(v1::JOB_STATE_RUNNING);
    job_->set_state(v1::JOB_STATE_RUNNING);
    return FailStep(absl::StrCat("the operator declined",
                                 note.empty() ? "" : ": ", note),
                    now);
  }
  step->set_state(v1::JOB_STATE_RUNNING);
  job_->set_state(v1::JOB_STATE_RUNNING);
  return Event(absl::StrCat("operator confirmed", note.empty() ? "" : ": ",
                            note),
               kind, now);
}

absl::StatusOr<v1::JobEvent> JobMachine::FinishStep(
    absl::string_view message, const std::vector<std::string>& produced,
    absl::Time now) {
  v1::JobStep* step = Current();
  if (job_->state() != v1::JOB_STATE_RUNNING || step == nullptr) {
    return NotNow(*job_, "finish a step");
  }
  step->set_state(v1::JOB_STATE_SUCCEEDED);
  *step->mutable_finished_at() = ToTimestamp(now);
  step->set_message(std::string(message));
  for (const std::string& p : produced) step->add_produced(p);
  const v1::StepKind kind = step->kind();
  if (next_step() == v1::STEP_KIND_UNSPECIFIED) {
    job_->set_state(v1::JOB_STATE_SUCCEEDED);
    *job_->mutable_finished_at() = ToTimestamp(now);
  }
  return Event(absl::StrCat(StepName(kind), " done: ", message), kind, now);
}

absl::StatusOr<v1::JobEvent> JobMachine::End(v1::JobState state,
                                             absl::string_view why,
                                             absl::Time now) {
  v1::JobStep* step = Current();
  v1::StepKind kind = v1::STEP_KIND_UNSPECIFIED;
  if (step != nullptr) {
    kind = step->kind();
    step->set_state(state);
    *step->mutable_finished_at() = ToTimestamp(now);
    step->set_message(std::string(why));
  }
  job_->set_state(state);
  job_->clear_operator_prompt();
  *job_->mutable_finished_at() = ToTimestamp(now);
  job_->set_failure(kind == v1::STEP_KIND_UNSPECIFIED
                        ? std::string(why)
                        : absl::StrCat(StepName(kind), ": ", why));
  return Event(job_->failure(), kind, now);
}

absl::StatusOr<v1::JobEvent> JobMachine::FailStep(absl::string_view message,
                                                  absl::Time now) {
  if ((job_->state() != v1::JOB_STATE_RUNNING &&
       job_->state() != v1::JOB_STATE_WAITING_FOR_OPERATOR) ||
      Current() == nullptr) {
    return NotNow(*job_, "fail a step");
  }
  return End(v1::JOB_STATE_FAILED, message, now);
}

absl::StatusOr<v1::JobEvent> JobMachine::Abort(absl::string_view reason,
                                               absl::Time now) {
  if (IsFinal(job_->state())) return NotNow(*job_, "abort");
  return End(v1::JOB_STATE_ABORTED,
             absl::StrCat("aborted", reason.empty() ? "" : ": ", reason), now);
}

absl::StatusOr<v1::JobEvent> JobMachine::Interrupt(absl::Time now) {
  if (job_->state() != v1::JOB_STATE_RUNNING &&
      job_->state() != v1::JOB_STATE_WAITING_FOR_OPERATOR) {
    return NotNow(*job_, "mark interrupted");
  }
  const v1::StepKind kind = current_step();
  return End(v1::JOB_STATE_FAILED,
             absl::StrCat("interrupted: the coordinator stopped during ",
                          kind == v1::STEP_KIND_UNSPECIFIED
                              ? std::string("the job")
                              : StepName(kind),
                          "; nothing resumes by itself, start a new job"),
             now);
}

}  // namespace visforce::coordinator
