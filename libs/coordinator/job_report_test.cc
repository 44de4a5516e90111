#include "libs/coordinator/job_report.h"

#include <cmath>
#include <string>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "google/protobuf/struct.pb.h"
#include "google/protobuf/util/json_util.h"
#include "libs/coordinator/job_machine.h"

namespace visforce::coordinator {
namespace {

using ::testing::HasSubstr;
using ::testing::Not;

const absl::Time kT0 = absl::FromUnixSeconds(1800000000);

v1::Job PaperJob() {
  v1::JobSpec spec;
  for (int i = 1; i <= 8; ++i) {
    spec.add_hole_names(absl::StrFormat("hole_%02d", i));
  }
  spec.add_pin_holes("hole_01");
  spec.add_pin_holes("hole_08");
  return NewJob("job-000007", spec, kT0);
}

// The paper's Table 3 (mm), as a registration's per-hole errors (m).
v1::RegisterPointSetsResponse PaperTable3() {
  const double kTable3[8][3] = {{0.7, -0.1, -2.9}, {0.5, 0.0, -1.5},
                                {0.2, 0.1, -1.4},  {0.4, -0.4, -1.8},
                                {-0.2, 0.1, 1.8},  {-0.8, -0.4, 2.3},
                                {-0.4, 0.4, 1.8},  {-0.4, 0.2, 1.7}};
  v1::RegisterPointSetsResponse r;
  for (int i = 0; i < 8; ++i) {
    v1::HoleMatchError* e = r.add_errors();
    e->set_name(absl::StrFormat("hole_%02d", i + 1));
    e->mutable_error()->set_x(kTable3[i][0] * 1e-3);
    e->mutable_error()->set_y(kTable3[i][1] * 1e-3);
    e->mutable_error()->set_z(kTable3[i][2] * 1e-3);
    e->set_distance_m(std::hypot(kTable3[i][0], kTable3[i][1], kTable3[i][2]) *
                      1e-3);
  }
  return r;
}

google::protobuf::Struct ParseJson(const std::string& json) {
  google::protobuf::Struct s;
  const auto status = google::protobuf::util::JsonStringToMessage(json, &s);
  EXPECT_TRUE(status.ok()) << status.ToString() << "\n" << json.substr(0, 400);
  return s;
}

int Count(const std::string& text, const std::string& what) {
  int n = 0;
  for (size_t p = text.find(what); p != std::string::npos;
       p = text.find(what, p + 1)) {
    ++n;
  }
  return n;
}

// The <svg id="..."> element's text.
std::string Svg(const std::string& html, const std::string& id) {
  const size_t begin = html.find(absl::StrCat("<svg id=\"", id, "\""));
  if (begin == std::string::npos) return "";
  return html.substr(begin, html.find("</svg>", begin) - begin);
}

TEST(JobReport, Table3HasThePapersMaxAndRmsPerAxis) {
  JobRecord record;
  record.job = PaperJob();
  record.registration = PaperTable3();
  const JobReport report = BuildJobReport(record);
  // Paper §5: X/Y at most 0.8 mm, Z at most 2.9 mm.
  EXPECT_THAT(report.html,
              HasSubstr("<tr><td><b>max |.|</b></td><td>0.8</td><td>0.4</td>"
                        "<td>2.9</td>"));
  // rms X = sqrt(1.94 / 8) = 0.492 mm, Y = sqrt(0.55 / 8) = 0.262 mm,
  // Z = sqrt(30.52 / 8) = 1.953 mm (by hand from the table).
  EXPECT_THAT(report.html, HasSubstr("<td><b>rms</b></td><td>0.49</td><td>0.26"
                                     "</td><td>1.95</td>"));
  const auto json = ParseJson(report.json);
  const auto& errors = json.fields().at("hole_errors").struct_value().fields();
  EXPECT_EQ(errors.at("holes").list_value().values_size(), 8);
  const auto& rms = errors.at("rms_m").list_value();
  EXPECT_NEAR(rms.values(0).number_value(), std::sqrt(1.94 / 8) * 1e-3, 1e-9);
  EXPECT_NEAR(rms.values(2).number_value(), std::sqrt(30.52 / 8) * 1e-3, 1e-9);
  EXPECT_NEAR(errors.at("max_abs_m").list_value().values(2).number_value(),
              2.9e-3, 1e-12);
}

TEST(JobReport, StringsAreEscapedInHtmlAndJson) {
  JobRecord record;
  record.job = PaperJob();
  record.job.mutable_spec()->set_workpiece_id("<img src=x onerror=alert(1)>");
  record.job.set_state(v1::JOB_STATE_FAILED);
  record.job.set_failure("APPROACH: \"</script><script>alert('x')</script>\" & more");
  record.go_no_go = "go: <b>bold</b>\nline \"two\"";
  const JobReport report = BuildJobReport(record);
  EXPECT_THAT(report.html, Not(HasSubstr("<img")));
  EXPECT_THAT(report.html, Not(HasSubstr("<script")));
  EXPECT_THAT(report.html, Not(HasSubstr("<b>bold")));
  EXPECT_THAT(report.html, HasSubstr("&lt;img src=x onerror=alert(1)&gt;"));
  EXPECT_THAT(report.html, HasSubstr("&quot;&lt;/script&gt;"));
  EXPECT_THAT(report.html, HasSubstr("&amp; more"));
  EXPECT_THAT(report.json, Not(HasSubstr("<")));
  const auto json = ParseJson(report.json);
  EXPECT_EQ(json.fields().at("workpiece_id").string_value(),
            "<img src=x onerror=alert(1)>");
  EXPECT_EQ(json.fields().at("failure").string_value(),
            record.job.failure());
  EXPECT_EQ(json.fields().at("go_no_go").struct_value().fields().at("lines")
                .list_value().values(1).string_value(),
            "line \"two\"");
}

TEST(JobReport, AFailedJobSaysWhereAndWhy) {
  JobRecord record;
  record.job = PaperJob();
  JobMachine m(&record.job);
  ASSERT_TRUE(m.Start(kT0).ok());
  absl::Time t = kT0;
  for (v1::StepKind k : StepOrder()) {
    ASSERT_TRUE(m.BeginStep(k, t += absl::Seconds(2)).ok());
    if (k == v1::STEP_KIND_APPROACH) {
      ASSERT_TRUE(m.FailStep("motion: Approach is not implemented",
                             t += absl::Seconds(3)).ok());
      break;
    }
    ASSERT_TRUE(m.FinishStep("done", {}, t += absl::Seconds(1)).ok());
  }
  const JobReport report = BuildJobReport(record);
  EXPECT_THAT(report.html,
              HasSubstr("Failed at APPROACH: motion: Approach is not implemented"));
  EXPECT_THAT(report.html, HasSubstr("No insertion: the job stopped at "
                                     "APPROACH before INSERT"));
  // One bar per step that started (8 of 10), APPROACH's 3 s long.
  const std::string timeline = Svg(report.html, "timeline");
  EXPECT_EQ(Count(timeline, "<rect class=\"bar"), 8);
  EXPECT_THAT(timeline, HasSubstr("<title>APPROACH FAILED 3.0 s</title>"));
  const auto json = ParseJson(report.json);
  EXPECT_EQ(json.fields().at("failed_step").string_value(), "APPROACH");
  EXPECT_TRUE(json.fields().at("ended").bool_value());
  const auto& steps = json.fields().at("steps").list_value();
  ASSERT_EQ(steps.values_size(), 10);
  EXPECT_DOUBLE_EQ(
      steps.values(7).struct_value().fields().at("duration_s").number_value(), 3);
  EXPECT_TRUE(json.fields().at("insertion").has_null_value());
}

TEST(JobReport, RunningJobIsReportedAsItStands) {
  JobRecord record;
  record.job = PaperJob();
  JobMachine m(&record.job);
  ASSERT_TRUE(m.Start(kT0).ok());
  ASSERT_TRUE(m.BeginStep(v1::STEP_KIND_CHECK_TRACKER, kT0).ok());
  const JobReport report = BuildJobReport(record);
  EXPECT_THAT(report.html, HasSubstr("The job has not ended (RUNNING)"));
  EXPECT_FALSE(ParseJson(report.json).fields().at("ended").bool_value());
}

// Fig. 11: four plots of three curves; each curve has a point per sample up
// to kMaxPlotPoints, then evenly decimated with the ends kept.
TEST(JobReport, Fig11PlotsFTVWInToolAgainstTime) {
  for (const int n : {200, 4000}) {
    JobRecord record;
    record.job = PaperJob();
    record.job.set_seated(true);
    for (int i = 0; i < n; ++i) {
      v1::InsertEvent* e = &record.insert.emplace_back();
      e->mutable_time()->set_receive_monotonic_s(100 + 0.004 * i);
      e->mutable_f_tool()->mutable_force()->set_z(-30.0 * i / (n - 1));
      e->mutable_f_tool()->mutable_torque()->set_x(0.5);
      e->mutable_v_tool()->mutable_linear()->set_z(0.002);
      e->mutable_v_tool()->mutable_angular()->set_y(0.01);
      e->set_depth_m(0.01 * i / (n - 1));
      e->set_phase(i + 1 == n ? "seated" : "inserting");
      e->set_seated(i + 1 == n);
    }
    const JobReport report = BuildJobReport(record);
    const int points = std::min(n, kMaxPlotPoints);
    for (const char* id : {"fig11a_force", "fig11a_velocity", "fig11b_torque",
                           "fig11b_angular"}) {
      const std::string svg = Svg(report.html, id);
      ASSERT_FALSE(svg.empty()) << id;
      EXPECT_EQ(Count(svg, "<polyline"), 3) << id;
      const size_t p = svg.find("points=\"");
      const std::string pts = svg.substr(p, svg.find('"', p + 8) - p);
      EXPECT_EQ(Count(pts, ","), points) << id;
    }
    EXPECT_THAT(report.html, HasSubstr("Insertion: seated."));
    EXPECT_THAT(report.html, HasSubstr("peak |F| 30.0 N"));
    const auto json = ParseJson(report.json);
    const auto& ins = json.fields().at("insertion").struct_value().fields();
    EXPECT_EQ(ins.at("samples").number_value(), n);
    const auto& t = ins.at("t_s").list_value();
    ASSERT_EQ(t.values_size(), points);
    EXPECT_NEAR(t.values(points - 1).number_value(), 0.004 * (n - 1), 1e-9);
    // V round-trips in SI (m/s) in the JSON.
    EXPECT_NEAR(ins.at("V_tool_m_s").list_value().values(2).list_value()
                    .values(0).number_value(),
                0.002, 1e-12);
  }
}

// The seat depth the job gave Insert, beside where the insertion ended;
// without the request (a record from before it was kept), neither.
TEST(JobReport, SaysTheSeatDepthGivenAndWhereItEnded) {
  JobRecord record;
  record.job = PaperJob();
  for (int i = 0; i < 3; ++i) {
    v1::InsertEvent* e = &record.insert.emplace_back();
    e->mutable_time()->set_receive_monotonic_s(i * 0.004);
    e->set_depth_m(0.0061 * i);
    e->set_phase(i == 2 ? "seated" : "inserting");
    e->set_seated(i == 2);
  }
  const JobReport without = BuildJobReport(record);
  EXPECT_THAT(without.html, Not(HasSubstr("Seat depth given")));
  EXPECT_FALSE(ParseJson(without.json)
                   .fields().at("insertion").struct_value().fields()
                   .contains("seat_depth_m"));
  record.insert_request.emplace().set_seat_depth_m(0.0125);
  const JobReport report = BuildJobReport(record);
  EXPECT_THAT(report.html,
              HasSubstr("Seat depth given: 12.50 mm (the registered target "
                        "along the insertion axis from the pose at contact); "
                        "the insertion ended at 12.20 mm, -0.30 mm from it."));
  EXPECT_NEAR(ParseJson(report.json)
                  .fields().at("insertion").struct_value().fields()
                  .at("seat_depth_m").number_value(),
              0.0125, 1e-12);
}

TEST(JobReport, NotSeatedSaysWhy) {
  JobRecord record;
  record.job = PaperJob();
  for (int i = 0; i < 3; ++i) {
    v1::InsertEvent* e = &record.insert.emplace_back();
    e->mutable_time()->set_receive_monotonic_s(i * 0.004);
    e->set_depth_m(0.002 * i);
    e->set_phase("backing_off");
  }
  const JobReport report = BuildJobReport(record);
  EXPECT_THAT(report.html,
              HasSubstr("not seated: the insertion ended in phase "
                        "&quot;backing_off&quot; at depth 4.0 mm"));
}

}  // namespace
}  // namespace visforce::coordinator
