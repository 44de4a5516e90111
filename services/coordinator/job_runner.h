// The coordinator's worker: runs one job at a time on its own thread,
// step by step (libs/coordinator/job_machine.h), calling the other
// services through CellServices. Every transition is written to the job
// store before the worker acts on it; every measurement and result a step
// uses is stored as a record of the job ("hand_eye", "probe_tip",
// "workpiece_points", "mount_points", "registration", "target",
// "go_no_go", "plan", "approach", "insert"). When a job ends its report is
// written to options.report_dir (job_reports.h), if one is set.
//
// Faults: a failed call fails its step with the service's message (which
// names it), and the robot is stopped (motion Stop) before the job is
// marked FAILED. AbortJob refuses further calls, stops the robot, then
// marks the job ABORTED. Shutdown stops the robot and marks a running job
// interrupted; after a crash, Recover does that at the next start.
#ifndef VISFORCE_SERVICES_COORDINATOR_JOB_RUNNER_H_
#define VISFORCE_SERVICES_COORDINATOR_JOB_RUNNER_H_

#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/time.h"
#include "libs/coordinator/insert_setup.h"
#include "libs/coordinator/job_machine.h"
#include "libs/service_kit/metrics.h"
#include "services/coordinator/cell_services.h"
#include "services/coordinator/coordinator_options.pb.h"
#include "services/coordinator/job_store.h"
#include "visforce/v1/coordinator.pb.h"

namespace visforce::coordinator {

class JobRunner {
 public:
  // `metrics` may be null (no metrics).
  JobRunner(const CoordinatorOptions& options, JobStore& store,
            CellServices& cell, service_kit::Metrics* metrics);
  ~JobRunner();  // Shutdown()

  // At start-up: marks jobs left running by a crash as interrupted and, if
  // there were any, tells motion to stop. Returns the jobs marked.
  absl::StatusOr<std::vector<v1::Job>> Recover();

  // FAILED_PRECONDITION if another job is running or this one is not
  // CREATED; NOT_FOUND for an unknown id.
  absl::StatusOr<v1::Job> Start(const std::string& job_id);
  // Stops the robot first, then ends the job ABORTED. FAILED_PRECONDITION
  // for a finished job.
  absl::StatusOr<v1::Job> Abort(const std::string& job_id,
                                const std::string& reason);
  // FAILED_PRECONDITION unless the job waits for the operator at `step`.
  absl::StatusOr<v1::Job> Confirm(const v1::ConfirmOperatorStepRequest& request);
  // The job as stored (the running one as committed last).
  absl::StatusOr<v1::Job> Get(const std::string& job_id) const;

  // A counter bumped at every commit; WaitForChange returns once it
  // differs from `seen` or `timeout` passed, with its value.
  uint64_t generation() const;
  uint64_t WaitForChange(uint64_t seen, absl::Duration timeout) const;

  // Stops the worker (the robot is stopped, a running job interrupted).
  void Shutdown();

 private:
  // Gets the machine over a copy of the active job (and the copy, for the
  // result fields), and the time.
  using Transition = std::function<absl::StatusOr<v1::JobEvent>(
      JobMachine&, v1::Job&, absl::Time)>;
  struct Context;

  void Run(std::string job_id);
  absl::Status RunStep(v1::StepKind kind, Context& ctx);
  absl::Status CheckTracker(Context& ctx);
  absl::Status HandEye(Context& ctx);
  absl::Status ProbeCalibration(Context& ctx);
  absl::Status Measure(v1::StepKind kind, Context& ctx);
  absl::Status ComputeTarget(Context& ctx);
  absl::Status Plan(Context& ctx);
  absl::Status Approach(Context& ctx);
  absl::Status Insert(Context& ctx);
  absl::Status Fasten(Context& ctx);

  // Applies a transition to the active job and commits it (the job and its
  // event in one transaction). CANCELLED once the job was aborted, declined
  // or the runner shuts down.
  absl::Status Apply(const Transition& transition, bool even_at_shutdown = false);
  absl::Status ApplyLocked(const Transition& transition)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  absl::Status Note(const std::string& message);
  // WAITING_FOR_OPERATOR with `prompt` until ConfirmOperatorStep (OK),
  // a decline or an abort (CANCELLED).
  absl::Status AskOperator(const std::string& prompt);
  absl::Status Record(const std::string& name,
                      const google::protobuf::Message& message);
  // Collected samples for hand-eye solve/verify at `joints` targets.
  absl::StatusOr<std::vector<v1::HandEyeSample>> SampleHandEyePoses(
      const v1::GenerateHandEyePosesResponse& poses, Context& ctx);
  // One hand-eye sample here, and the sensor's static reading into
  // ctx.payload_samples.
  absl::StatusOr<v1::HandEyeSample> SampleHere(Context& ctx);
  // Motion's state with the robot's pose: FailedPrecondition while motion
  // has no RSI link (no pose to move from or sample).
  absl::StatusOr<v1::RobotState> RobotState();
  // IdentifyPayload (applied in sensor) from ctx.payload_samples.
  absl::Status IdentifyPayload(Context& ctx);
  // options' insertion_axis_tool (unit), +z by default.
  absl::StatusOr<Eigen::Vector3d> InsertionAxis() const;
  // Seat depth from the pose at contact, pins in tool.
  absl::StatusOr<InsertSetup> SetUpInsert(const Context& ctx);
  absl::StatusOr<v1::GetPoseResponse> EeBodyPose();
  void Finished(const v1::Job& job) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // The report of an ended job into report_dir (a failure is logged: the
  // job's record stays in the store and GetJobReport still builds it).
  void WriteReport(const v1::Job& job);
  std::string StopRobot(const std::string& why);

  const CoordinatorOptions options_;
  JobStore& store_;
  CellServices& cell_;

  mutable absl::Mutex mu_;
  std::optional<v1::Job> active_ ABSL_GUARDED_BY(mu_);
  bool shutdown_ ABSL_GUARDED_BY(mu_) = false;
  // AbortJob is stopping the robot: the worker leaves the job to it.
  bool aborting_ ABSL_GUARDED_BY(mu_) = false;
  uint64_t generation_ ABSL_GUARDED_BY(mu_) = 0;
  std::thread worker_;  // touched only by Start and Shutdown, under start_mu_
  absl::Mutex start_mu_;

  std::optional<service_kit::CounterFamily> jobs_total_;
  std::optional<service_kit::HistogramFamily> step_seconds_;
  std::optional<service_kit::Gauge> current_state_;
};

}  // namespace visforce::coordinator

#endif  // VISFORCE_SERVICES_COORDINATOR_JOB_RUNNER_H_
