// The job store of visforce-coordinator: one SQLite file, kept by the rules
// of libs/store/sqlite_db.h (WAL + synchronous=FULL, checkpointed after
// every write, checked at open, backed up online).
//
// Jobs (the whole v1::Job, written on every transition), their events
// (per-job seq from 1) and their records (every measurement and result a
// step used or produced, e.g. "registration" -> RegisterPointSetsResponse,
// "insert" -> the Insert stream): a transition and its event are one
// transaction, written BEFORE the worker acts on it.
//
// Thread-safe: one connection, serialized by a mutex.
#ifndef VISFORCE_SERVICES_COORDINATOR_JOB_STORE_H_
#define VISFORCE_SERVICES_COORDINATOR_JOB_STORE_H_

#include <cstdint>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/time.h"
#include "libs/store/sqlite_db.h"
#include "visforce/v1/coordinator.pb.h"

namespace visforce::coordinator {

struct JobPage {
  std::vector<v1::Job> jobs;    // newest first
  std::string next_page_token;  // empty at the end
};

struct CreateResult {
  v1::Job job;
  bool created = false;  // false: request_id seen before, the first job
};

class JobStore {
 public:
  static constexpr uint32_t kDefaultPageSize = 50;
  static constexpr uint32_t kMaxPageSize = 1000;
  static constexpr size_t kMaxRecordBytes = 64 << 20;

  // Errors as store::SqliteDb::Open, naming the path.
  static absl::StatusOr<std::unique_ptr<JobStore>> Open(const std::string& path);
  ~JobStore();
  JobStore(const JobStore&) = delete;
  JobStore& operator=(const JobStore&) = delete;

  const std::string& path() const { return path_; }

  // A new job "job-NNNNNN" (CREATED) with its first event, or, for a
  // request_id seen before, the job created then. ALREADY_EXISTS naming
  // request_id if that job had another spec. The spec is checked by the
  // caller (ValidateSpec).
  absl::StatusOr<CreateResult> Create(const v1::JobSpec& spec,
                                      absl::string_view request_id,
                                      absl::Time now);

  // Writes `job` and appends `events` (their seq assigned here) in one
  // transaction; returns the events as stored. NOT_FOUND for an unknown id.
  absl::StatusOr<std::vector<v1::JobEvent>> Commit(
      const v1::Job& job, std::vector<v1::JobEvent> events);

  // A record of a job under `name` (replaced if present): a serialized
  // message, or text.
  absl::Status PutRecord(absl::string_view job_id, absl::string_view name,
                         absl::string_view bytes);
  // NOT_FOUND naming the record.
  absl::StatusOr<std::string> GetRecord(absl::string_view job_id,
                                        absl::string_view name) const;

  // NOT_FOUND naming job_id (and saying where to look).
  absl::StatusOr<v1::Job> Get(absl::string_view id) const;
  // Newest first; `state` UNSPECIFIED = all. page_size 0 = 50, at most
  // 1000, and a page stops before store::PageBytes::kMaxPageBytes;
  // page_token "" or a next_page_token (else INVALID_ARGUMENT).
  absl::StatusOr<JobPage> List(v1::JobState state, uint32_t page_size,
                               absl::string_view page_token) const;
  // Events of `id` with seq >= from_seq, in order.
  absl::StatusOr<std::vector<v1::JobEvent>> Events(absl::string_view id,
                                                   uint64_t from_seq) const;

  // At start-up: every job RUNNING or WAITING_FOR_OPERATOR is marked
  // FAILED "interrupted" with its last step (JobMachine::Interrupt), and
  // returned, so that the caller stops the robot.
  absl::StatusOr<std::vector<v1::Job>> InterruptUnfinished(absl::Time now);

  absl::Status Backup(const std::string& dest_path) const;

 private:
  JobStore(std::string path, std::unique_ptr<store::SqliteDb> db)
      : path_(std::move(path)), db_(std::move(db)) {}
  absl::StatusOr<v1::Job> GetLocked(absl::string_view id) const
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  absl::StatusOr<std::vector<v1::JobEvent>> CommitLocked(
      const v1::Job& job, std::vector<v1::JobEvent> events)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);

  const std::string path_;
  mutable absl::Mutex mu_;
  std::unique_ptr<store::SqliteDb> db_ ABSL_GUARDED_BY(mu_);
};

}  // namespace visforce::coordinator

#endif  // VISFORCE_SERVICES_COORDINATOR_JOB_STORE_H_
