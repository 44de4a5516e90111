#include "services/coordinator/job_store.h"

#include <unistd.h>

#include <cstdio>
#include <set>
#include <string>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "absl/strings/str_cat.h"
#include "libs/coordinator/job_machine.h"

namespace visforce::coordinator {
namespace {

using ::testing::HasSubstr;

std::string Path(const std::string& name) {
  const std::string path = absl::StrCat(::testing::TempDir(), "/jobs_", name,
                                        "_", getpid(), ".db");
  for (const char* suffix : {"", "-wal", "-shm"}) {
    std::remove((path + suffix).c_str());
  }
  return path;
}

v1::JobSpec Spec() {
  v1::JobSpec spec;
  for (const char* h : {"hole_01", "hole_02", "hole_03"}) spec.add_hole_names(h);
  spec.add_pin_holes("hole_01");
  return spec;
}

const absl::Time kT0 = absl::FromUnixSeconds(1800000000);

TEST(JobStore, CreateIsIdempotentOnRequestId) {
  auto store = JobStore::Open(Path("idem"));
  ASSERT_TRUE(store.ok()) << store.status();
  auto a = (*store)->Create(Spec(), "mes-42", kT0);
  ASSERT_TRUE(a.ok()) << a.status();
  EXPECT_TRUE(a->created);
  EXPECT_EQ(a->job.id(), "job-000001");
  auto again = (*store)->Create(Spec(), "mes-42", kT0 + absl::Seconds(5));
  ASSERT_TRUE(again.ok());
  EXPECT_FALSE(again->created);
  EXPECT_EQ(again->job.id(), "job-000001");
  v1::JobSpec other = Spec();
  other.set_workpiece_id("other");
  EXPECT_THAT((*store)->Create(other, "mes-42", kT0).status().message(),
              HasSubstr("request_id: \"mes-42\" created job-000001 with another spec"));
  auto b = (*store)->Create(Spec(), "", kT0);
  auto c = (*store)->Create(Spec(), "", kT0);
  ASSERT_TRUE(b.ok() && c.ok());
  EXPECT_EQ(b->job.id(), "job-000002");
  EXPECT_EQ(c->job.id(), "job-000003");
}

TEST(JobStore, CommitAssignsSeqAndEventsReplayFromSeq) {
  const std::string path = Path("events");
  {
    auto store = JobStore::Open(path);
    ASSERT_TRUE(store.ok());
    auto created = (*store)->Create(Spec(), "", kT0);
    ASSERT_TRUE(created.ok());
    v1::Job job = created->job;
    JobMachine m(&job);
    auto e1 = m.Start(kT0);
    auto e2 = m.BeginStep(v1::STEP_KIND_CHECK_TRACKER, kT0);
    ASSERT_TRUE(e1.ok() && e2.ok());
    auto stored = (*store)->Commit(job, {*e1, *e2});
    ASSERT_TRUE(stored.ok()) << stored.status();
    EXPECT_EQ((*stored)[0].seq(), 2);
    EXPECT_EQ((*stored)[1].seq(), 3);
    ASSERT_TRUE((*store)->PutRecord(job.id(), "registration", "bytes").ok());
  }
  auto store = JobStore::Open(path);  // reopened: everything is there
  ASSERT_TRUE(store.ok());
  auto all = (*store)->Events("job-000001", 0);
  ASSERT_TRUE(all.ok());
  ASSERT_EQ(all->size(), 3);
  EXPECT_EQ((*all)[0].message(), "job created (3 holes, 1 pins)");
  EXPECT_EQ((*all)[2].message(), "CHECK_TRACKER started");
  auto tail = (*store)->Events("job-000001", 3);
  ASSERT_TRUE(tail.ok());
  ASSERT_EQ(tail->size(), 1);
  EXPECT_EQ((*tail)[0].seq(), 3);
  EXPECT_EQ(*(*store)->GetRecord("job-000001", "registration"), "bytes");
  EXPECT_EQ((*store)->GetRecord("job-000001", "x").status().code(),
            absl::StatusCode::kNotFound);
  auto job = (*store)->Get("job-000001");
  ASSERT_TRUE(job.ok());
  EXPECT_EQ(job->state(), v1::JOB_STATE_RUNNING);
  EXPECT_THAT((*store)->Get("job-999999").status().message(),
              HasSubstr("job_id: no job \"job-999999\"; see ListJobs"));
  EXPECT_EQ((*store)->Events("nope", 0).status().code(),
            absl::StatusCode::kNotFound);
}

TEST(JobStore, ListsNewestFirstByPageAndState) {
  auto store = JobStore::Open(Path("list"));
  ASSERT_TRUE(store.ok());
  for (int i = 0; i < 5; ++i) ASSERT_TRUE((*store)->Create(Spec(), "", kT0).ok());
  v1::Job job = *(*store)->Get("job-000002");
  JobMachine m(&job);
  ASSERT_TRUE((*store)->Commit(job, {*m.Start(kT0)}).ok());
  auto p1 = (*store)->List(v1::JOB_STATE_UNSPECIFIED, 2, "");
  ASSERT_TRUE(p1.ok());
  ASSERT_EQ(p1->jobs.size(), 2);
  EXPECT_EQ(p1->jobs[0].id(), "job-000005");
  auto p3 = (*store)->List(v1::JOB_STATE_UNSPECIFIED, 2, p1->next_page_token);
  auto p4 = (*store)->List(v1::JOB_STATE_UNSPECIFIED, 2, p3->next_page_token);
  ASSERT_TRUE(p4.ok());
  ASSERT_EQ(p4->jobs.size(), 1);
  EXPECT_EQ(p4->jobs[0].id(), "job-000001");
  EXPECT_EQ(p4->next_page_token, "");
  auto running = (*store)->List(v1::JOB_STATE_RUNNING, 0, "");
  ASSERT_TRUE(running.ok());
  ASSERT_EQ(running->jobs.size(), 1);
  EXPECT_EQ(running->jobs[0].id(), "job-000002");
  EXPECT_EQ((*store)->List(v1::JOB_STATE_UNSPECIFIED, 0, "junk").status().code(),
            absl::StatusCode::kInvalidArgument);
}

// 100 jobs of 256 holes with 64-byte names, every hole a pin (~34 kB each)
// would have been one ~3.4 MB page at page_size 1000; pages stop before
// 1 MiB and every job still comes back once.
TEST(JobStore, PagesStopBefore1MiB) {
  auto store = JobStore::Open(Path("big_pages"));
  ASSERT_TRUE(store.ok());
  v1::JobSpec big;
  for (int i = 0; i < kMaxHoles; ++i) {
    const std::string name = absl::StrCat(std::string(kMaxNameLength - 4, 'h'),
                                          absl::Dec(i, absl::kZeroPad4));
    big.add_hole_names(name);
    big.add_pin_holes(name);
  }
  ASSERT_TRUE(ValidateSpec(big).ok());
  constexpr int kJobs = 100;
  for (int i = 0; i < kJobs; ++i) {
    ASSERT_TRUE((*store)->Create(big, "", kT0).ok());
  }
  std::set<std::string> ids;
  std::string token;
  int pages = 0;
  do {
    auto page = (*store)->List(v1::JOB_STATE_UNSPECIFIED, 1000, token);
    ASSERT_TRUE(page.ok()) << page.status();
    ASSERT_FALSE(page->jobs.empty());
    size_t bytes = 0;
    for (const v1::Job& job : page->jobs) {
      bytes += job.ByteSizeLong();
      EXPECT_TRUE(ids.insert(job.id()).second) << job.id();
    }
    EXPECT_LE(bytes, store::PageBytes::kMaxPageBytes);
    token = page->next_page_token;
    ++pages;
  } while (!token.empty());
  EXPECT_EQ(ids.size(), static_cast<size_t>(kJobs));
  EXPECT_GE(pages, 4);
}

TEST(JobStore, RestartMarksRunningJobsInterruptedWithTheirStep) {
  const std::string path = Path("restart");
  {
    auto store = JobStore::Open(path);
    ASSERT_TRUE(store.ok());
    ASSERT_TRUE((*store)->Create(Spec(), "", kT0).ok());  // stays CREATED
    v1::Job job = (*store)->Create(Spec(), "", kT0)->job;
    JobMachine m(&job);
    std::vector<v1::JobEvent> events = {*m.Start(kT0)};
    for (v1::StepKind kind : StepOrder()) {
      events.push_back(*m.BeginStep(kind, kT0));
      if (kind == v1::STEP_KIND_INSERT) break;
      events.push_back(*m.FinishStep("ok", {}, kT0));
    }
    ASSERT_TRUE((*store)->Commit(job, events).ok());
    // The process dies here: no destructor-time cleanup marks anything.
  }
  auto store = JobStore::Open(path);
  ASSERT_TRUE(store.ok());
  auto interrupted = (*store)->InterruptUnfinished(kT0 + absl::Seconds(9));
  ASSERT_TRUE(interrupted.ok()) << interrupted.status();
  ASSERT_EQ(interrupted->size(), 1);
  EXPECT_EQ((*interrupted)[0].id(), "job-000002");
  auto job = (*store)->Get("job-000002");
  EXPECT_EQ(job->state(), v1::JOB_STATE_FAILED);
  EXPECT_THAT(job->failure(), HasSubstr("INSERT: interrupted"));
  EXPECT_EQ((*store)->Get("job-000001")->state(), v1::JOB_STATE_CREATED);
  auto events = (*store)->Events("job-000002", 0);
  EXPECT_THAT(events->back().message(), HasSubstr("interrupted"));
  // Idempotent: nothing left to interrupt.
  EXPECT_TRUE((*store)->InterruptUnfinished(kT0)->empty());
}

}  // namespace
}  // namespace visforce::coordinator
