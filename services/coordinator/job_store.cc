#include "services/coordinator/job_store.h"

#include <sqlite3.h>

#include <limits>

#include "absl/strings/escaping.h"
#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/strip.h"
#include "google/protobuf/util/message_differencer.h"
#include "libs/coordinator/job_machine.h"

namespace visforce::coordinator {
namespace {

// PRAGMA application_id of our files ("VFJB").
constexpr int32_t kApplicationId = 0x56464A42;
constexpr int kSchemaVersion = 1;

constexpr char kSchema[] = R"sql(
CREATE TABLE jobs (
  seq INTEGER PRIMARY KEY AUTOINCREMENT,
  id TEXT NOT NULL UNIQUE,
  request_id TEXT UNIQUE,  -- NULL when the client gave none
  state INTEGER NOT NULL,
  created_at_unix_us INTEGER NOT NULL,
  job BLOB NOT NULL  -- visforce.v1.Job
);
CREATE TABLE events (
  job_id TEXT NOT NULL,
  seq INTEGER NOT NULL,
  event BLOB NOT NULL,  -- visforce.v1.JobEvent
  PRIMARY KEY (job_id, seq)
);
CREATE TABLE records (
  job_id TEXT NOT NULL,
  name TEXT NOT NULL,
  record BLOB NOT NULL,
  PRIMARY KEY (job_id, name)
);
)sql";

std::string NotFound(absl::string_view id) {
  return absl::StrCat("job_id: no job \"", absl::CHexEscape(id.substr(0, 80)),
                      "\"; see ListJobs");
}

template <typename M>
absl::StatusOr<M> Parse(const store::SqliteDb& db, const std::string& blob,
                        absl::string_view what) {
  M m;
  if (!m.ParseFromString(blob)) {
    return absl::DataLossError(
        absl::StrCat(db.Where(), ": a stored ", what, " cannot be parsed"));
  }
  return m;
}

}  // namespace

absl::StatusOr<std::unique_ptr<JobStore>> JobStore::Open(
    const std::string& path) {
  store::Schema schema;
  schema.what = "job store";
  schema.application_id = kApplicationId;
  schema.version = kSchemaVersion;
  schema.create_sql = kSchema;
  schema.tables = {"jobs", "events", "records"};
  absl::StatusOr<std::unique_ptr<store::SqliteDb>> db =
      store::SqliteDb::Open(path, schema);
  if (!db.ok()) return db.status();
  return std::unique_ptr<JobStore>(new JobStore(path, *std::move(db)));
}

JobStore::~JobStore() = default;

absl::Status JobStore::Backup(const std::string& dest_path) const {
  absl::MutexLock lock(&mu_);
  return db_->BackupTo(dest_path);
}

absl::StatusOr<CreateResult> JobStore::Create(const v1::JobSpec& spec,
                                              absl::string_view request_id,
                                              absl::Time now) {
  absl::MutexLock lock(&mu_);
  store::Transaction tx(*db_);
  if (!tx.status().ok()) return tx.status();
  if (!request_id.empty()) {
    store::Statement seen(*db_, "SELECT job FROM jobs WHERE request_id = ?1");
    if (!seen.status().ok()) return seen.status();
    seen.Bind(1, request_id);
    const int rc = seen.Step();
    if (rc == SQLITE_ROW) {
      absl::StatusOr<v1::Job> job = Parse<v1::Job>(*db_, seen.Blob(0), "job");
      if (!job.ok()) return job.status();
      if (!google::protobuf::util::MessageDifferencer::Equals(
              job->spec(), WithDefaults(spec))) {
        return absl::AlreadyExistsError(absl::StrCat(
            "request_id: \"", request_id, "\" created ", job->id(),
            " with another spec; use a new request_id for a new job"));
      }
      return CreateResult{*std::move(job), false};
    }
    if (rc != SQLITE_DONE) return db_->Error(rc, "look up request_id");
  }
  absl::StatusOr<int64_t> next =
      db_->QueryInt("SELECT COALESCE(MAX(seq), 0) + 1 FROM jobs");
  if (!next.ok()) return next.status();
  const std::string id = absl::StrFormat("job-%06d", *next);
  v1::Job job = NewJob(id, spec, now);
  store::Statement insert(
      *db_,
      "INSERT INTO jobs (seq, id, request_id, state, created_at_unix_us, job)"
      " VALUES (?1, ?2, ?3, ?4, ?5, ?6)");
  if (!insert.status().ok()) return insert.status();
  insert.Bind(1, *next);
  insert.Bind(2, id);
  if (!request_id.empty()) insert.Bind(3, request_id);
  insert.Bind(4, static_cast<int64_t>(job.state()));
  insert.Bind(5, absl::ToUnixMicros(now));
  insert.BindBlob(6, job.SerializeAsString());
  if (absl::Status s = insert.Run("insert job"); !s.ok()) return s;
  v1::JobEvent created;
  created.set_seq(1);
  created.set_job_id(id);
  *created.mutable_time() = ToTimestamp(now);
  created.set_job_state(v1::JOB_STATE_CREATED);
  created.set_message(absl::StrCat("job created (", job.spec().hole_names_size(),
                                   " holes, ", job.spec().pin_holes_size(),
                                   " pins)"));
  store::Statement ev(*db_,
                      "INSERT INTO events (job_id, seq, event) VALUES (?1, 1, ?2)");
  if (!ev.status().ok()) return ev.status();
  ev.Bind(1, id);
  ev.BindBlob(2, created.SerializeAsString());
  if (absl::Status s = ev.Run("insert event"); !s.ok()) return s;
  if (absl::Status s = tx.Commit(); !s.ok()) return s;
  return CreateResult{std::move(job), true};
}

absl::StatusOr<std::vector<v1::JobEvent>> JobStore::Commit(
    const v1::Job& job, std::vector<v1::JobEvent> events) {
  absl::MutexLock lock(&mu_);
  return CommitLocked(job, std::move(events));
}

absl::StatusOr<std::vector<v1::JobEvent>> JobStore::CommitLocked(
    const v1::Job& job, std::vector<v1::JobEvent> events) {
  store::Transaction tx(*db_);
  if (!tx.status().ok()) return tx.status();
  store::Statement update(*db_,
                          "UPDATE jobs SET state = ?2, job = ?3 WHERE id = ?1");
  if (!update.status().ok()) return update.status();
  update.Bind(1, job.id());
  update.Bind(2, static_cast<int64_t>(job.state()));
  update.BindBlob(3, job.SerializeAsString());
  if (absl::Status s = update.Run("update job"); !s.ok()) return s;
  if (sqlite3_changes(db_->raw()) == 0) {
    return absl::NotFoundError(NotFound(job.id()));
  }
  store::Statement last(*db_,
                        "SELECT COALESCE(MAX(seq), 0) FROM events WHERE job_id = ?1");
  if (!last.status().ok()) return last.status();
  last.Bind(1, job.id());
  if (int rc = last.Step(); rc != SQLITE_ROW) {
    return db_->Error(rc, "read last event");
  }
  int64_t seq = last.Int(0);
  for (v1::JobEvent& e : events) {
    e.set_seq(static_cast<uint64_t>(++seq));
    e.set_job_id(job.id());
    store::Statement ev(
        *db_, "INSERT INTO events (job_id, seq, event) VALUES (?1, ?2, ?3)");
    if (!ev.status().ok()) return ev.status();
    ev.Bind(1, job.id());
    ev.Bind(2, seq);
    ev.BindBlob(3, e.SerializeAsString());
    if (absl::Status s = ev.Run("insert event"); !s.ok()) return s;
  }
  if (absl::Status s = tx.Commit(); !s.ok()) return s;
  return events;
}

absl::Status JobStore::PutRecord(absl::string_view job_id,
                                 absl::string_view name,
                                 absl::string_view bytes) {
  if (bytes.size() > kMaxRecordBytes) {
    return absl::ResourceExhaustedError(absl::StrCat(
        "record ", name, " of ", job_id, ": ", bytes.size(),
        " bytes, more than ", kMaxRecordBytes));
  }
  absl::MutexLock lock(&mu_);
  store::Transaction tx(*db_);
  if (!tx.status().ok()) return tx.status();
  store::Statement st(*db_,
                      "INSERT OR REPLACE INTO records (job_id, name, record) "
                      "VALUES (?1, ?2, ?3)");
  if (!st.status().ok()) return st.status();
  st.Bind(1, job_id);
  st.Bind(2, name);
  st.BindBlob(3, bytes);
  if (absl::Status s = st.Run("store record"); !s.ok()) return s;
  return tx.Commit();
}

absl::StatusOr<std::string> JobStore::GetRecord(absl::string_view job_id,
                                                absl::string_view name) const {
  absl::MutexLock lock(&mu_);
  store::Statement st(
      *db_, "SELECT record FROM records WHERE job_id = ?1 AND name = ?2");
  if (!st.status().ok()) return st.status();
  st.Bind(1, job_id);
  st.Bind(2, name);
  const int rc = st.Step();
  if (rc == SQLITE_DONE) {
    return absl::NotFoundError(
        absl::StrCat("job ", job_id, " has no record \"", name, "\""));
  }
  if (rc != SQLITE_ROW) return db_->Error(rc, "read record");
  return st.Blob(0);
}

absl::StatusOr<v1::Job> JobStore::Get(absl::string_view id) const {
  absl::MutexLock lock(&mu_);
  return GetLocked(id);
}

absl::StatusOr<v1::Job> JobStore::GetLocked(absl::string_view id) const {
  store::Statement st(*db_, "SELECT job FROM jobs WHERE id = ?1");
  if (!st.status().ok()) return st.status();
  st.Bind(1, id);
  const int rc = st.Step();
  if (rc == SQLITE_DONE) return absl::NotFoundError(NotFound(id));
  if (rc != SQLITE_ROW) return db_->Error(rc, "read job");
  return Parse<v1::Job>(*db_, st.Blob(0), "job");
}

absl::StatusOr<JobPage> JobStore::List(v1::JobState state, uint32_t page_size,
                                       absl::string_view page_token) const {
  absl::StatusOr<int64_t> before =
      store::DecodePageToken(page_token, "ListJobs");
  if (!before.ok()) return before.status();
  if (page_size == 0) page_size = kDefaultPageSize;
  if (page_size > kMaxPageSize) page_size = kMaxPageSize;
  absl::MutexLock lock(&mu_);
  store::Statement st(*db_,
                      "SELECT job, seq FROM jobs WHERE seq < ?1 AND "
                      "(?2 = 0 OR state = ?2) ORDER BY seq DESC LIMIT ?3");
  if (!st.status().ok()) return st.status();
  st.Bind(1, *before);
  st.Bind(2, static_cast<int64_t>(state));
  st.Bind(3, static_cast<int64_t>(page_size) + 1);
  JobPage page;
  store::PageBytes page_bytes;
  int64_t last_seq = 0;
  for (;;) {
    const int rc = st.Step();
    if (rc == SQLITE_DONE) break;
    if (rc != SQLITE_ROW) return db_->Error(rc, "list jobs");
    if (page.jobs.size() == page_size) {
      page.next_page_token = store::EncodePageToken(last_seq);
      break;
    }
    absl::StatusOr<v1::Job> job = Parse<v1::Job>(*db_, st.Blob(0), "job");
    if (!job.ok()) return job.status();
    if (!page_bytes.Take(job->ByteSizeLong())) {
      page.next_page_token = store::EncodePageToken(last_seq);
      break;
    }
    page.jobs.push_back(*std::move(job));
    last_seq = st.Int(1);
  }
  return page;
}

absl::StatusOr<std::vector<v1::JobEvent>> JobStore::Events(
    absl::string_view id, uint64_t from_seq) const {
  absl::MutexLock lock(&mu_);
  if (absl::StatusOr<v1::Job> job = GetLocked(id); !job.ok()) {
    return job.status();
  }
  store::Statement st(*db_,
                      "SELECT event FROM events WHERE job_id = ?1 AND seq >= ?2"
                      " ORDER BY seq");
  if (!st.status().ok()) return st.status();
  st.Bind(1, id);
  st.Bind(2, static_cast<int64_t>(
                 std::min<uint64_t>(from_seq, std::numeric_limits<int64_t>::max())));
  std::vector<v1::JobEvent> events;
  for (;;) {
    const int rc = st.Step();
    if (rc == SQLITE_DONE) break;
    if (rc != SQLITE_ROW) return db_->Error(rc, "read events");
    absl::StatusOr<v1::JobEvent> e =
        Parse<v1::JobEvent>(*db_, st.Blob(0), "event");
    if (!e.ok()) return e.status();
    events.push_back(*std::move(e));
  }
  return events;
}

absl::StatusOr<std::vector<v1::Job>> JobStore::InterruptUnfinished(
    absl::Time now) {
  absl::MutexLock lock(&mu_);
  std::vector<v1::Job> unfinished;
  {
    store::Statement st(*db_,
                        "SELECT job FROM jobs WHERE state IN (?1, ?2) ORDER BY seq");
    if (!st.status().ok()) return st.status();
    st.Bind(1, static_cast<int64_t>(v1::JOB_STATE_RUNNING));
    st.Bind(2, static_cast<int64_t>(v1::JOB_STATE_WAITING_FOR_OPERATOR));
    for (;;) {
      const int rc = st.Step();
      if (rc == SQLITE_DONE) break;
      if (rc != SQLITE_ROW) return db_->Error(rc, "find unfinished jobs");
      absl::StatusOr<v1::Job> job = Parse<v1::Job>(*db_, st.Blob(0), "job");
      if (!job.ok()) return job.status();
      unfinished.push_back(*std::move(job));
    }
  }
  for (v1::Job& job : unfinished) {
    JobMachine machine(&job);
    absl::StatusOr<v1::JobEvent> e = machine.Interrupt(now);
    if (!e.ok()) return e.status();
    if (auto s = CommitLocked(job, {*e}); !s.ok()) return s.status();
  }
  return unfinished;
}

}  // namespace visforce::coordinator
