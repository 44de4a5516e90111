// The MES's Python client (clients/python/mes_client.py, Debian's
// python3-grpcio, stubs generated at build time) against the suite on the
// cell twin: tests/mes_client_twin_test.py creates the paper's job, watches
// it, answers its prompts as the twin's operator and fetches the report.
// Judged here from the coordinator's record (a go job runs to INSERT,
// seated or not; a no-go ends at COMPUTE_TARGET), and the
// fetched report rendered in headless Chromium: page loads, the timeline's
// bars, no console messages.
//
// Artifacts (kept): build/test-artifacts/mes_client_job_report.{html,json,png}.
#include <filesystem>
#include <fstream>
#include <sstream>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <grpcpp/grpcpp.h>

#include "absl/strings/str_cat.h"
#include "libs/coordinator/job_machine.h"
#include "tests/browser.h"
#include "tests/twin_processes.h"
#include "visforce/v1/coordinator.grpc.pb.h"

namespace visforce::testing {
namespace {

using ::testing::HasSubstr;
using ::testing::IsEmpty;

TEST(MesClientTwin, RunsTheJobAnswersThePromptsAndFetchesTheReport) {
  std::unique_ptr<Twin> twin = StartTwin("mes_client");
  ASSERT_TRUE(twin->ok());
  const std::string db = TempPath("mes_client_job.db");
  Running coordinator = StartService(
      "coordinator", twin->CoordinatorConfig(db, db + "_reports", kTwinJobOptions));
  ASSERT_NE(coordinator.channel, nullptr);

  std::filesystem::create_directories(VISFORCE_ARTIFACT_DIR);
  const std::string html =
      absl::StrCat(VISFORCE_ARTIFACT_DIR, "/mes_client_job_report.html");
  const std::string json =
      absl::StrCat(VISFORCE_ARTIFACT_DIR, "/mes_client_job_report.json");
  std::filesystem::remove(html);
  auto python = Subprocess::Start(
      {"/usr/bin/python3", VISFORCE_SOURCE_DIR "/tests/mes_client_twin_test.py",
       VISFORCE_SOURCE_DIR "/clients/python", VISFORCE_PYTHON_STUBS_DIR,
       coordinator.endpoints.grpc,
       twin->cellsim.endpoints.grpc,
       VISFORCE_SOURCE_DIR "/clients/procedures/job_paper.json", html, json});
  ASSERT_TRUE(python.ok()) << python.status();
  // Bounded: the job takes ~1-2 min on the twin.
  absl::StatusOr<int> status = (*python)->Wait(absl::Minutes(6));
  ASSERT_TRUE(status.ok()) << status.status() << (*python)->Stdout();
  const std::string out = (*python)->Stdout();
  std::printf("%s", out.c_str());
  ASSERT_TRUE(WIFEXITED(*status) && WEXITSTATUS(*status) == 0)
      << out << (*python)->Stderr();

  // The job as the coordinator recorded it.
  auto stub = v1::CoordinatorService::NewStub(coordinator.channel);
  grpc::ClientContext c;
  v1::ListJobsRequest list;
  v1::ListJobsResponse jobs;
  ASSERT_TRUE(stub->ListJobs(&c, list, &jobs).ok());
  ASSERT_EQ(jobs.jobs_size(), 1);
  const v1::Job& job = jobs.jobs(0);
  EXPECT_THAT(out, HasSubstr(absl::StrCat("job ", job.id(), " ",
                                          coordinator::StateName(job.state()))));
  EXPECT_TRUE(coordinator::IsFinal(job.state()));
  EXPECT_EQ(job.spec().workpiece_id(), "WP-7");  // from job_paper.json
  // The operator's part went through: probe calibrated, both sides measured.
  for (int i = 0; i < 5; ++i) {
    EXPECT_EQ(job.steps(i).state(), v1::JOB_STATE_SUCCEEDED)
        << coordinator::StepName(job.steps(i).kind()) << ": " << job.failure();
  }
  // Once the insertion started the MES aborted the job (AbortJob stops the
  // robot before it answers); a job that ended before (a no-go, an
  // approach that failed) is judged as it ended.
  const v1::JobStep& insert = job.steps(8);
  ASSERT_EQ(insert.kind(), v1::STEP_KIND_INSERT);
  if (insert.state() != v1::JOB_STATE_CREATED) {
    EXPECT_EQ(job.state(), v1::JOB_STATE_ABORTED) << job.failure();
    EXPECT_THAT(job.failure(), HasSubstr("line stop from the MES (test)"));
  }
  if (job.state() != v1::JOB_STATE_SUCCEEDED) {
    // Where it stopped is in the report as in the record.
    for (const v1::JobStep& s : job.steps()) {
      if (s.state() != v1::JOB_STATE_FAILED) continue;
      std::ifstream in(html);
      std::stringstream text;
      text << in.rdbuf();
      EXPECT_THAT(text.str(),
                  HasSubstr(absl::StrCat("Failed at ",
                                         coordinator::StepName(s.kind()))));
    }
  }

  // The fetched report in a browser.
  const std::string png =
      absl::StrCat(VISFORCE_ARTIFACT_DIR, "/mes_client_job_report.png");
  std::filesystem::remove(png);
  absl::StatusOr<RenderedPage> page = RenderInChromium(html, png);
  ASSERT_TRUE(page.ok()) << page.status();
  EXPECT_THAT(page->console, IsEmpty());
  int ran = 0;
  for (const v1::JobStep& s : job.steps()) {
    ran += s.state() != v1::JOB_STATE_CREATED ? 1 : 0;
  }
  const std::string timeline =
      ElementText(page->dom, "<svg id=\"timeline\"", "</svg>");
  EXPECT_EQ(CountIn(timeline, "<rect class=\"bar"), ran);
  // Table 3 with a row per hole, the max and the rms rows.
  const std::string table3 = ElementText(page->dom, "<table id=\"table3\"",
                                         "</table>");
  EXPECT_EQ(CountIn(table3, "<tr>"), 1 + 8 + 2);
  EXPECT_THAT(page->dom, HasSubstr("<table id=\"hand_eye_sigma\""));
  StopAll({&coordinator});
  twin->Stop();
}

}  // namespace
}  // namespace visforce::testing
