// The report of one assembly job: JSON for machines and one self-contained
// HTML page for people (inline SVG, inline CSS, no script, no network).
// Pure: input the job and the records its steps stored, output text.
//
// Contents: the steps' timeline; where and why a failed job stopped; the
// calibration used (record ids, residuals, the hand-eye covariance as
// 1-sigma per axis); the hole matching errors as the paper's Table 3 (X/Y/Z
// per hole in mm, the largest |.| and the rms per axis); the go/no-go
// figures; the insertion as the paper's Fig. 11 (F and V, T and W in "tool"
// against time, from motion's InsertEvents: time from their host clock,
// else wall clock, else the RSI IPOC in ms) and whether it seated.
//
// A job that has not ended is reported as it stands (the report says so).
// Every string from the job or its records is escaped in the HTML and in
// the JSON.
#ifndef VISFORCE_LIBS_COORDINATOR_JOB_REPORT_H_
#define VISFORCE_LIBS_COORDINATOR_JOB_REPORT_H_

#include <optional>
#include <string>
#include <vector>

#include "absl/strings/string_view.h"
#include "visforce/v1/calibration.pb.h"
#include "visforce/v1/common.pb.h"
#include "visforce/v1/coordinator.pb.h"
#include "visforce/v1/motion.pb.h"
#include "visforce/v1/planning.pb.h"

namespace visforce::coordinator {

// What the job store keeps of a job (services/coordinator/job_runner.h
// names the records); absent records leave their section saying so.
struct JobRecord {
  v1::Job job;
  // HAND_EYE: the record used, and the solve (calibrated) or the check
  // (reused) behind it.
  std::optional<v1::CalibrationRecord> hand_eye_record;
  std::optional<v1::SolveHandEyeResponse> hand_eye_solve;
  std::optional<v1::VerifyHandEyeResponse> hand_eye_verify;
  // PROBE_CALIBRATION: the record used (reused), or the pivot solve.
  std::optional<v1::CalibrationRecord> probe_tip_record;
  std::optional<v1::SolvePivotResponse> probe_tip_solve;
  // COMPUTE_TARGET.
  std::optional<v1::RegisterPointSetsResponse> registration;
  std::optional<v1::TargetPose> target;
  std::string go_no_go;  // the go/no-go's lines, as stored
  // APPROACH and INSERT: motion's streams, in order.
  std::vector<v1::ApproachEvent> approach;
  std::vector<v1::InsertEvent> insert;
  // The Insert request the job sent (absent in records from before it was
  // kept): the seat depth it gave the law.
  std::optional<v1::InsertRequest> insert_request;
};

struct JobReport {
  std::string json;
  std::string html;
};

// Fig. 11 plots at most this many points per curve (the JSON's series too):
// longer insertions are decimated evenly, first and last sample kept.
inline constexpr int kMaxPlotPoints = 1500;

JobReport BuildJobReport(const JobRecord& record);

// For HTML text and attribute values: & < > " ' as entities.
std::string HtmlEscape(absl::string_view text);
// A JSON string literal (quotes included); control characters as \u00XX.
std::string JsonString(absl::string_view text);

}  // namespace visforce::coordinator

#endif  // VISFORCE_LIBS_COORDINATOR_JOB_REPORT_H_
