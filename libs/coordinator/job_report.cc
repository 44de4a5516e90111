#include "libs/coordinator/job_report.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <utility>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "absl/strings/strip.h"
#include "absl/time/time.h"
#include "libs/coordinator/job_machine.h"

namespace visforce::coordinator {
namespace {

constexpr double kPi = 3.14159265358979323846;

double Mm(double m) { return m * 1e3; }
double Deg(double rad) { return rad * 180 / kPi; }

// ---- JSON ---------------------------------------------------------------

std::string JsonNumber(double v) {
  if (!std::isfinite(v)) return "null";
  return absl::StrFormat("%.9g", v);
}

std::string JsonArray(const std::vector<std::string>& items) {
  return absl::StrCat("[", absl::StrJoin(items, ","), "]");
}

std::string JsonNumbers(const std::vector<double>& v) {
  std::vector<std::string> items;
  items.reserve(v.size());
  for (double x : v) items.push_back(JsonNumber(x));
  return JsonArray(items);
}

// Members of one JSON object, in insertion order.
class JsonObject {
 public:
  JsonObject& Raw(absl::string_view key, std::string json) {
    members_.push_back(absl::StrCat(JsonString(key), ":", json));
    return *this;
  }
  JsonObject& Str(absl::string_view key, absl::string_view v) {
    return Raw(key, JsonString(v));
  }
  JsonObject& Num(absl::string_view key, double v) {
    return Raw(key, JsonNumber(v));
  }
  JsonObject& Bool(absl::string_view key, bool v) {
    return Raw(key, v ? "true" : "false");
  }
  std::string Done() const {
    return absl::StrCat("{", absl::StrJoin(members_, ","), "}");
  }

 private:
  std::vector<std::string> members_;
};

// ---- time ---------------------------------------------------------------

bool IsSet(const google::protobuf::Timestamp& t) {
  return t.seconds() != 0 || t.nanos() != 0;
}

std::string TimeText(const google::protobuf::Timestamp& t) {
  if (!IsSet(t)) return "";
  return absl::FormatTime("%Y-%m-%dT%H:%M:%E3SZ", FromTimestamp(t),
                          absl::UTCTimeZone());
}

std::string JsonTime(const google::protobuf::Timestamp& t) {
  return IsSet(t) ? JsonString(TimeText(t)) : "null";
}

// Seconds of a step, or NaN if it has not both started and finished.
double StepSeconds(const v1::JobStep& step) {
  if (!IsSet(step.started_at()) || !IsSet(step.finished_at())) {
    return std::numeric_limits<double>::quiet_NaN();
  }
  return absl::ToDoubleSeconds(FromTimestamp(step.finished_at()) -
                               FromTimestamp(step.started_at()));
}

// ---- the figures ----------------------------------------------------------

struct Axes3 {
  std::array<double, 3> rms = {0, 0, 0};
  std::array<double, 3> max_abs = {0, 0, 0};
};

// Table 3's summary over the inlier holes, mm.
Axes3 HoleErrorSummary(const v1::RegisterPointSetsResponse& r) {
  Axes3 s;
  int n = 0;
  for (const v1::HoleMatchError& e : r.errors()) {
    if (e.outlier()) continue;
    const std::array<double, 3> v = {Mm(e.error().x()), Mm(e.error().y()),
                                     Mm(e.error().z())};
    for (int i = 0; i < 3; ++i) {
      s.rms[i] += v[i] * v[i];
      s.max_abs[i] = std::max(s.max_abs[i], std::abs(v[i]));
    }
    ++n;
  }
  for (double& x : s.rms) x = n > 0 ? std::sqrt(x / n) : 0;
  return s;
}

// 1-sigma per axis of a row-major 6x6 [translation m; rotation rad]
// covariance: {x, y, z in mm, rx, ry, rz in mrad}; empty if not 6x6.
std::vector<double> Sigmas(const google::protobuf::RepeatedField<double>& c) {
  if (c.size() != 36) return {};
  std::vector<double> s;
  for (int i = 0; i < 6; ++i) {
    const double var = std::max(0.0, c[i * 7]);
    s.push_back(std::sqrt(var) * 1e3);  // mm or mrad
  }
  return s;
}

// Fig. 11's samples: time from the first event, s; F, T in N, N·m; V in
// mm/s; W in deg/s. Decimated to kMaxPlotPoints.
struct InsertSeries {
  std::vector<double> t;
  std::array<std::vector<double>, 3> f, torque, v, w;
  int samples = 0;
  double peak_force_n = 0;
};

// Time of an event since the first: the host clock if motion set it, else
// the wall clock, else the RSI IPOC (KUKA's millisecond counter; motion's
// InsertEvents carry it as source_sequence).
double EventSeconds(const v1::InsertEvent& e, const v1::InsertEvent& first) {
  if (e.time().receive_monotonic_s() != 0 ||
      first.time().receive_monotonic_s() != 0) {
    return e.time().receive_monotonic_s() - first.time().receive_monotonic_s();
  }
  if (IsSet(e.time().wall_time()) && IsSet(first.time().wall_time())) {
    return absl::ToDoubleSeconds(FromTimestamp(e.time().wall_time()) -
                                 FromTimestamp(first.time().wall_time()));
  }
  return 1e-3 * (static_cast<double>(e.time().source_sequence()) -
                 static_cast<double>(first.time().source_sequence()));
}

InsertSeries Series(const std::vector<v1::InsertEvent>& events) {
  InsertSeries s;
  s.samples = static_cast<int>(events.size());
  for (const v1::InsertEvent& e : events) {
    const auto& f = e.f_tool().force();
    s.peak_force_n = std::max(s.peak_force_n, std::hypot(f.x(), f.y(), f.z()));
  }
  if (events.empty()) return s;
  const size_t n = events.size();
  const size_t points = std::min<size_t>(n, kMaxPlotPoints);
  for (size_t k = 0; k < points; ++k) {
    const size_t i = points == 1 ? 0 : k * (n - 1) / (points - 1);
    const v1::InsertEvent& e = events[i];
    s.t.push_back(EventSeconds(e, events.front()));
    const auto& F = e.f_tool().force();
    const auto& T = e.f_tool().torque();
    const auto& V = e.v_tool().linear();
    const auto& W = e.v_tool().angular();
    const std::array<double, 3> fv = {F.x(), F.y(), F.z()};
    const std::array<double, 3> tv = {T.x(), T.y(), T.z()};
    const std::array<double, 3> vv = {V.x(), V.y(), V.z()};
    const std::array<double, 3> wv = {W.x(), W.y(), W.z()};
    for (int a = 0; a < 3; ++a) {
      s.f[a].push_back(fv[a]);
      s.torque[a].push_back(tv[a]);
      s.v[a].push_back(Mm(vv[a]));
      s.w[a].push_back(Deg(wv[a]));
    }
  }
  return s;
}

// ---- SVG ------------------------------------------------------------------

constexpr const char* kAxisColors[3] = {"#d62728", "#2ca02c", "#1f77b4"};

std::string Tick(double v) { return absl::StrFormat("%.3g", v); }

// A line plot of three curves against t, with axes, ticks and a legend.
std::string LinePlot(absl::string_view id, absl::string_view title,
                     absl::string_view y_label, const std::vector<double>& t,
                     const std::array<std::vector<double>, 3>& y,
                     const std::array<const char*, 3>& names) {
  constexpr double kW = 760, kH = 230, kL = 64, kR = 90, kT = 24, kB = 34;
  double t0 = t.front(), t1 = t.back();
  if (!(t1 > t0)) t1 = t0 + 1;
  double lo = std::numeric_limits<double>::infinity(), hi = -lo;
  for (const auto& c : y) {
    for (double v : c) {
      if (!std::isfinite(v)) continue;
      lo = std::min(lo, v);
      hi = std::max(hi, v);
    }
  }
  if (!std::isfinite(lo)) lo = hi = 0;
  if (hi - lo < 1e-9) {
    lo -= 1;
    hi += 1;
  }
  const double pad = 0.05 * (hi - lo);
  lo -= pad;
  hi += pad;
  auto X = [&](double v) { return kL + (v - t0) / (t1 - t0) * (kW - kL - kR); };
  auto Y = [&](double v) { return kT + (hi - v) / (hi - lo) * (kH - kT - kB); };
  std::string svg = absl::StrFormat(
      "<svg id=\"%s\" class=\"plot\" xmlns=\"http://www.w3.org/2000/svg\" "
      "width=\"%.0f\" height=\"%.0f\" viewBox=\"0 0 %.0f %.0f\" role=\"img\" "
      "aria-label=\"%s\">\n",
      HtmlEscape(id), kW, kH, kW, kH, HtmlEscape(title));
  absl::StrAppendFormat(&svg,
                        "<text x=\"%.0f\" y=\"16\" class=\"title\">%s</text>\n",
                        kL, HtmlEscape(title));
  absl::StrAppendFormat(
      &svg,
      "<rect x=\"%.1f\" y=\"%.1f\" width=\"%.1f\" height=\"%.1f\" "
      "class=\"frame\"/>\n",
      kL, kT, kW - kL - kR, kH - kT - kB);
  for (int i = 0; i <= 4; ++i) {
    const double v = lo + (hi - lo) * i / 4;
    const double tv = t0 + (t1 - t0) * i / 4;
    absl::StrAppendFormat(
        &svg,
        "<line x1=\"%.1f\" y1=\"%.1f\" x2=\"%.1f\" y2=\"%.1f\" class=\"grid\"/>"
        "<text x=\"%.1f\" y=\"%.1f\" class=\"ytick\">%s</text>\n"
        "<text x=\"%.1f\" y=\"%.1f\" class=\"xtick\">%s</text>\n",
        kL, Y(v), kW - kR, Y(v), kL - 4, Y(v) + 4, Tick(v), X(tv), kH - kB + 14,
        Tick(tv));
  }
  if (lo < 0 && hi > 0) {
    absl::StrAppendFormat(
        &svg,
        "<line x1=\"%.1f\" y1=\"%.1f\" x2=\"%.1f\" y2=\"%.1f\" class=\"zero\"/>\n",
        kL, Y(0), kW - kR, Y(0));
  }
  absl::StrAppendFormat(
      &svg,
      "<text x=\"%.1f\" y=\"%.1f\" class=\"xlabel\">t [s]</text>\n"
      "<text x=\"14\" y=\"%.1f\" class=\"ylabel\" transform=\"rotate(-90 14 "
      "%.1f)\">%s</text>\n",
      (kL + kW - kR) / 2, kH - 4, (kT + kH - kB) / 2, (kT + kH - kB) / 2,
      HtmlEscape(y_label));
  for (int a = 0; a < 3; ++a) {
    std::vector<std::string> points;
    points.reserve(t.size());
    for (size_t i = 0; i < t.size(); ++i) {
      if (!std::isfinite(y[a][i])) continue;
      points.push_back(absl::StrFormat("%.1f,%.1f", X(t[i]), Y(y[a][i])));
    }
    absl::StrAppendFormat(
        &svg,
        "<polyline class=\"series\" data-series=\"%s\" fill=\"none\" "
        "stroke=\"%s\" stroke-width=\"1.5\" points=\"%s\"/>\n"
        "<line x1=\"%.1f\" y1=\"%.1f\" x2=\"%.1f\" y2=\"%.1f\" stroke=\"%s\" "
        "stroke-width=\"3\"/><text x=\"%.1f\" y=\"%.1f\" class=\"legend\">%s"
        "</text>\n",
        names[a], kAxisColors[a], absl::StrJoin(points, " "), kW - kR + 10,
        kT + 14 + 18 * a, kW - kR + 30, kT + 14 + 18 * a, kAxisColors[a],
        kW - kR + 36, kT + 18 + 18 * a, names[a]);
  }
  svg += "</svg>\n";
  return svg;
}

const char* StateClass(v1::JobState s) {
  switch (s) {
    case v1::JOB_STATE_SUCCEEDED:
      return "ok";
    case v1::JOB_STATE_FAILED:
    case v1::JOB_STATE_ABORTED:
      return "bad";
    case v1::JOB_STATE_RUNNING:
    case v1::JOB_STATE_WAITING_FOR_OPERATOR:
      return "busy";
    default:
      return "pending";
  }
}

// The steps as bars on the job's time axis (steps not started: none).
std::string TimelinePlot(const v1::Job& job) {
  absl::Time t0 = absl::InfiniteFuture(), t1 = absl::InfinitePast();
  for (const v1::JobStep& s : job.steps()) {
    if (IsSet(s.started_at())) {
      t0 = std::min(t0, FromTimestamp(s.started_at()));
      t1 = std::max(t1, FromTimestamp(s.started_at()));
    }
    if (IsSet(s.finished_at())) t1 = std::max(t1, FromTimestamp(s.finished_at()));
  }
  constexpr double kW = 760, kRow = 20, kL = 170, kR = 20, kT = 8;
  const double h = kT + kRow * job.steps_size() + 26;
  const double span = t0 < t1 ? absl::ToDoubleSeconds(t1 - t0) : 1;
  auto X = [&](absl::Time t) {
    return kL + absl::ToDoubleSeconds(t - t0) / span * (kW - kL - kR);
  };
  std::string svg = absl::StrFormat(
      "<svg id=\"timeline\" class=\"plot\" xmlns=\"http://www.w3.org/2000/svg\" "
      "width=\"%.0f\" height=\"%.0f\" viewBox=\"0 0 %.0f %.0f\" role=\"img\" "
      "aria-label=\"step timeline\">\n",
      kW, h, kW, h);
  for (int i = 0; i < job.steps_size(); ++i) {
    const v1::JobStep& s = job.steps(i);
    const double y = kT + kRow * i;
    absl::StrAppendFormat(&svg,
                          "<text x=\"%.0f\" y=\"%.1f\" class=\"step\">%s</text>\n",
                          kL - 6, y + 14, StepName(s.kind()));
    if (!IsSet(s.started_at()) || t0 == absl::InfiniteFuture()) continue;
    const absl::Time a = FromTimestamp(s.started_at());
    const absl::Time b = IsSet(s.finished_at()) ? FromTimestamp(s.finished_at()) : t1;
    absl::StrAppendFormat(
        &svg,
        "<rect class=\"bar %s\" x=\"%.1f\" y=\"%.1f\" width=\"%.1f\" "
        "height=\"%.0f\"><title>%s %s %.1f s</title></rect>\n",
        StateClass(s.state()), X(a), y + 3, std::max(2.0, X(b) - X(a)),
        kRow - 6, StepName(s.kind()), StateName(s.state()),
        absl::ToDoubleSeconds(b - a));
  }
  absl::StrAppendFormat(
      &svg,
      "<text x=\"%.0f\" y=\"%.0f\" class=\"xtick\">0 s</text><text x=\"%.0f\" "
      "y=\"%.0f\" class=\"xtick\">%.1f s</text>\n</svg>\n",
      kL, h - 6, kW - kR, h - 6, span);
  return svg;
}

// ---- HTML helpers -----------------------------------------------------------

std::string Row(const std::vector<std::string>& escaped_cells,
                const char* tag = "td") {
  std::string row = "<tr>";
  for (const std::string& c : escaped_cells) {
    absl::StrAppend(&row, "<", tag, ">", c, "</", tag, ">");
  }
  return row + "</tr>\n";
}

std::string F1(double v) { return absl::StrFormat("%.1f", v); }
std::string F2(double v) { return absl::StrFormat("%.2f", v); }
std::string F3(double v) { return absl::StrFormat("%.3f", v); }

const v1::JobStep* FailedStep(const v1::Job& job) {
  for (const v1::JobStep& s : job.steps()) {
    if (s.state() == v1::JOB_STATE_FAILED || s.state() == v1::JOB_STATE_ABORTED) {
      return &s;
    }
  }
  return nullptr;
}

constexpr const char* kStyle = R"css(
body{font-family:sans-serif;margin:24px;color:#222;max-width:900px}
h1{font-size:1.5em}h2{font-size:1.2em;margin-top:1.6em;border-bottom:1px solid #ccc}
table{border-collapse:collapse;margin:8px 0}td,th{border:1px solid #ccc;padding:3px 8px;text-align:right}
td:first-child,th:first-child{text-align:left}
.ok{color:#1a7f37;fill:#2da44e}.bad{color:#cf222e;fill:#cf222e}.busy{color:#9a6700;fill:#d4a72c}.pending{fill:#aaa}
.failure{border:2px solid #cf222e;padding:8px;background:#fff5f5}
.note{color:#666}pre{background:#f6f8fa;padding:8px;white-space:pre-wrap}
svg text{font-size:11px;font-family:sans-serif;fill:#222}
svg .title{font-weight:bold;font-size:12px}svg .ytick,svg .step{text-anchor:end}
svg .xtick,svg .xlabel{text-anchor:middle}svg .ylabel{text-anchor:middle}
svg .frame{fill:none;stroke:#888}svg .grid{stroke:#eee}svg .zero{stroke:#999;stroke-dasharray:3 3}
)css";

}  // namespace

std::string HtmlEscape(absl::string_view text) {
  std::string out;
  out.reserve(text.size());
  for (char c : text) {
    switch (c) {
      case '&': out += "&amp;"; break;
      case '<': out += "&lt;"; break;
      case '>': out += "&gt;"; break;
      case '"': out += "&quot;"; break;
      case '\'': out += "&#39;"; break;
      default: out += c;
    }
  }
  return out;
}

std::string JsonString(absl::string_view text) {
  std::string out = "\"";
  for (char c : text) {
    const unsigned char u = static_cast<unsigned char>(c);
    switch (c) {
      case '"': out += "\\\""; break;
      case '\\': out += "\\\\"; break;
      case '\n': out += "\\n"; break;
      case '\r': out += "\\r"; break;
      case '\t': out += "\\t"; break;
      default:
        // "<" too, so that the JSON can sit inside a <script> of a page.
        if (u < 0x20 || c == '<' || u == 0x7f) {
          absl::StrAppendFormat(&out, "\\u%04x", u);
        } else {
          out += c;
        }
    }
  }
  return out + "\"";
}

JobReport BuildJobReport(const JobRecord& r) {
  const v1::Job& job = r.job;
  const bool ended = IsFinal(job.state());
  const v1::JobStep* failed = FailedStep(job);
  JsonObject json;
  std::string html;

  // -- summary
  json.Str("job_id", job.id())
      .Str("state", StateName(job.state()))
      .Bool("ended", ended)
      .Str("workpiece_id", job.spec().workpiece_id())
      .Str("mount_id", job.spec().mount_id())
      .Raw("created_at", JsonTime(job.created_at()))
      .Raw("finished_at", JsonTime(job.finished_at()))
      .Str("failure", job.failure())
      .Raw("failed_step",
           failed != nullptr ? JsonString(StepName(failed->kind())) : "null")
      .Bool("seated", job.seated());
  absl::StrAppend(
      &html,
      "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
      "<link rel=\"icon\" href=\"data:,\">\n<title>visforce job ",
      HtmlEscape(job.id()), "</title>\n<style>", kStyle,
      "</style>\n</head>\n<body>\n<h1>Job ", HtmlEscape(job.id()),
      ": <span class=\"", StateClass(job.state()), "\" id=\"state\">",
      StateName(job.state()), "</span></h1>\n<table id=\"summary\">\n");
  html += Row({"workpiece", HtmlEscape(job.spec().workpiece_id())});
  html += Row({"mount", HtmlEscape(job.spec().mount_id())});
  html += Row({"holes", HtmlEscape(absl::StrJoin(job.spec().hole_names(), ", "))});
  html += Row({"pins", HtmlEscape(absl::StrJoin(job.spec().pin_holes(), ", "))});
  html += Row({"created", TimeText(job.created_at())});
  html += Row({"finished", TimeText(job.finished_at())});
  html += Row({"seated", job.seated() ? "yes" : "no"});
  html += "</table>\n";
  if (!ended) {
    absl::StrAppend(&html, "<p class=\"note\" id=\"partial\">The job has not "
                           "ended (", StateName(job.state()),
                    "): this report shows it as it stands.</p>\n");
  }
  if (!job.failure().empty()) {
    // The failure reads "STEP: why" (JobMachine::FailStep).
    absl::string_view why = job.failure();
    std::string where;
    if (failed != nullptr) {
      where = absl::StrCat(" at ", StepName(failed->kind()));
      absl::ConsumePrefix(&why, absl::StrCat(StepName(failed->kind()), ": "));
    }
    absl::StrAppend(
        &html, "<p class=\"failure\" id=\"failure\">",
        job.state() == v1::JOB_STATE_ABORTED ? "Aborted" : "Failed", where,
        ": ", HtmlEscape(why), "</p>\n");
  }

  // -- timeline
  std::vector<std::string> steps_json;
  html += "<h2>Timeline</h2>\n<table id=\"steps\">\n";
  html += Row({"step", "state", "started (UTC)", "duration [s]", "result",
               "records"},
              "th");
  for (const v1::JobStep& s : job.steps()) {
    const double seconds = StepSeconds(s);
    std::vector<std::string> produced(s.produced().begin(), s.produced().end());
    std::vector<std::string> produced_json;
    for (const std::string& p : produced) produced_json.push_back(JsonString(p));
    steps_json.push_back(JsonObject()
                             .Str("kind", StepName(s.kind()))
                             .Str("state", StateName(s.state()))
                             .Raw("started_at", JsonTime(s.started_at()))
                             .Raw("finished_at", JsonTime(s.finished_at()))
                             .Num("duration_s", seconds)
                             .Str("message", s.message())
                             .Raw("produced", JsonArray(produced_json))
                             .Done());
    html += Row({StepName(s.kind()),
                 absl::StrCat("<span class=\"", StateClass(s.state()), "\">",
                              StateName(s.state()), "</span>"),
                 TimeText(s.started_at()),
                 std::isfinite(seconds) ? F1(seconds) : "",
                 HtmlEscape(s.message()),
                 HtmlEscape(absl::StrJoin(produced, ", "))});
  }
  html += "</table>\n";
  html += TimelinePlot(job);
  json.Raw("steps", JsonArray(steps_json));

  // -- calibration
  html += "<h2>Calibration</h2>\n";
  JsonObject calibration;
  if (r.hand_eye_record.has_value()) {
    const v1::CalibrationRecord& rec = *r.hand_eye_record;
    const v1::HandEyeCalibration& he = rec.hand_eye();
    const std::vector<double> sb = Sigmas(he.x_world_base_covariance());
    const std::vector<double> st = Sigmas(he.x_tool_eebody_covariance());
    JsonObject j;
    j.Str("record_id", rec.id())
        .Str("method", rec.method())
        .Num("translation_rms_m", he.translation_rms_m())
        .Num("rotation_rms_rad", he.rotation_rms_rad())
        .Num("samples_used", he.samples_used())
        .Num("outliers", he.outlier_samples_size())
        .Raw("X_world_base_covariance",
             JsonNumbers({he.x_world_base_covariance().begin(),
                          he.x_world_base_covariance().end()}))
        .Raw("X_tool_eebody_covariance",
             JsonNumbers({he.x_tool_eebody_covariance().begin(),
                          he.x_tool_eebody_covariance().end()}));
    absl::StrAppend(&html, "<h3>Hand-eye: ", HtmlEscape(rec.id()), "</h3>\n",
                    "<table id=\"hand_eye\">\n");
    html += Row({"translation rms [mm]", F3(Mm(he.translation_rms_m()))});
    html += Row({"rotation rms [mrad]", F3(he.rotation_rms_rad() * 1e3)});
    html += Row({"samples used / outliers",
                 absl::StrCat(he.samples_used(), " / ", he.outlier_samples_size())});
    if (r.hand_eye_verify.has_value()) {
      const v1::VerifyHandEyeResponse& v = *r.hand_eye_verify;
      html += Row({"verified (reused record)",
                   absl::StrFormat("%s: translation rms %.3f mm, rotation rms "
                                   "%.3f mrad over %d poses",
                                   v.passed() ? "passed" : "FAILED",
                                   Mm(v.translation_rms_m()),
                                   v.rotation_rms_rad() * 1e3,
                                   v.residuals_size())});
      j.Raw("verify", JsonObject()
                          .Bool("passed", v.passed())
                          .Num("translation_rms_m", v.translation_rms_m())
                          .Num("rotation_rms_rad", v.rotation_rms_rad())
                          .Num("poses", v.residuals_size())
                          .Done());
    }
    if (r.hand_eye_solve.has_value()) {
      double worst = 0;
      for (const auto& res : r.hand_eye_solve->residuals()) {
        if (!res.outlier()) worst = std::max(worst, res.translation_m());
      }
      html += Row({"largest residual of a kept sample [mm]", F3(Mm(worst))});
      html += Row({"noise scale", F2(r.hand_eye_solve->diagnostics().noise_scale())});
      j.Num("largest_sample_residual_m", worst)
          .Num("noise_scale", r.hand_eye_solve->diagnostics().noise_scale());
    }
    html += "</table>\n";
    if (!sb.empty() || !st.empty()) {
      html += "<table id=\"hand_eye_sigma\">\n";
      html += Row({"1-sigma", "x [mm]", "y [mm]", "z [mm]", "rx [mrad]",
                   "ry [mrad]", "rz [mrad]"},
                  "th");
      for (const auto& [name, s] :
           {std::pair<const char*, const std::vector<double>&>{"X_world_base", sb},
            {"X_tool_eebody", st}}) {
        if (s.empty()) continue;
        std::vector<std::string> cells = {name};
        for (double v : s) cells.push_back(F3(v));
        html += Row(cells);
      }
      html += "</table>\n";
    } else {
      html += "<p class=\"note\">The hand-eye record has no covariance.</p>\n";
    }
    calibration.Raw("hand_eye", j.Done());
  } else {
    html += "<p class=\"note\">No hand-eye record (the job did not reach "
            "HAND_EYE's end).</p>\n";
  }
  const v1::ProbeTipCalibration* tip =
      r.probe_tip_solve.has_value()    ? &r.probe_tip_solve->result()
      : r.probe_tip_record.has_value() ? &r.probe_tip_record->probe_tip()
                                       : nullptr;
  if (tip != nullptr) {
    const std::string id = r.probe_tip_solve.has_value()
                               ? r.probe_tip_solve->record().id()
                               : r.probe_tip_record->id();
    JsonObject j;
    j.Str("record_id", id)
        .Str("probe_body", tip->probe_body())
        .Num("rms_3d_m", tip->rms_3d_m())
        .Num("samples_used", tip->samples_used())
        .Num("rotation_range_rad", tip->rotation_range_rad());
    absl::StrAppend(&html, "<h3>Probe tip: ", HtmlEscape(id), "</h3>\n",
                    "<table id=\"probe_tip\">\n");
    html += Row({"probe body", HtmlEscape(tip->probe_body())});
    html += Row({"tip error rms [mm]", F3(Mm(tip->rms_3d_m()))});
    html += Row({"samples used", absl::StrCat(tip->samples_used())});
    html += Row({"rotation range [deg]", F1(Deg(tip->rotation_range_rad()))});
    if (r.probe_tip_solve.has_value()) {
      html += Row({"residual sigma [mm]",
                   F3(Mm(r.probe_tip_solve->residual_sigma_m()))});
      j.Num("residual_sigma_m", r.probe_tip_solve->residual_sigma_m());
    }
    html += "</table>\n";
    calibration.Raw("probe_tip", j.Done());
  } else {
    html += "<p class=\"note\">No probe tip record.</p>\n";
  }
  json.Raw("calibration", calibration.Done());

  // -- Table 3
  html += "<h2>Hole matching errors (Table 3)</h2>\n";
  if (r.registration.has_value()) {
    const v1::RegisterPointSetsResponse& reg = *r.registration;
    const Axes3 sum = HoleErrorSummary(reg);
    html += "<table id=\"table3\">\n";
    html += Row({"hole", "X [mm]", "Y [mm]", "Z [mm]", "|e| [mm]", ""}, "th");
    std::vector<std::string> holes;
    for (const v1::HoleMatchError& e : reg.errors()) {
      html += Row({HtmlEscape(e.name()), F1(Mm(e.error().x())),
                   F1(Mm(e.error().y())), F1(Mm(e.error().z())),
                   F2(Mm(e.distance_m())), e.outlier() ? "outlier" : ""});
      holes.push_back(JsonObject()
                          .Str("name", e.name())
                          .Num("x_m", e.error().x())
                          .Num("y_m", e.error().y())
                          .Num("z_m", e.error().z())
                          .Num("distance_m", e.distance_m())
                          .Bool("outlier", e.outlier())
                          .Done());
    }
    html += Row({"<b>max |.|</b>", F1(sum.max_abs[0]), F1(sum.max_abs[1]),
                 F1(sum.max_abs[2]), F2(Mm(reg.max_distance_m())), ""});
    html += Row({"<b>rms</b>", F2(sum.rms[0]), F2(sum.rms[1]), F2(sum.rms[2]),
                 F2(Mm(reg.rms_3d_m())), ""});
    html += "</table>\n<p class=\"note\">Matching error of each hole couple in "
            "world (moved workpiece hole minus mount hole, paper eq. 45); max "
            "and rms over the inliers.</p>\n";
    json.Raw("hole_errors",
             JsonObject()
                 .Raw("holes", JsonArray(holes))
                 .Raw("max_abs_m", JsonNumbers({sum.max_abs[0] / 1e3,
                                                sum.max_abs[1] / 1e3,
                                                sum.max_abs[2] / 1e3}))
                 .Raw("rms_m", JsonNumbers({sum.rms[0] / 1e3, sum.rms[1] / 1e3,
                                            sum.rms[2] / 1e3}))
                 .Num("rms_3d_m", reg.rms_3d_m())
                 .Num("max_distance_m", reg.max_distance_m())
                 .Done());
  } else {
    html += "<p class=\"note\">No registration (the job did not reach "
            "COMPUTE_TARGET).</p>\n";
    json.Raw("hole_errors", "null");
  }

  // -- go/no-go
  html += "<h2>Go/no-go</h2>\n";
  {
    std::vector<std::string> lines;
    for (absl::string_view l : absl::StrSplit(r.go_no_go, '\n', absl::SkipEmpty())) {
      lines.push_back(std::string(l));
    }
    std::vector<std::string> lines_json;
    for (const std::string& l : lines) lines_json.push_back(JsonString(l));
    JsonObject g;
    g.Raw("lines", JsonArray(lines_json));
    if (r.target.has_value()) {
      const v1::KukaFrame& k = r.target->kuka_target();
      g.Bool("reachable", r.target->reachable())
          .Raw("kuka_target_mm_deg",
               JsonNumbers({Mm(k.x()), Mm(k.y()), Mm(k.z()), Deg(k.a()),
                            Deg(k.b()), Deg(k.c())}));
    }
    json.Raw("go_no_go", g.Done());
    if (lines.empty()) {
      html += "<p class=\"note\">No go/no-go (the job did not reach it).</p>\n";
    } else {
      absl::StrAppend(&html, "<ul id=\"go_no_go\">\n");
      for (const std::string& l : lines) {
        absl::StrAppend(&html, "<li>", HtmlEscape(l), "</li>\n");
      }
      html += "</ul>\n";
    }
    if (r.target.has_value()) {
      const v1::KukaFrame& k = r.target->kuka_target();
      absl::StrAppendFormat(
          &html,
          "<p>Target (KUKA X Y Z [mm] A B C [deg]): %.1f %.1f %.1f %.1f %.1f "
          "%.1f, %s</p>\n",
          Mm(k.x()), Mm(k.y()), Mm(k.z()), Deg(k.a()), Deg(k.b()), Deg(k.c()),
          r.target->reachable()
              ? "reachable"
              : HtmlEscape(absl::StrCat("not reachable: ",
                                        r.target->unreachable_reason())));
    }
  }

  // -- approach and insertion (Fig. 11)
  html += "<h2>Approach and insertion (Fig. 11)</h2>\n";
  if (!r.approach.empty()) {
    const v1::ApproachEvent& last = r.approach.back();
    absl::StrAppendFormat(
        &html,
        "<p id=\"approach\">Approach: %d samples, %s, lateral error %.2f mm, "
        "%.1f mm to go.</p>\n",
        static_cast<int>(r.approach.size()),
        last.contact() ? "contact" : "no contact", Mm(last.lateral_error_m()),
        Mm(last.remaining_m()));
    json.Raw("approach", JsonObject()
                             .Num("samples", r.approach.size())
                             .Bool("contact", last.contact())
                             .Num("lateral_error_m", last.lateral_error_m())
                             .Num("remaining_m", last.remaining_m())
                             .Done());
  } else {
    json.Raw("approach", "null");
  }
  if (!r.insert.empty()) {
    const InsertSeries s = Series(r.insert);
    const v1::InsertEvent& last = r.insert.back();
    const std::string why =
        last.seated()
            ? "seated"
            : absl::StrFormat("not seated: the insertion ended in phase \"%s\" "
                              "at depth %.1f mm",
                              last.phase(), Mm(last.depth_m()));
    absl::StrAppendFormat(
        &html,
        "<p id=\"insert\" class=\"%s\">Insertion: %s. %d samples over %.2f s, "
        "depth %.1f mm, peak |F| %.1f N, final F (%.1f, %.1f, %.1f) N.</p>\n",
        last.seated() ? "ok" : "bad", HtmlEscape(why), s.samples, s.t.back(),
        Mm(last.depth_m()), s.peak_force_n, last.f_tool().force().x(),
        last.f_tool().force().y(), last.f_tool().force().z());
    // The seat depth the job gave the law, against where it ended: seated,
    // the difference is the registered target's error along the axis (the
    // seat depth counts from the pose at contact, the insertion's depth
    // from the setpoint it started at).
    const double seat_depth_m =
        r.insert_request.has_value() ? r.insert_request->seat_depth_m() : 0;
    if (seat_depth_m > 0) {
      absl::StrAppendFormat(
          &html,
          "<p id=\"seat_depth\">Seat depth given: %.2f mm (the registered "
          "target along the insertion axis from the pose at contact); the "
          "insertion ended at %.2f mm, %+.2f mm from it.</p>\n",
          Mm(seat_depth_m), Mm(last.depth_m()),
          Mm(last.depth_m() - seat_depth_m));
    }
    if (s.samples > kMaxPlotPoints) {
      absl::StrAppendFormat(&html,
                            "<p class=\"note\">%d of the %d samples plotted "
                            "(evenly spaced).</p>\n",
                            static_cast<int>(s.t.size()), s.samples);
    }
    html += "<h3>(a) force and linear velocity in \"tool\"</h3>\n";
    html += LinePlot("fig11a_force", "F in tool", "F [N]", s.t, s.f,
                     {"Fx", "Fy", "Fz"});
    html += LinePlot("fig11a_velocity", "V in tool", "V [mm/s]", s.t, s.v,
                     {"Vx", "Vy", "Vz"});
    html += "<h3>(b) torque and angular velocity in \"tool\"</h3>\n";
    html += LinePlot("fig11b_torque", "T in tool", "T [N·m]", s.t, s.torque,
                     {"Tx", "Ty", "Tz"});
    html += LinePlot("fig11b_angular", "W in tool", "W [deg/s]", s.t, s.w,
                     {"Wx", "Wy", "Wz"});
    auto axes = [](const std::array<std::vector<double>, 3>& a, double scale) {
      std::vector<std::string> out;
      for (const auto& c : a) {
        std::vector<double> v = c;
        for (double& x : v) x *= scale;
        out.push_back(JsonNumbers(v));
      }
      return JsonArray(out);
    };
    JsonObject insertion;
    insertion.Num("samples", s.samples)
        .Bool("seated", last.seated())
        .Str("result", why)
        .Str("last_phase", last.phase())
        .Num("depth_m", last.depth_m());
    if (seat_depth_m > 0) insertion.Num("seat_depth_m", seat_depth_m);
    json.Raw("insertion",
             insertion.Num("peak_force_n", s.peak_force_n)
                 .Raw("t_s", JsonNumbers(s.t))
                 .Raw("F_tool_n", axes(s.f, 1))
                 .Raw("T_tool_nm", axes(s.torque, 1))
                 .Raw("V_tool_m_s", axes(s.v, 1e-3))
                 .Raw("W_tool_rad_s", axes(s.w, kPi / 180))
                 .Done());
  } else {
    html += absl::StrCat(
        "<p class=\"note\" id=\"insert\">No insertion: ",
        failed != nullptr
            ? HtmlEscape(absl::StrCat("the job stopped at ",
                                      StepName(failed->kind()), " before INSERT"))
            : "the job has not reached INSERT",
        ".</p>\n");
    json.Raw("insertion", "null");
  }
  html += "</body>\n</html>\n";
  return {json.Done() + "\n", html};
}

}  // namespace visforce::coordinator
