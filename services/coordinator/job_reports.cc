#include "services/coordinator/job_reports.h"

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <system_error>
#include <utility>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "services/coordinator/coordinator_options.pb.h"

namespace visforce::coordinator {
namespace {

// The record `name` parsed into `out`: true, or false if the job has none.
template <typename T>
absl::StatusOr<bool> Load(const JobStore& store, const std::string& job_id,
                          const char* name, T* out) {
  absl::StatusOr<std::string> bytes = store.GetRecord(job_id, name);
  if (absl::IsNotFound(bytes.status())) return false;
  if (!bytes.ok()) return bytes.status();
  if (!out->ParseFromString(*bytes)) {
    return absl::DataLossError(absl::StrCat("job ", job_id, ": record \"",
                                            name, "\" does not parse as ",
                                            out->GetTypeName()));
  }
  return true;
}

template <typename T>
absl::Status LoadOptional(const JobStore& store, const std::string& job_id,
                          const char* name, std::optional<T>* out) {
  T value;
  absl::StatusOr<bool> found = Load(store, job_id, name, &value);
  if (!found.ok()) return found.status();
  if (*found) *out = std::move(value);
  return absl::OkStatus();
}

absl::Status WriteWhole(const std::string& path, const std::string& text) {
  const std::string tmp = path + ".tmp";
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    out << text;
    out.close();
    if (!out) {
      return absl::InternalError(
          absl::StrCat("report: cannot write ", tmp, ": ", std::strerror(errno)));
    }
  }
  if (std::rename(tmp.c_str(), path.c_str()) != 0) {
    return absl::InternalError(absl::StrCat("report: cannot rename ", tmp,
                                            " to ", path, ": ",
                                            std::strerror(errno)));
  }
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<JobRecord> LoadJobRecord(const JobStore& store,
                                        const v1::Job& job) {
  JobRecord r;
  r.job = job;
  const std::string& id = job.id();
  for (const absl::Status& s :
       {LoadOptional(store, id, "hand_eye_record", &r.hand_eye_record),
        LoadOptional(store, id, "hand_eye", &r.hand_eye_solve),
        LoadOptional(store, id, "hand_eye_verify", &r.hand_eye_verify),
        LoadOptional(store, id, "probe_tip_record", &r.probe_tip_record),
        LoadOptional(store, id, "probe_tip", &r.probe_tip_solve),
        LoadOptional(store, id, "registration", &r.registration),
        LoadOptional(store, id, "target", &r.target)}) {
    if (!s.ok()) return s;
  }
  absl::StatusOr<std::string> go = store.GetRecord(id, "go_no_go");
  if (go.ok()) {
    r.go_no_go = *std::move(go);
  } else if (!absl::IsNotFound(go.status())) {
    return go.status();
  }
  ApproachRecord approach;
  absl::StatusOr<bool> found = Load(store, id, "approach", &approach);
  if (!found.ok()) return found.status();
  r.approach.assign(approach.events().begin(), approach.events().end());
  InsertRecord insert;
  found = Load(store, id, "insert", &insert);
  if (!found.ok()) return found.status();
  r.insert.assign(insert.events().begin(), insert.events().end());
  if (insert.has_request()) r.insert_request = insert.request();
  return r;
}

std::string ReportPath(absl::string_view dir, absl::string_view job_id) {
  return (std::filesystem::path(std::string(dir)) /
          absl::StrCat(job_id, ".html"))
      .string();
}

absl::StatusOr<std::string> WriteJobReport(const JobStore& store,
                                           const v1::Job& job,
                                           const std::string& dir) {
  absl::StatusOr<JobRecord> record = LoadJobRecord(store, job);
  if (!record.ok()) return record.status();
  const JobReport report = BuildJobReport(*record);
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec) {
    return absl::InternalError(absl::StrCat("report_dir: cannot create ", dir,
                                            ": ", ec.message()));
  }
  const std::string html = ReportPath(dir, job.id());
  const std::string json =
      (std::filesystem::path(dir) / absl::StrCat(job.id(), ".json")).string();
  if (auto s = WriteWhole(json, report.json); !s.ok()) return s;
  if (auto s = WriteWhole(html, report.html); !s.ok()) return s;
  return html;
}

}  // namespace visforce::coordinator
