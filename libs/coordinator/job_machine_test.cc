#include "libs/coordinator/job_machine.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

namespace visforce::coordinator {
namespace {

using ::testing::HasSubstr;

v1::JobSpec Spec() {
  v1::JobSpec spec;
  for (const char* h : {"hole_01", "hole_02", "hole_03", "hole_04"}) {
    spec.add_hole_names(h);
  }
  spec.add_pin_holes("hole_01");
  spec.add_pin_holes("hole_03");
  return spec;
}

const absl::Time kT0 = absl::FromUnixSeconds(1800000000);

TEST(ValidateSpec, AcceptsAGoodSpecAndFillsDefaults) {
  EXPECT_TRUE(ValidateSpec(Spec()).ok());
  const v1::Job job = NewJob("job-000001", Spec(), kT0);
  EXPECT_EQ(job.spec().contact_force_n(), 30);
  EXPECT_EQ(job.spec().force_threshold_n(), 30);
  EXPECT_EQ(job.spec().torque_threshold_nm(), 3);
  EXPECT_EQ(job.spec().max_registration_rms_m(), 0.0015);
  ASSERT_EQ(job.steps_size(), 10);
  EXPECT_EQ(job.steps(0).kind(), v1::STEP_KIND_CHECK_TRACKER);
  EXPECT_EQ(job.steps(9).kind(), v1::STEP_KIND_FASTEN);
  EXPECT_EQ(job.state(), v1::JOB_STATE_CREATED);
}

TEST(ValidateSpec, NamesTheFieldOfEachMistake) {
  auto msg = [](const v1::JobSpec& s) {
    return std::string(ValidateSpec(s).message());
  };
  v1::JobSpec s;
  EXPECT_THAT(msg(s), HasSubstr("spec.hole_names: 0 holes; a job needs at least 3"));
  s = Spec();
  s.clear_pin_holes();
  EXPECT_THAT(msg(s), HasSubstr("spec.pin_holes: none"));
  s = Spec();
  s.add_pin_holes("hole_99");
  EXPECT_THAT(msg(s),
              HasSubstr("spec.pin_holes: \"hole_99\" is not among spec.hole_names"));
  s = Spec();
  s.add_hole_names("hole_02");
  EXPECT_THAT(msg(s), HasSubstr("\"hole_02\" is named twice"));
  s = Spec();
  s.add_hole_names("bad name");
  EXPECT_THAT(msg(s), HasSubstr("not 1-64 characters"));
  s = Spec();
  for (int i = 0; i < 300; ++i) s.add_hole_names("h" + std::to_string(i));
  EXPECT_THAT(msg(s), HasSubstr("at most 256"));
  s = Spec();
  s.set_force_threshold_n(-1);
  EXPECT_THAT(msg(s), HasSubstr("spec.force_threshold_n"));
  s = Spec();
  s.set_max_registration_rms_m(0.01);
  EXPECT_THAT(msg(s), HasSubstr("spec.max_registration_rms_m"));
  s = Spec();
  s.set_workpiece_id(std::string(200, 'w'));
  EXPECT_THAT(msg(s), HasSubstr("at most 128"));
}

TEST(JobMachine, RunsEveryStepInOrderToSucceeded) {
  v1::Job job = NewJob("job-000001", Spec(), kT0);
  JobMachine m(&job);
  ASSERT_TRUE(m.Start(kT0).ok());
  EXPECT_EQ(job.state(), v1::JOB_STATE_RUNNING);
  absl::Time t = kT0;
  for (v1::StepKind kind : StepOrder()) {
    t += absl::Seconds(1);
    auto begin = m.BeginStep(kind, t);
    ASSERT_TRUE(begin.ok()) << begin.status();
    EXPECT_EQ(begin->step(), kind);
    EXPECT_EQ(m.current_step(), kind);
    ASSERT_TRUE(m.FinishStep("ok", {"x-" + StepName(kind)}, t).ok());
  }
  EXPECT_EQ(job.state(), v1::JOB_STATE_SUCCEEDED);
  EXPECT_EQ(FromTimestamp(job.finished_at()), t);
  EXPECT_EQ(job.steps(1).produced(0), "x-HAND_EYE");
  EXPECT_EQ(m.next_step(), v1::STEP_KIND_UNSPECIFIED);
  EXPECT_EQ(m.Abort("late", t).status().code(),
            absl::StatusCode::kFailedPrecondition);
}

TEST(JobMachine, StepsOutOfOrderOrTwiceAreRefused) {
  v1::Job job = NewJob("job-000001", Spec(), kT0);
  JobMachine m(&job);
  EXPECT_THAT(m.BeginStep(v1::STEP_KIND_CHECK_TRACKER, kT0).status().message(),
              HasSubstr("is CREATED"));
  ASSERT_TRUE(m.Start(kT0).ok());
  EXPECT_THAT(m.Start(kT0).status().message(), HasSubstr("cannot start"));
  EXPECT_THAT(m.BeginStep(v1::STEP_KIND_PLAN, kT0).status().message(),
              HasSubstr("the next step is CHECK_TRACKER, not PLAN"));
  ASSERT_TRUE(m.BeginStep(v1::STEP_KIND_CHECK_TRACKER, kT0).ok());
  EXPECT_FALSE(m.BeginStep(v1::STEP_KIND_HAND_EYE, kT0).ok());
}

TEST(JobMachine, OperatorStepsWaitConfirmAndDecline) {
  v1::Job job = NewJob("job-000001", Spec(), kT0);
  JobMachine m(&job);
  ASSERT_TRUE(m.Start(kT0).ok());
  ASSERT_TRUE(m.BeginStep(v1::STEP_KIND_CHECK_TRACKER, kT0).ok());
  // Not waiting: a confirmation is refused and changes nothing.
  EXPECT_THAT(m.Confirm(v1::STEP_KIND_CHECK_TRACKER, true, "", kT0)
                  .status()
                  .message(),
              HasSubstr("not waiting for the operator"));
  ASSERT_TRUE(m.WaitForOperator("probe into hole_01", kT0).ok());
  EXPECT_EQ(job.state(), v1::JOB_STATE_WAITING_FOR_OPERATOR);
  EXPECT_EQ(job.operator_prompt(), "probe into hole_01");
  EXPECT_THAT(m.Confirm(v1::STEP_KIND_FASTEN, true, "", kT0).status().message(),
              HasSubstr("waits for the operator at CHECK_TRACKER, not at FASTEN"));
  ASSERT_TRUE(m.Confirm(v1::STEP_KIND_CHECK_TRACKER, true, "", kT0).ok());
  EXPECT_EQ(job.state(), v1::JOB_STATE_RUNNING);
  EXPECT_EQ(job.operator_prompt(), "");
  ASSERT_TRUE(m.WaitForOperator("again", kT0).ok());
  auto declined = m.Confirm(v1::STEP_KIND_CHECK_TRACKER, false, "no probe", kT0);
  ASSERT_TRUE(declined.ok());
  EXPECT_EQ(job.state(), v1::JOB_STATE_FAILED);
  EXPECT_EQ(job.failure(), "CHECK_TRACKER: the operator declined: no probe");
  EXPECT_EQ(job.steps(0).state(), v1::JOB_STATE_FAILED);
}

TEST(JobMachine, FailAbortAndInterruptNameTheStep) {
  v1::Job job = NewJob("job-000001", Spec(), kT0);
  JobMachine m(&job);
  ASSERT_TRUE(m.Start(kT0).ok());
  ASSERT_TRUE(m.BeginStep(v1::STEP_KIND_CHECK_TRACKER, kT0).ok());
  ASSERT_TRUE(m.FailStep("tracking at 127.0.0.1:1 is unreachable", kT0).ok());
  EXPECT_EQ(job.failure(),
            "CHECK_TRACKER: tracking at 127.0.0.1:1 is unreachable");
  EXPECT_FALSE(m.FailStep("twice", kT0).ok());

  // A step fails while it waits for the operator (metrology lost while a
  // hole is prompted): the job fails, not left waiting.
  job = NewJob("job-000004", Spec(), kT0);
  ASSERT_TRUE(m.Start(kT0).ok());
  ASSERT_TRUE(m.BeginStep(v1::STEP_KIND_CHECK_TRACKER, kT0).ok());
  ASSERT_TRUE(m.WaitForOperator("put the probe in hole_03", kT0).ok());
  ASSERT_TRUE(m.FailStep("metrology at 127.0.0.1:1 is unreachable", kT0).ok());
  EXPECT_EQ(job.state(), v1::JOB_STATE_FAILED);
  EXPECT_EQ(job.steps(0).state(), v1::JOB_STATE_FAILED);
  EXPECT_EQ(job.operator_prompt(), "");

  job = NewJob("job-000002", Spec(), kT0);
  ASSERT_TRUE(m.Start(kT0).ok());
  ASSERT_TRUE(m.BeginStep(v1::STEP_KIND_CHECK_TRACKER, kT0).ok());
  auto aborted = m.Abort("MES cancelled", kT0);
  ASSERT_TRUE(aborted.ok());
  EXPECT_EQ(aborted->job_state(), v1::JOB_STATE_ABORTED);
  EXPECT_EQ(job.steps(0).state(), v1::JOB_STATE_ABORTED);
  EXPECT_EQ(job.failure(), "CHECK_TRACKER: aborted: MES cancelled");

  job = NewJob("job-000003", Spec(), kT0);
  EXPECT_FALSE(m.Interrupt(kT0).ok());  // never started: stays CREATED
  ASSERT_TRUE(m.Start(kT0).ok());
  for (v1::StepKind kind : StepOrder()) {
    ASSERT_TRUE(m.BeginStep(kind, kT0).ok());
    if (kind == v1::STEP_KIND_INSERT) break;
    ASSERT_TRUE(m.FinishStep("ok", {}, kT0).ok());
  }
  ASSERT_TRUE(m.Interrupt(kT0).ok());
  EXPECT_EQ(job.state(), v1::JOB_STATE_FAILED);
  EXPECT_THAT(job.failure(), HasSubstr("INSERT: interrupted"));
  EXPECT_THAT(job.failure(), HasSubstr("during INSERT"));
}

}  // namespace
}  // namespace visforce::coordinator
