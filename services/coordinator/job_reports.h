// The reports of visforce-coordinator's jobs: the job record as the job
// store keeps it (job_runner.h names the records), built into a report by
// libs/coordinator/job_report.h and written to the report directory.
#ifndef VISFORCE_SERVICES_COORDINATOR_JOB_REPORTS_H_
#define VISFORCE_SERVICES_COORDINATOR_JOB_REPORTS_H_

#include <string>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "libs/coordinator/job_report.h"
#include "services/coordinator/job_store.h"
#include "visforce/v1/coordinator.pb.h"

namespace visforce::coordinator {

// `job` with the records its steps stored (absent ones stay empty).
// DATA_LOSS naming the record if one does not parse.
absl::StatusOr<JobRecord> LoadJobRecord(const JobStore& store,
                                        const v1::Job& job);

// DIR/JOB_ID.html (the JSON beside it, .json).
std::string ReportPath(absl::string_view dir, absl::string_view job_id);

// Builds the report of `job` and writes both files under `dir` (created if
// missing; each file written whole, then renamed into place). Returns the
// HTML's path; errors name the file.
absl::StatusOr<std::string> WriteJobReport(const JobStore& store,
                                           const v1::Job& job,
                                           const std::string& dir);

}  // namespace visforce::coordinator

#endif  // VISFORCE_SERVICES_COORDINATOR_JOB_REPORTS_H_
