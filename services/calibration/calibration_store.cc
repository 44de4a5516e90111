#include "services/calibration/calibration_store.h"

#include <sqlite3.h>

#include <limits>

#include "absl/strings/escaping.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_split.h"
#include "absl/time/clock.h"
#include "absl/time/time.h"
#include "libs/service_kit/request_limits.h"
#include "libs/store/sqlite_db.h"

namespace visforce::calibration {
namespace {

// PRAGMA application_id of our files ("VFCA"), so another program's SQLite
// file is refused instead of being written into.
constexpr int32_t kApplicationId = 0x56464341;
constexpr int kSchemaVersion = 1;

// Records are never updated or deleted; `active` points at one per kind.
constexpr char kSchema[] = R"sql(
CREATE TABLE records (
  seq INTEGER PRIMARY KEY AUTOINCREMENT,
  id TEXT NOT NULL UNIQUE,
  kind INTEGER NOT NULL,
  version INTEGER NOT NULL,
  created_at_unix_us INTEGER NOT NULL,
  created_by TEXT NOT NULL,
  note TEXT NOT NULL,
  method TEXT NOT NULL,
  result BLOB NOT NULL,   -- visforce.v1.CalibrationRecord
  inputs BLOB NOT NULL,   -- visforce.v1.CalibrationInputs
  UNIQUE (kind, version)
);
CREATE TABLE active (
  kind INTEGER PRIMARY KEY,
  record_seq INTEGER NOT NULL REFERENCES records(seq)
);
)sql";

std::string Where(const std::string& path) {
  return absl::StrCat("calibration store \"", path, "\"");
}

v1::CalibrationRecord::ResultCase ResultCaseOf(v1::CalibrationKind kind) {
  switch (kind) {
    case v1::CALIBRATION_KIND_HAND_EYE:
      return v1::CalibrationRecord::kHandEye;
    case v1::CALIBRATION_KIND_PROBE_TIP:
      return v1::CalibrationRecord::kProbeTip;
    case v1::CALIBRATION_KIND_PAYLOAD:
      return v1::CalibrationRecord::kPayload;
    default:
      return v1::CalibrationRecord::RESULT_NOT_SET;
  }
}

absl::Status CheckKindFilter(v1::CalibrationKind kind) {
  if (kind == v1::CALIBRATION_KIND_UNSPECIFIED) return absl::OkStatus();
  return CalibrationKindName(kind).status();
}

// Reads rows of (result, active) into records.
absl::StatusOr<v1::CalibrationRecord> ParseRecord(const std::string& path,
                                                  const std::string& blob,
                                                  bool active) {
  v1::CalibrationRecord record;
  if (!record.ParseFromString(blob)) {
    return absl::DataLossError(
        absl::StrCat(Where(path), ": a stored record cannot be parsed"));
  }
  record.set_active(active);
  return record;
}

constexpr char kSelectRecord[] =
    "SELECT r.result, r.inputs, a.record_seq IS NOT NULL FROM records r "
    "LEFT JOIN active a ON a.record_seq = r.seq ";

absl::StatusOr<StoredCalibration> ReadOne(const std::string& path,
                                          store::SqliteDb& db,
                                          store::Statement& st,
                                          bool include_inputs,
                                          absl::string_view what) {
  const int rc = st.Step();
  if (rc == SQLITE_DONE) return absl::NotFoundError(what);
  if (rc != SQLITE_ROW) return db.Error(rc, "read record");
  StoredCalibration out;
  absl::StatusOr<v1::CalibrationRecord> record =
      ParseRecord(path, st.Blob(0), st.Int(2) != 0);
  if (!record.ok()) return record.status();
  out.record = *std::move(record);
  if (include_inputs && !out.inputs.ParseFromString(st.Blob(1))) {
    return absl::DataLossError(absl::StrCat(Where(path), ": the inputs of \"",
                                            out.record.id(),
                                            "\" cannot be parsed"));
  }
  return out;
}

// Page tokens: web-safe base64 of "v1:<kind>:<seq of the last record>";
// opaque to clients, tied to the kind filter.
std::string EncodePageToken(v1::CalibrationKind kind, int64_t seq) {
  return absl::WebSafeBase64Escape(
      absl::StrCat("v1:", static_cast<int>(kind), ":", seq));
}

absl::StatusOr<int64_t> DecodePageToken(absl::string_view token,
                                        v1::CalibrationKind kind) {
  if (token.empty()) return std::numeric_limits<int64_t>::max();
  const absl::Status bad = absl::InvalidArgumentError(
      "page_token: not a token from ListCalibrations (pass back "
      "next_page_token unchanged, or leave it empty for the first page)");
  std::string text;
  if (!absl::WebSafeBase64Unescape(token, &text)) return bad;
  const std::vector<absl::string_view> parts = absl::StrSplit(text, ':');
  int token_kind = 0;
  int64_t seq = 0;
  if (parts.size() != 3 || parts[0] != "v1" ||
      !absl::SimpleAtoi(parts[1], &token_kind) ||
      !absl::SimpleAtoi(parts[2], &seq) || seq <= 0) {
    return bad;
  }
  if (token_kind != static_cast<int>(kind)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "page_token: issued for kind ",
        v1::CalibrationKind_Name(static_cast<v1::CalibrationKind>(token_kind)),
        ", but this request lists kind ", v1::CalibrationKind_Name(kind),
        "; keep the same kind while paging"));
  }
  return seq;
}

}  // namespace

absl::StatusOr<std::string> CalibrationKindName(v1::CalibrationKind kind) {
  switch (kind) {
    case v1::CALIBRATION_KIND_HAND_EYE:
      return std::string("hand_eye");
    case v1::CALIBRATION_KIND_PROBE_TIP:
      return std::string("probe_tip");
    case v1::CALIBRATION_KIND_PAYLOAD:
      return std::string("payload");
    case v1::CALIBRATION_KIND_UNSPECIFIED:
      return absl::InvalidArgumentError(
          "kind: CALIBRATION_KIND_UNSPECIFIED; give HAND_EYE, PROBE_TIP or "
          "PAYLOAD");
    default:
      return absl::InvalidArgumentError(absl::StrCat(
          "kind: ", static_cast<int>(kind), " is not a CalibrationKind"));
  }
}

absl::StatusOr<std::unique_ptr<CalibrationStore>> CalibrationStore::Open(
    const std::string& path) {
  store::Schema schema;
  schema.what = "calibration store";
  schema.application_id = kApplicationId;
  schema.version = kSchemaVersion;
  schema.create_sql = kSchema;
  schema.tables = {"records", "active"};
  absl::StatusOr<std::unique_ptr<store::SqliteDb>> db =
      store::SqliteDb::Open(path, schema);
  if (!db.ok()) return db.status();
  return std::unique_ptr<CalibrationStore>(
      new CalibrationStore(path, *std::move(db)));
}

CalibrationStore::~CalibrationStore() = default;

absl::Status CalibrationStore::Backup(const std::string& dest_path) const {
  absl::MutexLock lock(&mu_);
  return db_->BackupTo(dest_path);
}

absl::Status CalibrationStore::CheckText(absl::string_view created_by,
                                         absl::string_view note) {
  if (absl::Status s = service_kit::CheckLength("created_by", created_by,
                                                kMaxCreatedByBytes);
      !s.ok()) {
    return s;
  }
  return service_kit::CheckLength("note", note, kMaxNoteBytes);
}

absl::StatusOr<v1::CalibrationRecord> CalibrationStore::Add(
    const v1::CalibrationRecord& record, const v1::CalibrationInputs& inputs,
    bool activate) {
  if (absl::Status s = CheckText(record.created_by(), record.note()); !s.ok()) {
    return s;
  }
  absl::StatusOr<std::string> kind_name = CalibrationKindName(record.kind());
  if (!kind_name.ok()) return kind_name.status();
  if (record.result_case() != ResultCaseOf(record.kind())) {
    return absl::InvalidArgumentError(
        absl::StrCat("record: a ", v1::CalibrationKind_Name(record.kind()),
                     " record needs its result set (result case ",
                     static_cast<int>(record.result_case()), ")"));
  }
  const absl::Time now = absl::Now();
  const int64_t now_us = absl::ToUnixMicros(now);

  absl::MutexLock lock(&mu_);
  store::Transaction tx(*db_);
  if (!tx.status().ok()) return tx.status();

  store::Statement max_version(*db_,
                        "SELECT COALESCE(MAX(version), 0) FROM records WHERE "
                        "kind = ?1");
  if (!max_version.status().ok()) return max_version.status();
  max_version.Bind(1, static_cast<int64_t>(record.kind()));
  if (int rc = max_version.Step(); rc != SQLITE_ROW) {
    return db_->Error(rc, "read the latest version");
  }
  const int64_t version = max_version.Int(0) + 1;

  v1::CalibrationRecord stored = record;
  stored.set_id(absl::StrFormat("%s-%06d", *kind_name, version));
  stored.set_version(static_cast<uint32_t>(version));
  stored.mutable_created_at()->set_seconds(now_us / 1000000);
  stored.mutable_created_at()->set_nanos(
      static_cast<int32_t>(now_us % 1000000) * 1000);
  stored.set_active(false);  // kept in the active table, not the blob

  store::Statement insert(*db_,
                   "INSERT INTO records (id, kind, version, created_at_unix_us,"
                   " created_by, note, method, result, inputs) VALUES (?1, ?2,"
                   " ?3, ?4, ?5, ?6, ?7, ?8, ?9)");
  if (!insert.status().ok()) return insert.status();
  insert.Bind(1, stored.id());
  insert.Bind(2, static_cast<int64_t>(stored.kind()));
  insert.Bind(3, version);
  insert.Bind(4, now_us);
  insert.Bind(5, stored.created_by());
  insert.Bind(6, stored.note());
  insert.Bind(7, stored.method());
  insert.BindBlob(8, stored.SerializeAsString());
  insert.BindBlob(9, inputs.SerializeAsString());
  if (int rc = insert.Step(); rc != SQLITE_DONE) {
    return db_->Error(rc, "insert record");
  }
  const int64_t seq = sqlite3_last_insert_rowid(db_->raw());

  if (activate) {
    store::Statement upsert(*db_,
                     "INSERT INTO active (kind, record_seq) VALUES (?1, ?2) "
                     "ON CONFLICT (kind) DO UPDATE SET "
                     "record_seq = excluded.record_seq");
    if (!upsert.status().ok()) return upsert.status();
    upsert.Bind(1, static_cast<int64_t>(stored.kind()));
    upsert.Bind(2, seq);
    if (int rc = upsert.Step(); rc != SQLITE_DONE) {
      return db_->Error(rc, "activate record");
    }
  }
  if (absl::Status s = tx.Commit(); !s.ok()) return s;
  stored.set_active(activate);
  return stored;
}

absl::StatusOr<StoredCalibration> CalibrationStore::Get(
    absl::string_view id, bool include_inputs) const {
  absl::MutexLock lock(&mu_);
  store::Statement st(*db_, absl::StrCat(kSelectRecord, "WHERE r.id = ?1"));
  if (!st.status().ok()) return st.status();
  st.Bind(1, std::string(id));
  return ReadOne(
      path_, *db_, st, include_inputs,
      absl::StrCat("no calibration record \"", service_kit::Echo(id), "\""));
}

absl::StatusOr<StoredCalibration> CalibrationStore::GetActive(
    v1::CalibrationKind kind, bool include_inputs) const {
  absl::StatusOr<std::string> name = CalibrationKindName(kind);
  if (!name.ok()) return name.status();
  absl::MutexLock lock(&mu_);
  store::Statement st(*db_, absl::StrCat(kSelectRecord, "WHERE a.kind = ?1"));
  if (!st.status().ok()) return st.status();
  st.Bind(1, static_cast<int64_t>(kind));
  return ReadOne(path_, *db_, st, include_inputs,
                 absl::StrCat("no ", *name, " calibration is active"));
}

absl::StatusOr<v1::CalibrationRecord> CalibrationStore::Activate(
    absl::string_view id) {
  absl::MutexLock lock(&mu_);
  store::Transaction tx(*db_);
  if (!tx.status().ok()) return tx.status();
  store::Statement find(*db_, "SELECT seq, kind, result FROM records WHERE id = ?1");
  if (!find.status().ok()) return find.status();
  find.Bind(1, std::string(id));
  const int rc = find.Step();
  if (rc == SQLITE_DONE) {
    return absl::NotFoundError(
        absl::StrCat("no calibration record \"", service_kit::Echo(id), "\""));
  }
  if (rc != SQLITE_ROW) return db_->Error(rc, "find record");
  absl::StatusOr<v1::CalibrationRecord> record =
      ParseRecord(path_, find.Blob(2), true);
  if (!record.ok()) return record.status();

  store::Statement upsert(*db_,
                   "INSERT INTO active (kind, record_seq) VALUES (?1, ?2) "
                   "ON CONFLICT (kind) DO UPDATE SET "
                   "record_seq = excluded.record_seq");
  if (!upsert.status().ok()) return upsert.status();
  upsert.Bind(1, find.Int(1));
  upsert.Bind(2, find.Int(0));
  if (int urc = upsert.Step(); urc != SQLITE_DONE) {
    return db_->Error(urc, "activate record");
  }
  if (absl::Status s = tx.Commit(); !s.ok()) return s;
  return record;
}

absl::StatusOr<CalibrationPage> CalibrationStore::List(
    v1::CalibrationKind kind, uint32_t page_size,
    absl::string_view page_token) const {
  if (absl::Status s = CheckKindFilter(kind); !s.ok()) return s;
  absl::StatusOr<int64_t> before = DecodePageToken(page_token, kind);
  if (!before.ok()) return before.status();
  if (page_size == 0) page_size = kDefaultPageSize;
  if (page_size > kMaxPageSize) page_size = kMaxPageSize;

  absl::MutexLock lock(&mu_);
  store::Statement st(*db_, absl::StrCat("SELECT r.result, r.inputs, a.record_seq IS "
                                 "NOT NULL, r.seq FROM records r LEFT JOIN "
                                 "active a ON a.record_seq = r.seq WHERE "
                                 "(?1 = 0 OR r.kind = ?1) AND r.seq < ?2 "
                                 "ORDER BY r.seq DESC LIMIT ?3"));
  if (!st.status().ok()) return st.status();
  st.Bind(1, static_cast<int64_t>(kind));
  st.Bind(2, *before);
  st.Bind(3, static_cast<int64_t>(page_size) + 1);  // one more: is there more?
  CalibrationPage page;
  store::PageBytes page_bytes;
  int64_t last_seq = 0;
  for (;;) {
    const int rc = st.Step();
    if (rc == SQLITE_DONE) break;
    if (rc != SQLITE_ROW) return db_->Error(rc, "list records");
    if (page.records.size() == page_size) {
      page.next_page_token = EncodePageToken(kind, last_seq);
      break;
    }
    absl::StatusOr<v1::CalibrationRecord> record =
        ParseRecord(path_, st.Blob(0), st.Int(2) != 0);
    if (!record.ok()) return record.status();
    if (!page_bytes.Take(record->ByteSizeLong())) {
      page.next_page_token = EncodePageToken(kind, last_seq);
      break;
    }
    page.records.push_back(*std::move(record));
    last_seq = st.Int(3);
  }
  return page;
}

absl::StatusOr<int64_t> CalibrationStore::Count(
    v1::CalibrationKind kind) const {
  if (absl::Status s = CheckKindFilter(kind); !s.ok()) return s;
  absl::MutexLock lock(&mu_);
  store::Statement st(*db_, "SELECT COUNT(*) FROM records WHERE (?1 = 0 OR kind = ?1)");
  if (!st.status().ok()) return st.status();
  st.Bind(1, static_cast<int64_t>(kind));
  if (int rc = st.Step(); rc != SQLITE_ROW) {
    return db_->Error(rc, "count records");
  }
  return st.Int(0);
}

}  // namespace visforce::calibration
