#include "services/coordinator/job_runner.h"

#include <cmath>
#include <map>
#include <utility>

#include <spdlog/spdlog.h>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "libs/coordinator/go_no_go.h"
#include "libs/coordinator/insert_setup.h"
#include "libs/geometry/proto_conversions.h"
#include "services/coordinator/job_reports.h"

namespace visforce::coordinator {
namespace {

double Mm(double m) { return m * 1e3; }

absl::StatusOr<Matrix6d> Covariance(const google::protobuf::RepeatedField<double>& v,
                                    const char* field) {
  Matrix6d S = Matrix6d::Zero();
  if (v.empty()) return S;  // the record has none: the hand-eye term is 0
  if (v.size() != 36) {
    return absl::FailedPreconditionError(
        absl::StrCat("hand-eye record: ", field, " has ", v.size(),
                     " values, not 36"));
  }
  for (int i = 0; i < 36; ++i) S(i / 6, i % 6) = v[i];
  return S;
}

// A point set's points by hole name, in world.
absl::StatusOr<std::map<std::string, Eigen::Vector3d>> PointsByName(
    const v1::PointSet& set) {
  std::map<std::string, Eigen::Vector3d> points;
  for (const v1::MeasuredPoint& p : set.points_world()) {
    absl::StatusOr<Eigen::Vector3d> v =
        geometry::FromProto(p.position(), "position");
    if (!v.ok()) return v.status();
    points[p.name()] = *v;
  }
  return points;
}

std::string Side(v1::StepKind kind) {
  return kind == v1::STEP_KIND_MEASURE_WORKPIECE ? "workpiece" : "mount";
}

}  // namespace

struct JobRunner::Context {
  std::string job_id;
  v1::JobSpec spec;
  v1::RobotState start;
  std::string hand_eye_id;
  v1::HandEyeCalibration hand_eye;
  std::string probe_id;
  v1::PointSet workpiece, mount;
  v1::RegisterPointSetsResponse registration;
  v1::TargetPose target;
  v1::ApproachPlan plan;
  // The sensor's static readings at the hand-eye poses (payload
  // identification).
  std::vector<v1::StaticWrenchSample> payload_samples;
  // Of the running step.
  std::string message;
  std::vector<std::string> produced;
};

JobRunner::JobRunner(const CoordinatorOptions& options, JobStore& store,
                     CellServices& cell, service_kit::Metrics* metrics)
    : options_(options), store_(store), cell_(cell) {
  if (metrics != nullptr) {
    jobs_total_ = metrics->AddCounter(
        "jobs_total", "Jobs ended, by result (succeeded, failed, aborted).");
    step_seconds_ = metrics->AddHistogram(
        "step_duration_seconds", "Duration of job steps, by step.",
        {1, 2, 5, 10, 20, 30, 60, 120, 300, 600});
    current_state_ = metrics
                         ->AddGauge("current_job_state",
                                    "State of the job running now (JobState "
                                    "number; 0 = none running).")
                         .With({});
    for (const char* r : {"succeeded", "failed", "aborted"}) {
      jobs_total_->With({{"result", r}});
    }
  }
}

JobRunner::~JobRunner() { Shutdown(); }

absl::StatusOr<std::vector<v1::Job>> JobRunner::Recover() {
  absl::StatusOr<std::vector<v1::Job>> jobs =
      store_.InterruptUnfinished(absl::Now());
  if (!jobs.ok()) return jobs.status();
  if (!jobs->empty()) {
    StopRobot(absl::StrCat("coordinator restarted: job ", jobs->front().id(),
                           " was interrupted"));
    for (const v1::Job& job : *jobs) {
      if (jobs_total_) jobs_total_->With({{"result", "failed"}}).Increment();
      WriteReport(job);
    }
  }
  return jobs;
}

uint64_t JobRunner::generation() const {
  absl::MutexLock lock(&mu_);
  return generation_;
}

uint64_t JobRunner::WaitForChange(uint64_t seen, absl::Duration timeout) const {
  absl::MutexLock lock(&mu_);
  auto changed = [this, seen]() ABSL_SHARED_LOCKS_REQUIRED(mu_) {
    return generation_ != seen || shutdown_;
  };
  mu_.AwaitWithTimeout(absl::Condition(&changed), timeout);
  return generation_;
}

absl::StatusOr<v1::Job> JobRunner::Get(const std::string& job_id) const {
  {
    absl::MutexLock lock(&mu_);
    if (active_ && active_->id() == job_id) return *active_;
  }
  return store_.Get(job_id);
}

std::string JobRunner::StopRobot(const std::string& why) {
  absl::StatusOr<v1::StopResponse> stopped = cell_.Stop(why);
  if (!stopped.ok()) {
    return absl::StrCat("motion Stop failed: ", stopped.status().message());
  }
  return "robot stopped";
}

void JobRunner::WriteReport(const v1::Job& job) {
  if (options_.report_dir().empty()) return;
  absl::StatusOr<std::string> path =
      WriteJobReport(store_, job, options_.report_dir());
  if (!path.ok()) {
    spdlog::warn("job {}: report not written: {}", job.id(),
                 std::string(path.status().message()));
    return;
  }
  spdlog::info("job {} {}: report {}", job.id(), StateName(job.state()), *path);
}

void JobRunner::Finished(const v1::Job& job) {
  WriteReport(job);
  if (current_state_) current_state_->Set(0);
  if (!jobs_total_) return;
  const char* result = job.state() == v1::JOB_STATE_SUCCEEDED ? "succeeded"
                       : job.state() == v1::JOB_STATE_ABORTED ? "aborted"
                                                              : "failed";
  jobs_total_->With({{"result", result}}).Increment();
}

absl::Status JobRunner::ApplyLocked(const Transition& transition) {
  v1::Job job = *active_;
  JobMachine machine(&job);
  absl::StatusOr<v1::JobEvent> event = transition(machine, job, absl::Now());
  if (!event.ok()) return event.status();
  absl::StatusOr<std::vector<v1::JobEvent>> stored =
      store_.Commit(job, {*std::move(event)});
  if (!stored.ok()) return stored.status();
  active_ = std::move(job);
  ++generation_;
  if (current_state_) current_state_->Set(active_->state());
  if (IsFinal(active_->state())) Finished(*active_);
  return absl::OkStatus();
}

absl::Status JobRunner::Apply(const Transition& transition,
                              bool even_at_shutdown) {
  absl::MutexLock lock(&mu_);
  if (!active_ || IsFinal(active_->state())) {
    return absl::CancelledError("the job has ended");
  }
  if (shutdown_ && !even_at_shutdown) {
    return absl::CancelledError("the coordinator is shutting down");
  }
  return ApplyLocked(transition);
}

absl::Status JobRunner::Note(const std::string& message) {
  return Apply([&](JobMachine& m, v1::Job&, absl::Time now) {
    return m.Note(message, now);
  });
}

absl::Status JobRunner::Record(const std::string& name,
                               const google::protobuf::Message& message) {
  std::string id;
  {
    absl::MutexLock lock(&mu_);
    id = active_->id();
  }
  return store_.PutRecord(id, name, message.SerializeAsString());
}

absl::Status JobRunner::AskOperator(const std::string& prompt) {
  if (absl::Status s = Apply([&](JobMachine& m, v1::Job&, absl::Time now) {
        return m.WaitForOperator(prompt, now);
      });
      !s.ok()) {
    return s;
  }
  absl::MutexLock lock(&mu_);
  auto answered = [this]() ABSL_SHARED_LOCKS_REQUIRED(mu_) {
    return shutdown_ || !active_ ||
           active_->state() != v1::JOB_STATE_WAITING_FOR_OPERATOR;
  };
  mu_.Await(absl::Condition(&answered));
  if (active_ && active_->state() == v1::JOB_STATE_RUNNING && !shutdown_) {
    return absl::OkStatus();
  }
  return absl::CancelledError("the operator step was not confirmed");
}

absl::StatusOr<v1::Job> JobRunner::Start(const std::string& job_id) {
  absl::MutexLock start(&start_mu_);
  {
    absl::MutexLock lock(&mu_);
    if (shutdown_) {
      return absl::UnavailableError("the coordinator is shutting down");
    }
    if (active_ && !IsFinal(active_->state())) {
      JobMachine m(&*active_);
      return absl::FailedPreconditionError(absl::StrCat(
          "job ", active_->id(), " is ", StateName(active_->state()),
          " (step ", StepName(m.current_step()),
          "): one job moves the robot at a time; wait for it to end or "
          "AbortJob it"));
    }
  }
  if (worker_.joinable()) worker_.join();  // its job has ended
  absl::StatusOr<v1::Job> job = store_.Get(job_id);
  if (!job.ok()) return job.status();
  if (job->state() != v1::JOB_STATE_CREATED) {
    return absl::FailedPreconditionError(
        absl::StrCat("job_id: job ", job_id, " is ", StateName(job->state()),
                     "; only a CREATED job starts (CreateJob a new one)"));
  }
  cell_.ResumeCalls();
  {
    absl::MutexLock lock(&mu_);
    aborting_ = false;
    active_ = *job;
    if (absl::Status s = ApplyLocked([](JobMachine& m, v1::Job&, absl::Time now) {
          return m.Start(now);
        });
        !s.ok()) {
      active_.reset();
      return s;
    }
    job = *active_;
  }
  worker_ = std::thread(&JobRunner::Run, this, job_id);
  return job;
}

absl::StatusOr<v1::Job> JobRunner::Abort(const std::string& job_id,
                                         const std::string& reason) {
  bool running = false;
  {
    absl::MutexLock lock(&mu_);
    running = active_ && active_->id() == job_id && !IsFinal(active_->state());
  }
  if (!running) {
    absl::StatusOr<v1::Job> job = store_.Get(job_id);
    if (!job.ok()) return job.status();
    if (job->state() != v1::JOB_STATE_CREATED) {
      return absl::FailedPreconditionError(
          absl::StrCat("job_id: job ", job_id, " is ", StateName(job->state()),
                       "; nothing to abort"));
    }
    JobMachine m(&*job);
    absl::StatusOr<v1::JobEvent> e = m.Abort(reason, absl::Now());
    if (!e.ok()) return e.status();
    if (auto s = store_.Commit(*job, {*e}); !s.ok()) return s.status();
    WriteReport(*job);
    return job;
  }
  {
    absl::MutexLock lock(&mu_);
    aborting_ = true;
  }
  // Nothing but Stop reaches the robot from here on.
  cell_.CancelCalls();
  const std::string stopped = StopRobot(absl::StrCat(
      "AbortJob ", job_id, reason.empty() ? "" : ": ", reason));
  absl::MutexLock lock(&mu_);
  if (active_ && active_->id() == job_id && !IsFinal(active_->state())) {
    const std::string why = absl::StrCat(reason, reason.empty() ? "" : "; ",
                                         stopped);
    if (absl::Status s = ApplyLocked([&](JobMachine& m, v1::Job&, absl::Time now) {
          return m.Abort(why, now);
        });
        !s.ok()) {
      return s;
    }
  }
  return *active_;
}

absl::StatusOr<v1::Job> JobRunner::Confirm(
    const v1::ConfirmOperatorStepRequest& request) {
  v1::Job job;
  {
    absl::MutexLock lock(&mu_);
    if (!active_ || active_->id() != request.job_id()) {
      absl::StatusOr<v1::Job> stored = store_.Get(request.job_id());
      if (!stored.ok()) return stored.status();
      return absl::FailedPreconditionError(absl::StrCat(
          "job ", request.job_id(), " is ", StateName(stored->state()),
          ", not waiting for the operator (step ", StepName(request.step()),
          ")"));
    }
    if (absl::Status s = ApplyLocked([&](JobMachine& m, v1::Job&, absl::Time now) {
          return m.Confirm(request.step(), request.confirmed(), request.note(),
                           now);
        });
        !s.ok()) {
      return s;
    }
    job = *active_;
  }
  if (!request.confirmed()) cell_.CancelCalls();  // end a measurement
  return job;
}

void JobRunner::Shutdown() {
  {
    absl::MutexLock lock(&mu_);
    if (shutdown_) return;
    shutdown_ = true;
  }
  cell_.CancelCalls();
  absl::MutexLock start(&start_mu_);
  if (worker_.joinable()) worker_.join();
}

void JobRunner::Run(std::string job_id) {
  Context ctx;
  ctx.job_id = job_id;
  {
    absl::MutexLock lock(&mu_);
    ctx.spec = active_->spec();
  }
  for (v1::StepKind kind : StepOrder()) {
    absl::Status s = Apply([kind](JobMachine& m, v1::Job&, absl::Time now) {
      return m.BeginStep(kind, now);
    });
    const absl::Time started = absl::Now();
    ctx.message.clear();
    ctx.produced.clear();
    if (s.ok()) s = RunStep(kind, ctx);
    if (s.ok()) {
      s = Apply([&](JobMachine& m, v1::Job&, absl::Time now) {
        return m.FinishStep(ctx.message, ctx.produced, now);
      });
    }
    if (step_seconds_) {
      step_seconds_->With({{"step", StepName(kind)}})
          .Observe(absl::ToDoubleSeconds(absl::Now() - started));
    }
    if (s.ok()) continue;
    // The step failed, or the job was aborted or declined, or we shut down.
    bool shutting_down = false;
    {
      absl::MutexLock lock(&mu_);
      if (aborting_) return;  // AbortJob stops the robot and ends the job
      shutting_down = shutdown_;
    }
    const std::string stopped =
        StopRobot(absl::StrCat("job ", job_id, ": ", StepName(kind), " ended"));
    (void)Apply(
        [&](JobMachine& m, v1::Job&, absl::Time now) {
          return shutting_down ? m.Interrupt(now)
                               : m.FailStep(absl::StrCat(s.message(), "; ",
                                                         stopped),
                                            now);
        },
        /*even_at_shutdown=*/true);
    return;
  }
}

absl::Status JobRunner::RunStep(v1::StepKind kind, Context& ctx) {
  switch (kind) {
    case v1::STEP_KIND_CHECK_TRACKER:
      return CheckTracker(ctx);
    case v1::STEP_KIND_HAND_EYE:
      return HandEye(ctx);
    case v1::STEP_KIND_PROBE_CALIBRATION:
      return ProbeCalibration(ctx);
    case v1::STEP_KIND_MEASURE_WORKPIECE:
    case v1::STEP_KIND_MEASURE_MOUNT:
      return Measure(kind, ctx);
    case v1::STEP_KIND_COMPUTE_TARGET:
      return ComputeTarget(ctx);
    case v1::STEP_KIND_PLAN:
      return Plan(ctx);
    case v1::STEP_KIND_APPROACH:
      return Approach(ctx);
    case v1::STEP_KIND_INSERT:
      return Insert(ctx);
    case v1::STEP_KIND_FASTEN:
      return Fasten(ctx);
    default:
      return absl::InternalError(absl::StrCat("no step ", StepName(kind)));
  }
}

absl::StatusOr<v1::GetPoseResponse> JobRunner::EeBodyPose() {
  v1::GetPoseRequest request = options_.pose();
  request.set_body(options_.ee_body());
  return cell_.GetPose(request);
}

absl::Status JobRunner::CheckTracker(Context& ctx) {
  absl::StatusOr<v1::TrackingStatus> status = cell_.TrackingStatus();
  if (!status.ok()) return status.status();
  if (!status->connected()) {
    return absl::FailedPreconditionError(absl::StrFormat(
        "tracking receives no frames from the tracker (last frame %.1f s "
        "ago)", status->last_frame_age_s()));
  }
  if (status->frame_rate_hz() < options_.min_frame_rate_hz()) {
    return absl::FailedPreconditionError(absl::StrFormat(
        "tracker frame rate %.1f Hz is below min_frame_rate_hz %.1f Hz",
        status->frame_rate_hz(), options_.min_frame_rate_hz()));
  }
  absl::StatusOr<v1::ListRigidBodiesResponse> bodies = cell_.ListRigidBodies();
  if (!bodies.ok()) return bodies.status();
  std::map<std::string, bool> tracked;
  for (const v1::RigidBodyState& b : bodies->bodies()) {
    tracked[b.definition().name()] = b.tracked();
  }
  for (const std::string& name : {options_.ee_body(), options_.probe_body()}) {
    if (tracked.count(name) == 0) {
      return absl::FailedPreconditionError(absl::StrCat(
          "tracking has no rigid body \"", name,
          "\" (coordinator option ee_body / probe_body); define it first"));
    }
  }
  if (!tracked[options_.ee_body()]) {
    return absl::FailedPreconditionError(absl::StrCat(
        "the tracker does not see \"", options_.ee_body(),
        "\" (the markers on the robot flange); clear the cameras' view"));
  }
  absl::StatusOr<v1::GetPoseResponse> pose = EeBodyPose();
  if (!pose.ok()) return pose.status();
  const double marker_error = pose->stability().mean_marker_error_m();
  if (marker_error > options_.max_marker_error_m()) {
    return absl::FailedPreconditionError(absl::StrFormat(
        "mean marker error of %s is %.2f mm, above max_marker_error_m %.2f "
        "mm; recalibrate the cameras", options_.ee_body(), Mm(marker_error),
        Mm(options_.max_marker_error_m())));
  }
  ctx.message = absl::StrFormat(
      "tracker %.0f Hz, %s tracked, marker error %.3f mm",
      status->frame_rate_hz(), options_.ee_body(), Mm(marker_error));
  return absl::OkStatus();
}

absl::StatusOr<v1::RobotState> JobRunner::RobotState() {
  absl::StatusOr<v1::RobotState> state = cell_.GetState();
  if (!state.ok()) return state.status();
  if (state->mode() == v1::MOTION_MODE_DISCONNECTED) {
    const double age = state->rsi().last_telegram_age_s();
    return absl::FailedPreconditionError(absl::StrCat(
        "motion has no RSI link to the robot (mode DISCONNECTED, ",
        age < 0 ? std::string("no telegram yet")
                : absl::StrFormat("last telegram %.1f s ago", age),
        ", answering on ", state->rsi().listen_address(),
        "): start the RSI program on the robot controller"));
  }
  return state;
}

absl::StatusOr<v1::HandEyeSample> JobRunner::SampleHere(Context& ctx) {
  absl::StatusOr<v1::GetPoseResponse> pose = EeBodyPose();
  if (!pose.ok()) return pose.status();
  absl::StatusOr<v1::RobotState> state = RobotState();
  if (!state.ok()) return state.status();
  v1::HandEyeSample sample;
  *sample.mutable_x_base_tool() = state->x_base_tool();
  *sample.mutable_x_world_eebody() = pose->x_world_body();
  // The robot holds still with the workpiece: a static F/T reading for
  // the payload, the sensor's orientation from the same state.
  v1::GetWrenchRequest wrench_request;
  wrench_request.mutable_window()->set_nanos(200'000'000);
  absl::StatusOr<v1::GetWrenchResponse> wrench = cell_.GetWrench(wrench_request);
  if (!wrench.ok()) return wrench.status();
  if (wrench->mean().status_word() != 0) {
    return absl::FailedPreconditionError(absl::StrFormat(
        "the F/T sensor reports status 0x%08x at this hand-eye pose (0x10000: "
        "saturated): something touches the workpiece or the sensor is "
        "faulty; clear the cell and check the sensor before running again",
        wrench->mean().status_word()));
  }
  auto X_base_tool = geometry::FromProto(state->x_base_tool(), "X_base_tool");
  auto X_flange_tool =
      geometry::FromProto(state->x_flange_tool(), "X_flange_tool");
  auto X_flange_sensor =
      geometry::FromProto(state->x_flange_sensor(), "X_flange_sensor");
  for (const absl::Status& s : {X_base_tool.status(), X_flange_tool.status(),
                                X_flange_sensor.status()}) {
    if (!s.ok()) {
      return absl::FailedPreconditionError(
          absl::StrCat("motion's state: ", s.message()));
    }
  }
  v1::StaticWrenchSample& still = ctx.payload_samples.emplace_back();
  *still.mutable_r_gravity_sensor() = geometry::ToProto(
      SensorOrientationInBase(*X_base_tool, *X_flange_tool, *X_flange_sensor));
  *still.mutable_f_sensor() = wrench->mean().f_sensor();
  return sample;
}

absl::StatusOr<std::vector<v1::HandEyeSample>> JobRunner::SampleHandEyePoses(
    const v1::GenerateHandEyePosesResponse& poses, Context& ctx) {
  std::vector<v1::HandEyeSample> samples;
  for (int i = 0; i < poses.joints_size(); ++i) {
    if (auto s = Note(absl::StrFormat("hand-eye pose %d of %d", i + 1,
                                      poses.joints_size()));
        !s.ok()) {
      return s;
    }
    v1::MoveJointsRequest move;
    *move.mutable_target() = poses.joints(i);
    move.set_speed_fraction(options_.move_speed_fraction());
    if (auto moved = cell_.MoveJoints(move); !moved.ok()) {
      return moved.status();
    }
    absl::StatusOr<v1::HandEyeSample> sample = SampleHere(ctx);
    if (!sample.ok()) return sample.status();
    samples.push_back(*std::move(sample));
  }
  v1::MoveJointsRequest back;
  *back.mutable_target() = ctx.start.joints();
  back.set_speed_fraction(options_.move_speed_fraction());
  if (auto moved = cell_.MoveJoints(back); !moved.ok()) return moved.status();
  return samples;
}

absl::Status JobRunner::HandEye(Context& ctx) {
  absl::StatusOr<v1::RobotState> state = RobotState();
  if (!state.ok()) return state.status();
  ctx.start = *state;
  ctx.payload_samples.clear();
  v1::GenerateHandEyePosesRequest generate = options_.hand_eye_poses();
  // Around the start backed off against the insertion axis: the poses
  // swing the workpiece by tens of centimetres, the pins are in front.
  auto X_start = geometry::FromProto(state->x_base_tool(), "X_base_tool");
  if (!X_start.ok()) return X_start.status();
  absl::StatusOr<Eigen::Vector3d> axis = InsertionAxis();
  if (!axis.ok()) return axis.status();
  Eigen::Isometry3d X_nominal = *X_start;
  X_nominal.translate(-options_.hand_eye_backoff_m() * *axis);
  *generate.mutable_x_base_tool_nominal() =
      geometry::ToProto(X_nominal, "base", "tool");
  if (ctx.spec.reuse_hand_eye()) {
    v1::GetCalibrationRequest active;
    active.set_kind(v1::CALIBRATION_KIND_HAND_EYE);
    absl::StatusOr<v1::GetCalibrationResponse> record =
        cell_.GetCalibration(active);
    if (!record.ok()) return record.status();
    ctx.hand_eye_id = record->record().id();
    generate.set_count(options_.verify_pose_count());
    absl::StatusOr<v1::GenerateHandEyePosesResponse> poses =
        cell_.GenerateHandEyePoses(generate);
    if (!poses.ok()) return poses.status();
    absl::StatusOr<std::vector<v1::HandEyeSample>> samples =
        SampleHandEyePoses(*poses, ctx);
    if (!samples.ok()) return samples.status();
    v1::VerifyHandEyeRequest verify;
    verify.set_calibration_id(ctx.hand_eye_id);
    for (const auto& s : *samples) *verify.add_samples() = s;
    verify.set_max_translation_error_m(options_.verify_max_translation_error_m());
    verify.set_max_rotation_error_rad(options_.verify_max_rotation_error_rad());
    absl::StatusOr<v1::VerifyHandEyeResponse> verified =
        cell_.VerifyHandEye(verify);
    if (!verified.ok()) return verified.status();
    if (auto s = Record("hand_eye_verify", *verified); !s.ok()) return s;
    const std::string figures = absl::StrFormat(
        "translation rms %.2f mm, rotation rms %.2f mrad over %d poses",
        Mm(verified->translation_rms_m()), verified->rotation_rms_rad() * 1e3,
        samples->size());
    if (!verified->passed()) {
      return absl::FailedPreconditionError(absl::StrCat(
          "the active hand-eye record ", ctx.hand_eye_id,
          " no longer holds: ", figures,
          "; run the job with reuse_hand_eye false to calibrate again"));
    }
    ctx.message = absl::StrCat("reused ", ctx.hand_eye_id, ", verified: ",
                               figures);
  } else {
    absl::StatusOr<v1::GenerateHandEyePosesResponse> poses =
        cell_.GenerateHandEyePoses(generate);
    if (!poses.ok()) return poses.status();
    absl::StatusOr<std::vector<v1::HandEyeSample>> samples =
        SampleHandEyePoses(*poses, ctx);
    if (!samples.ok()) return samples.status();
    v1::SolveHandEyeRequest solve;
    for (const auto& s : *samples) *solve.add_samples() = s;
    *solve.mutable_noise() = options_.hand_eye_noise();
    solve.set_store(true);
    solve.set_activate(true);
    solve.set_created_by(ctx.job_id);
    solve.set_note(absl::StrCat("job ", ctx.job_id, " HAND_EYE"));
    absl::StatusOr<v1::SolveHandEyeResponse> solved = cell_.SolveHandEye(solve);
    if (!solved.ok()) return solved.status();
    if (auto s = Record("hand_eye", *solved); !s.ok()) return s;
    ctx.hand_eye_id = solved->record().id();
    ctx.message = absl::StrFormat(
        "%s from %d poses: translation rms %.2f mm, rotation rms %.2f mrad",
        ctx.hand_eye_id, samples->size(),
        Mm(solved->result().translation_rms_m()),
        solved->result().rotation_rms_rad() * 1e3);
  }
  v1::GetCalibrationRequest get;
  get.set_id(ctx.hand_eye_id);
  absl::StatusOr<v1::GetCalibrationResponse> record = cell_.GetCalibration(get);
  if (!record.ok()) return record.status();
  ctx.hand_eye = record->record().hand_eye();
  if (auto s = Record("hand_eye_record", record->record()); !s.ok()) return s;
  ctx.produced = {ctx.hand_eye_id};
  if (ctx.spec.reuse_hand_eye()) {
    // The few verification poses may not turn the sensor enough for a fit:
    // the payload model sensor holds stays, if it has one.
    absl::StatusOr<v1::PayloadModel> held = cell_.GetPayload();
    if (held.ok()) {
      absl::StrAppend(&ctx.message,
                      absl::StrFormat("; payload %.2f kg (the model sensor "
                                      "holds)",
                                      held->mass_kg()));
      return absl::OkStatus();
    }
    if (held.status().code() != absl::StatusCode::kNotFound) {
      return held.status();
    }
  }
  return IdentifyPayload(ctx);
}

absl::Status JobRunner::IdentifyPayload(Context& ctx) {
  v1::IdentifyPayloadRequest request;
  for (const v1::StaticWrenchSample& s : ctx.payload_samples) {
    *request.add_samples() = s;
  }
  request.set_apply(true);
  if (auto s = Record("payload_samples", request); !s.ok()) return s;
  absl::StatusOr<v1::IdentifyPayloadResponse> identified =
      cell_.IdentifyPayload(request);
  if (!identified.ok()) {
    return absl::Status(
        identified.status().code(),
        absl::StrCat("payload identification from the ",
                     ctx.payload_samples.size(), " hand-eye poses: ",
                     identified.status().message()));
  }
  if (auto s = Record("payload", *identified); !s.ok()) return s;
  const v1::PayloadModel& payload = identified->payload();
  const v1::Vector3& com = payload.p_sensor_com();
  absl::StrAppend(
      &ctx.message,
      absl::StrFormat("; payload %.2f kg, centre of mass (%.0f, %.0f, %.0f) mm "
                      "in sensor, rms %.2f N / %.3f N·m",
                      payload.mass_kg(), Mm(com.x()), Mm(com.y()), Mm(com.z()),
                      payload.force_rms_n(), payload.torque_rms_nm()));
  return absl::OkStatus();
}

absl::Status JobRunner::ProbeCalibration(Context& ctx) {
  if (ctx.spec.reuse_probe_calibration()) {
    v1::GetCalibrationRequest active;
    active.set_kind(v1::CALIBRATION_KIND_PROBE_TIP);
    absl::StatusOr<v1::GetCalibrationResponse> record =
        cell_.GetCalibration(active);
    if (!record.ok()) return record.status();
    if (record->record().probe_tip().probe_body() != options_.probe_body()) {
      return absl::FailedPreconditionError(absl::StrCat(
          "the active probe tip record ", record->record().id(), " is of \"",
          record->record().probe_tip().probe_body(), "\", not of \"",
          options_.probe_body(), "\"; calibrate the probe"));
    }
    ctx.probe_id = record->record().id();
    if (auto s = Record("probe_tip_record", record->record()); !s.ok()) return s;
    ctx.message = absl::StrCat("reused ", ctx.probe_id);
  } else {
    if (auto s = AskOperator(
            "put the probe tip into a divot and pivot the probe about its tip; "
            "confirm to start recording, keep pivoting until the step ends");
        !s.ok()) {
      return s;
    }
    v1::CalibrateProbeRequest request = options_.probe_calibration();
    request.set_probe_body(options_.probe_body());
    request.mutable_solver()->set_store(true);
    request.mutable_solver()->set_activate(true);
    request.mutable_solver()->set_created_by(ctx.job_id);
    absl::StatusOr<v1::SolvePivotResponse> solved = cell_.CalibrateProbe(request);
    if (!solved.ok()) return solved.status();
    if (auto s = Record("probe_tip", *solved); !s.ok()) return s;
    ctx.probe_id = solved->record().id();
    ctx.message = absl::StrFormat("%s: residual sigma %.3f mm", ctx.probe_id,
                                  Mm(solved->residual_sigma_m()));
  }
  ctx.produced = {ctx.probe_id};
  return absl::OkStatus();
}

absl::Status JobRunner::Measure(v1::StepKind kind, Context& ctx) {
  const std::string side = Side(kind);
  v1::MeasurePointSetRequest request;
  request.set_set_name(absl::StrCat(ctx.job_id, "-", side));
  for (const std::string& h : ctx.spec.hole_names()) request.add_point_names(h);
  request.set_probe_body(options_.probe_body());
  request.set_probe_calibration_id(ctx.probe_id);
  *request.mutable_dwell() = options_.dwell();
  if (kind == v1::STEP_KIND_MEASURE_WORKPIECE) {
    request.set_relative_to_body(options_.ee_body());
  }
  int prompts = 0;
  absl::Status event_status;
  auto on_event = [&](const v1::MeasurePointSetEvent& e) {
    if (!event_status.ok()) return;
    if (e.has_prompt()) {
      const std::string hole = prompts < ctx.spec.hole_names_size()
                                   ? ctx.spec.hole_names(prompts)
                                   : e.prompt();
      ++prompts;
      event_status = Apply([&](JobMachine& m, v1::Job&, absl::Time now) {
        return m.WaitForOperator(
            absl::StrCat("put the probe tip into the ", side, " hole \"",
                         hole, "\" and hold it still"),
            now);
      });
    } else if (e.has_point()) {
      const v1::MeasuredPoint& p = e.point().point_world();
      const std::string text = absl::StrFormat(
          "%s %s: (%.2f, %.2f, %.2f) mm in world, noise %.3f mm", side,
          p.name(), Mm(p.position().x()), Mm(p.position().y()),
          Mm(p.position().z()), Mm(e.point().noise_m()));
      event_status = Apply([&](JobMachine& m, v1::Job& job, absl::Time now) {
        if (job.state() == v1::JOB_STATE_WAITING_FOR_OPERATOR) {
          return m.Confirm(kind, true, text, now);
        }
        return m.Note(text, now);
      });
    }
  };
  absl::StatusOr<v1::PointSet> set = cell_.MeasurePointSet(request, on_event);
  if (!event_status.ok()) return event_status;
  if (!set.ok()) return set.status();
  // The job may still wait if metrology ended without the last point.
  if (auto s = Apply([&](JobMachine& m, v1::Job& job, absl::Time now) {
        if (job.state() == v1::JOB_STATE_WAITING_FOR_OPERATOR) {
          return m.Confirm(kind, true, "measured", now);
        }
        return m.Note(absl::StrCat(set->name(), " stored"), now);
      });
      !s.ok()) {
    return s;
  }
  if (auto s = Record(side + "_points", *set); !s.ok()) return s;
  (kind == v1::STEP_KIND_MEASURE_WORKPIECE ? ctx.workpiece : ctx.mount) = *set;
  ctx.produced = {set->name()};
  ctx.message = absl::StrFormat("%d %s holes measured into point set %s",
                                set->points_world_size(), side, set->name());
  return absl::OkStatus();
}

absl::Status JobRunner::ComputeTarget(Context& ctx) {
  v1::RegisterPointSetsRequest reg;
  *reg.mutable_workpiece_points() = ctx.workpiece.points_world();
  *reg.mutable_mount_points() = ctx.mount.points_world();
  reg.set_method(options_.registration_method());
  absl::StatusOr<v1::RegisterPointSetsResponse> registration =
      cell_.RegisterPointSets(reg);
  if (!registration.ok()) return registration.status();
  ctx.registration = *registration;
  if (auto s = Record("registration", *registration); !s.ok()) return s;

  absl::StatusOr<v1::GetPoseResponse> pose = EeBodyPose();
  if (!pose.ok()) return pose.status();
  absl::StatusOr<v1::RobotState> state = RobotState();
  if (!state.ok()) return state.status();
  v1::ComputeTargetPoseRequest target_request;
  *target_request.mutable_workpiece_to_mount() =
      registration->workpiece_to_mount();
  *target_request.mutable_x_world_eebody() = pose->x_world_body();
  target_request.set_hand_eye_calibration_id(ctx.hand_eye_id);
  *target_request.mutable_current_joints() = state->joints();
  absl::StatusOr<v1::TargetPose> target = cell_.ComputeTargetPose(target_request);
  if (!target.ok()) return target.status();
  ctx.target = *target;
  if (auto s = Record("target", *target); !s.ok()) return s;
  if (!target->reachable()) {
    return absl::FailedPreconditionError(absl::StrCat(
        "the target pose is not reachable: ", target->unreachable_reason()));
  }

  // Go/no-go before any contact.
  GoNoGoInput in;
  std::map<std::string, Eigen::Vector3d> errors;
  for (const v1::HoleMatchError& e : registration->errors()) {
    absl::StatusOr<Eigen::Vector3d> v = geometry::FromProto(e.error(), "error");
    if (!v.ok()) return v.status();
    errors[e.name()] = *v;
  }
  absl::StatusOr<std::map<std::string, Eigen::Vector3d>> mount =
      PointsByName(ctx.mount);
  if (!mount.ok()) return mount.status();
  for (const std::string& pin : ctx.spec.pin_holes()) {
    if (mount->count(pin) == 0 || errors.count(pin) == 0) {
      return absl::FailedPreconditionError(absl::StrCat(
          "pin hole \"", pin, "\" has no measured point or matching error"));
    }
    in.pins.push_back({pin, mount->at(pin), errors[pin]});
  }
  in.registration_rms_m = registration->rms_3d_m();
  auto X_world_base = geometry::FromProto(ctx.hand_eye.x_world_base(),
                                          "X_world_base");
  auto X_tool_eebody = geometry::FromProto(ctx.hand_eye.x_tool_eebody(),
                                           "X_tool_eebody");
  auto X_base_tool = geometry::FromProto(target->x_base_tool_target(),
                                         "X_base_tool_target");
  auto S_base = Covariance(ctx.hand_eye.x_world_base_covariance(),
                           "X_world_base_covariance");
  auto S_tool = Covariance(ctx.hand_eye.x_tool_eebody_covariance(),
                           "X_tool_eebody_covariance");
  for (const absl::Status& s :
       {X_world_base.status(), X_tool_eebody.status(), X_base_tool.status(),
        S_base.status(), S_tool.status()}) {
    if (!s.ok()) return s;
  }
  in.X_world_base = *X_world_base;
  in.X_tool_eebody = *X_tool_eebody;
  in.X_base_tool_target = *X_base_tool;
  in.covariance_world_base = *S_base;
  in.covariance_tool_eebody = *S_tool;
  absl::StatusOr<Eigen::Vector3d> axis = InsertionAxis();
  if (!axis.ok()) return axis.status();
  in.insertion_axis_tool = *axis;
  GoNoGoLimits limits;
  limits.capture_radius_m = options_.capture_radius_m();
  limits.margin_m = options_.go_margin_m();
  limits.k_sigma = options_.go_k_sigma();
  limits.max_registration_rms_m = ctx.spec.max_registration_rms_m();
  absl::StatusOr<GoNoGoResult> go = EvaluateGoNoGo(in, limits);
  if (!go.ok()) return go.status();
  std::vector<std::string> lines = {go->reason};
  for (const PinPrediction& p : go->pins) {
    lines.push_back(absl::StrFormat(
        "%s: registration %.3f mm, hand-eye sigma %.3f mm, predicted %.3f mm",
        p.hole, Mm(p.registration_lateral_m), Mm(p.hand_eye_sigma_m),
        Mm(p.predicted_m)));
  }
  if (auto s = store_.PutRecord(ctx.job_id, "go_no_go",
                                absl::StrJoin(lines, "\n"));
      !s.ok()) {
    return s;
  }
  if (!go->go) return absl::FailedPreconditionError(go->reason);
  ctx.message = absl::StrFormat(
      "registration rms %.2f mm, max %.2f mm; %s",
      Mm(registration->rms_3d_m()), Mm(registration->max_distance_m()),
      go->reason);
  return absl::OkStatus();
}

absl::Status JobRunner::Plan(Context& ctx) {
  absl::StatusOr<v1::RobotState> state = RobotState();
  if (!state.ok()) return state.status();
  v1::PlanApproachRequest request;
  *request.mutable_x_base_tool_current() = state->x_base_tool();
  *request.mutable_x_base_tool_target() = ctx.target.x_base_tool_target();
  *request.mutable_insertion_axis_tool() = options_.insertion_axis_tool();
  request.set_standoff_m(options_.standoff_m());
  *request.mutable_current_joints() = state->joints();
  request.set_speed_fraction(options_.plan_speed_fraction());
  absl::StatusOr<v1::ApproachPlan> plan = cell_.PlanApproach(request);
  if (!plan.ok()) return plan.status();
  ctx.plan = *plan;
  if (auto s = Record("plan", *plan); !s.ok()) return s;
  ctx.message = absl::StrFormat("%d waypoints, trajectory %.1f s",
                                plan->waypoints_size(), plan->duration_s());
  return absl::OkStatus();
}

absl::Status JobRunner::Approach(Context& ctx) {
  v1::ExecuteTrajectoryRequest run;
  *run.mutable_trajectory() = ctx.plan.trajectory();
  absl::StatusOr<v1::MoveResult> moved = cell_.ExecuteTrajectory(run);
  if (!moved.ok()) return moved.status();
  if (auto s = Note(absl::StrFormat("at stand-off after %.1f s",
                                    moved->duration_s()));
      !s.ok()) {
    return s;
  }
  v1::ApproachRequest request = options_.approach();
  *request.mutable_x_base_tool_target() = ctx.target.x_base_tool_target();
  request.set_hand_eye_calibration_id(ctx.hand_eye_id);
  request.set_contact_force_n(ctx.spec.contact_force_n());
  if (request.guidance_body().empty()) {
    request.set_guidance_body(options_.ee_body());
  }
  ApproachRecord record;
  absl::StatusOr<v1::ApproachEvent> last = cell_.Approach(
      request, [&](const v1::ApproachEvent& e) { *record.add_events() = e; });
  if (auto s = Record("approach", record); !s.ok()) return s;
  if (!last.ok()) return last.status();
  if (!last->contact()) {
    return absl::FailedPreconditionError(absl::StrFormat(
        "the approach ended without contact: %.1f mm to go, lateral error "
        "%.2f mm", Mm(last->remaining_m()), Mm(last->lateral_error_m())));
  }
  const auto norm = [](const v1::Vector3& v) {
    return std::hypot(v.x(), v.y(), v.z());
  };
  ctx.message = absl::StrFormat("contact, lateral error %.2f mm, |F| %.1f N",
                                Mm(last->lateral_error_m()),
                                norm(last->f_tool().force()));
  // Loads that stopped it before the pins' reach (motion held, let the
  // wrench settle and went on): each hold that began after a move.
  int holds = 0;
  double hold_force_n = 0, hold_remaining_m = 0;
  for (int i = 1; i < record.events_size(); ++i) {
    const v1::ApproachEvent& e = record.events(i);
    if (e.holding_load() && !record.events(i - 1).holding_load()) {
      ++holds;
      if (norm(e.f_tool().force()) > hold_force_n) {
        hold_force_n = norm(e.f_tool().force());
        hold_remaining_m = e.remaining_m();
      }
    }
  }
  if (holds > 0) {
    absl::StrAppendFormat(&ctx.message,
                          "; %d load(s) before the pins' reach waited out "
                          "(the largest %.1f N at %.1f mm to go)",
                          holds, hold_force_n, Mm(hold_remaining_m));
  }
  return absl::OkStatus();
}

absl::Status JobRunner::Insert(Context& ctx) {
  v1::InsertRequest request = options_.insert();
  *request.mutable_insertion_axis_tool() = options_.insertion_axis_tool();
  request.set_force_threshold_n(ctx.spec.force_threshold_n());
  request.set_torque_threshold_nm(ctx.spec.torque_threshold_nm());
  absl::StatusOr<InsertSetup> setup = SetUpInsert(ctx);
  if (!setup.ok()) return setup.status();
  request.set_seat_depth_m(setup->seat_depth_m);
  for (const Eigen::Vector3d& p : setup->guide_pins_tool) {
    *request.add_guide_pins_tool() = geometry::ToProto(p);
  }
  if (auto s = Note(absl::StrFormat(
          "inserting: seat depth %.1f mm, guide pins at %s in tool",
          Mm(setup->seat_depth_m),
          absl::StrJoin(setup->guide_pins_tool, ", ",
                        [](std::string* out, const Eigen::Vector3d& p) {
                          absl::StrAppendFormat(out, "(%.0f, %.0f) mm",
                                                Mm(p.x()), Mm(p.y()));
                        })));
      !s.ok()) {
    return s;
  }
  InsertRecord record;
  *record.mutable_request() = request;
  absl::StatusOr<v1::InsertEvent> last = cell_.Insert(
      request, [&](const v1::InsertEvent& e) { *record.add_events() = e; });
  if (auto s = Record("insert", record); !s.ok()) return s;
  if (!last.ok()) return last.status();
  if (auto s = Apply([&](JobMachine& m, v1::Job& job, absl::Time now) {
        *job.mutable_final_f_tool() = last->f_tool();
        job.set_seated(last->seated());
        return m.Note(absl::StrFormat("insert ended at depth %.1f mm, %s",
                                      Mm(last->depth_m()),
                                      last->seated() ? "seated" : "not seated"),
                      now);
      });
      !s.ok()) {
    return s;
  }
  if (!last->seated()) {
    return absl::FailedPreconditionError(absl::StrFormat(
        "not seated: the insertion ended at depth %.1f mm", Mm(last->depth_m())));
  }
  ctx.message = absl::StrFormat("seated at depth %.1f mm (%d samples)",
                                Mm(last->depth_m()), record.events_size());
  return absl::OkStatus();
}

absl::StatusOr<Eigen::Vector3d> JobRunner::InsertionAxis() const {
  if (!options_.has_insertion_axis_tool()) return Eigen::Vector3d::UnitZ();
  absl::StatusOr<Eigen::Vector3d> axis =
      geometry::FromProto(options_.insertion_axis_tool(), "insertion_axis_tool");
  if (!axis.ok()) return axis.status();
  if (!(axis->norm() > 0.5)) {
    return absl::InvalidArgumentError(
        "insertion_axis_tool: not a unit vector in tool");
  }
  return axis->normalized();
}

absl::StatusOr<InsertSetup> JobRunner::SetUpInsert(const Context& ctx) {
  absl::StatusOr<v1::RobotState> state = RobotState();
  if (!state.ok()) return state.status();
  auto X_world_base =
      geometry::FromProto(ctx.hand_eye.x_world_base(), "X_world_base");
  auto X_target =
      geometry::FromProto(ctx.target.x_base_tool_target(), "X_base_tool_target");
  auto X_contact = geometry::FromProto(state->x_base_tool(), "X_base_tool");
  for (const absl::Status& s :
       {X_world_base.status(), X_target.status(), X_contact.status()}) {
    if (!s.ok()) return s;
  }
  absl::StatusOr<Eigen::Vector3d> axis = InsertionAxis();
  if (!axis.ok()) return axis.status();
  absl::StatusOr<std::map<std::string, Eigen::Vector3d>> mount =
      PointsByName(ctx.mount);
  if (!mount.ok()) return mount.status();
  std::vector<Eigen::Vector3d> pins_world;
  for (const std::string& pin : ctx.spec.pin_holes()) {
    const auto it = mount->find(pin);
    if (it == mount->end()) {
      return absl::FailedPreconditionError(
          absl::StrCat("pin hole \"", pin, "\" has no measured point"));
    }
    pins_world.push_back(it->second);
  }
  return ComputeInsertSetup(*X_world_base, *X_target, *X_contact, *axis,
                            pins_world);
}

absl::Status JobRunner::Fasten(Context& ctx) {
  if (auto s = AskOperator(absl::StrCat(
          "replace the guide pins in ",
          absl::StrJoin(ctx.spec.pin_holes(), ", "),
          " by fasteners, tighten them, and confirm"));
      !s.ok()) {
    return s;
  }
  ctx.message = "fastened (operator confirmed)";
  return absl::OkStatus();
}

}  // namespace visforce::coordinator
