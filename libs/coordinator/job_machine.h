// The assembly job as a pure state machine (paper §2.2): the steps in their
// order, the legal transitions of the job and of its steps, and the checks
// of a job spec. No I/O: the coordinator's worker calls the services and
// drives the machine; every transition returns the event to persist (its
// seq is assigned by the job store) before the worker acts on it.
//
// Job:  CREATED -> RUNNING <-> WAITING_FOR_OPERATOR
//       RUNNING | WAITING_FOR_OPERATOR -> SUCCEEDED (last step done),
//       FAILED (a step failed, the operator declined, interrupted),
//       ABORTED (AbortJob). The last three are final.
// Step: CREATED (pending) -> RUNNING <-> WAITING_FOR_OPERATOR ->
//       SUCCEEDED | FAILED | ABORTED. Steps run once each, in StepOrder().
#ifndef VISFORCE_LIBS_COORDINATOR_JOB_MACHINE_H_
#define VISFORCE_LIBS_COORDINATOR_JOB_MACHINE_H_

#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "absl/time/time.h"
#include "visforce/v1/coordinator.pb.h"

namespace visforce::coordinator {

// Limits of a JobSpec (INVALID_ARGUMENT naming the field beyond them).
inline constexpr int kMaxHoles = 256;
inline constexpr int kMaxNameLength = 64;     // hole names: [A-Za-z0-9_.-]
inline constexpr int kMaxIdLength = 128;      // workpiece_id, mount_id
inline constexpr int kMaxRequestIdLength = 128;
inline constexpr int kMinHoles = 3;           // a rigid registration
inline constexpr double kMaxForceN = 500;     // thresholds, N
inline constexpr double kMaxTorqueNm = 50;    // N·m
inline constexpr double kMaxRegistrationRmsM = 0.0035;

// Defaults of the spec's zero fields (see coordinator.proto).
inline constexpr double kDefaultContactForceN = 30;
inline constexpr double kDefaultForceThresholdN = 30;
inline constexpr double kDefaultTorqueThresholdNm = 3;
inline constexpr double kDefaultMaxRegistrationRmsM = 0.0015;

// CHECK_TRACKER .. FASTEN.
const std::vector<v1::StepKind>& StepOrder();
// "CHECK_TRACKER".
std::string StepName(v1::StepKind kind);
// "RUNNING".
std::string StateName(v1::JobState state);
bool IsFinal(v1::JobState state);

// INVALID_ARGUMENT naming the field: no holes or fewer than 3, more than
// 256, a bad or repeated name, no pin holes, a pin not among the holes,
// ids too long, thresholds negative, not finite or above their limits.
absl::Status ValidateSpec(const v1::JobSpec& spec);
// The spec with its zero thresholds replaced by the defaults.
v1::JobSpec WithDefaults(v1::JobSpec spec);

google::protobuf::Timestamp ToTimestamp(absl::Time t);
absl::Time FromTimestamp(const google::protobuf::Timestamp& t);

// A new job: CREATED, every step pending. The spec must be valid.
v1::Job NewJob(absl::string_view id, const v1::JobSpec& spec, absl::Time now);

// Transitions of one job (not owned). Each returns the event describing it
// (seq 0) or FAILED_PRECONDITION saying why the transition is not allowed
// now; a refused transition leaves the job unchanged.
class JobMachine {
 public:
  explicit JobMachine(v1::Job* job) : job_(job) {}

  absl::StatusOr<v1::JobEvent> Start(absl::Time now);
  // The next pending step (in StepOrder) starts; `kind` must be it.
  absl::StatusOr<v1::JobEvent> BeginStep(v1::StepKind kind, absl::Time now);
  // A progress note of the running step.
  absl::StatusOr<v1::JobEvent> Note(absl::string_view message, absl::Time now);
  absl::StatusOr<v1::JobEvent> WaitForOperator(absl::string_view prompt,
                                               absl::Time now);
  // ConfirmOperatorStep: `step` must be the step waiting. Confirmed: back
  // to RUNNING. Declined: the step and the job fail with the note.
  absl::StatusOr<v1::JobEvent> Confirm(v1::StepKind step, bool confirmed,
                                       absl::string_view note, absl::Time now);
  // The running step succeeded; after the last step the job succeeds.
  absl::StatusOr<v1::JobEvent> FinishStep(absl::string_view message,
                                          const std::vector<std::string>& produced,
                                          absl::Time now);
  // The running or waiting step failed (a service the step waits on can
  // fail while the operator is prompted): the job fails, failure
  // "STEP: message".
  absl::StatusOr<v1::JobEvent> FailStep(absl::string_view message,
                                        absl::Time now);
  absl::StatusOr<v1::JobEvent> Abort(absl::string_view reason, absl::Time now);
  // After a coordinator restart: a job that was running or waiting fails
  // "interrupted" naming its last step.
  absl::StatusOr<v1::JobEvent> Interrupt(absl::Time now);

  // The running or waiting step; UNSPECIFIED if none.
  v1::StepKind current_step() const;
  // The next pending step; UNSPECIFIED after the last.
  v1::StepKind next_step() const;

 private:
  v1::JobStep* Step(v1::StepKind kind);
  v1::JobStep* Current();
  v1::JobEvent Event(absl::string_view message, v1::StepKind step,
                     absl::Time now) const;
  absl::StatusOr<v1::JobEvent> End(v1::JobState state, absl::string_view why,
                                   absl::Time now);

  v1::Job* job_;
};

}  // namespace visforce::coordinator

#endif  // VISFORCE_LIBS_COORDINATOR_JOB_MACHINE_H_
