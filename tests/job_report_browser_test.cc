// The job report (libs/coordinator/job_report.h) as a browser shows it:
// headless Chromium loads the HTML file, the test counts the SVG curves in
// the rendered DOM and asserts the page logged nothing to the console. The
// insertion is a real one: libs/motion's Insert law seating the workpiece
// on the lockstep twin (sim/insertion_trial.h), its cycle records turned
// into InsertEvents as visforce-motion streams them.
//
// Artifacts (kept): build/test-artifacts/job_report_insert_trial.{html,json,png}.
#include <filesystem>
#include <fstream>
#include <string>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "libs/coordinator/job_machine.h"
#include "libs/coordinator/job_report.h"
#include "libs/motion/motion_types.h"
#include "sim/insertion_trial.h"
#include "sim/scenario_loader.h"
#include "tests/browser.h"

namespace visforce::testing {
namespace {

using ::testing::HasSubstr;
using ::testing::IsEmpty;

std::string Artifact(const std::string& name) {
  std::filesystem::create_directories(VISFORCE_ARTIFACT_DIR);
  return absl::StrCat(VISFORCE_ARTIFACT_DIR, "/", name);
}

void Write(const std::string& path, const std::string& text) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out << text;
  ASSERT_TRUE(out.good()) << path;
}

// As visforce-motion's Insert stream (services/motion/motion_service.cc).
v1::InsertEvent ToEvent(const motion::MotionRecord& r) {
  v1::InsertEvent e;
  auto* f = e.mutable_f_tool();
  f->set_frame("tool");
  f->mutable_force()->set_x(r.F_tool[0]);
  f->mutable_force()->set_y(r.F_tool[1]);
  f->mutable_force()->set_z(r.F_tool[2]);
  f->mutable_torque()->set_x(r.T_tool[0]);
  f->mutable_torque()->set_y(r.T_tool[1]);
  f->mutable_torque()->set_z(r.T_tool[2]);
  auto* v = e.mutable_v_tool();
  v->set_frame("tool");
  v->mutable_linear()->set_x(r.V_tool[0]);
  v->mutable_linear()->set_y(r.V_tool[1]);
  v->mutable_linear()->set_z(r.V_tool[2]);
  v->mutable_angular()->set_x(r.W_tool[0]);
  v->mutable_angular()->set_y(r.W_tool[1]);
  v->mutable_angular()->set_z(r.W_tool[2]);
  e.set_depth_m(r.depth_m);
  e.set_seated(r.seated);
  e.set_phase(motion::MotionPhaseName(r.phase));
  e.set_wrench_age_s(r.wrench_age_s);
  e.mutable_time()->set_source_sequence(r.ipoc);
  return e;
}

// The detector can fail: a page that logs is caught.
TEST(JobReportBrowser, ConsoleMessagesAreSeen) {
  const std::string path = Artifact("console_canary.html");
  Write(path,
        "<!DOCTYPE html><html><head><meta charset=\"utf-8\"><link rel=\"icon\" "
        "href=\"data:,\"><title>canary</title></head><body><p>x</p><script>"
        "console.error('canary-error')</script></body></html>");
  absl::StatusOr<RenderedPage> page = RenderInChromium(path, "");
  ASSERT_TRUE(page.ok()) << page.status();
  ASSERT_EQ(page->console.size(), 1);
  EXPECT_THAT(page->console[0], HasSubstr("canary-error"));
  EXPECT_THAT(page->dom, HasSubstr("<p>x</p>"));
}

TEST(JobReportBrowser, InsertTrialReportLoadsWithItsPlotsAndNoConsoleErrors) {
  absl::StatusOr<sim::Scenario> scenario = sim::LoadScenarioFile(
      VISFORCE_SOURCE_DIR "/sim/scenarios/paper_default.textproto");
  ASSERT_TRUE(scenario.ok()) << scenario.status();
  // 10 um off across the face, as sim/motion_lockstep_test's
  // SeatsWhenAligned (the report says "seated" or why not either way).
  sim::InsertionTrialSpec spec;
  spec.dx_m = 10e-6;
  coordinator::JobRecord record;
  size_t taken = 0;
  spec.observer = [&](sim::LockstepMotion& m) {
    for (; taken < m.records().size(); ++taken) {
      record.insert.push_back(ToEvent(m.records()[taken]));
    }
  };
  absl::StatusOr<sim::InsertionTrialResult> trial =
      sim::RunInsertionTrial(*scenario, spec);
  ASSERT_TRUE(trial.ok()) << trial.status();
  ASSERT_GT(record.insert.size(), 10);

  // The job around it: the paper's 8 holes, every step up to INSERT run.
  v1::JobSpec job_spec;
  job_spec.set_workpiece_id("lockstep-trial");
  for (int i = 1; i <= 8; ++i) {
    job_spec.add_hole_names(absl::StrFormat("hole_%02d", i));
  }
  job_spec.add_pin_holes("hole_01");
  job_spec.add_pin_holes("hole_08");
  const absl::Time t0 = absl::FromUnixSeconds(1800000000);
  record.job = coordinator::NewJob("job-lockstep", job_spec, t0);
  coordinator::JobMachine m(&record.job);
  ASSERT_TRUE(m.Start(t0).ok());
  absl::Time t = t0;
  for (v1::StepKind k : coordinator::StepOrder()) {
    ASSERT_TRUE(m.BeginStep(k, t).ok());
    t += absl::Seconds(k == v1::STEP_KIND_INSERT ? trial->time_s : 1);
    if (k == v1::STEP_KIND_INSERT) {
      record.job.set_seated(trial->law_done);
      ASSERT_TRUE((trial->law_done ? m.FinishStep("seated", {}, t)
                                   : m.FailStep("not seated", t))
                      .ok());
      break;
    }
    ASSERT_TRUE(m.FinishStep("ok", {}, t).ok());
  }
  const coordinator::JobReport report = coordinator::BuildJobReport(record);
  const std::string html = Artifact("job_report_insert_trial.html");
  Write(html, report.html);
  Write(Artifact("job_report_insert_trial.json"), report.json);
  const std::string png = Artifact("job_report_insert_trial.png");
  std::filesystem::remove(png);

  absl::StatusOr<RenderedPage> page = RenderInChromium(html, png);
  ASSERT_TRUE(page.ok()) << page.status();
  EXPECT_THAT(page->console, IsEmpty());
  EXPECT_GT(std::filesystem::file_size(png), 20000u);  // not a blank page
  EXPECT_THAT(page->dom, HasSubstr("<title>visforce job job-lockstep</title>"));
  // Fig. 11: four plots of three curves each; every curve has a point per
  // Insert record (up to the plot's limit).
  const size_t points = std::min<size_t>(record.insert.size(),
                                         coordinator::kMaxPlotPoints);
  for (const char* id : {"fig11a_force", "fig11a_velocity", "fig11b_torque",
                         "fig11b_angular"}) {
    const std::string svg =
        ElementText(page->dom, absl::StrCat("<svg id=\"", id, "\""), "</svg>");
    ASSERT_FALSE(svg.empty()) << id;
    EXPECT_EQ(CountIn(svg, "<polyline"), 3) << id;
    const size_t p = svg.find("points=\"");
    ASSERT_NE(p, std::string::npos) << id;
    EXPECT_EQ(CountIn(svg, ",", p, svg.find('"', p + 8)),
              static_cast<int>(points))
        << id;
  }
  // The timeline: a bar per step that ran (CHECK_TRACKER .. INSERT).
  const std::string timeline =
      ElementText(page->dom, "<svg id=\"timeline\"", "</svg>");
  EXPECT_EQ(CountIn(timeline, "<rect class=\"bar"), 9);
  EXPECT_THAT(page->dom, HasSubstr(trial->law_done ? "Insertion: seated."
                                                   : "Insertion: not seated"));
  std::printf("insert trial: %zu records over %.2f s, law %s; report %s, "
              "screenshot %s\n",
              record.insert.size(), trial->time_s,
              trial->law_done ? "seated" : "not seated", html.c_str(),
              png.c_str());
}

}  // namespace
}  // namespace visforce::testing
