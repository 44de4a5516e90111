#include "services/metrology/point_set_store.h"

#include <sqlite3.h>

#include <limits>

#include "absl/strings/escaping.h"
#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/strip.h"
#include "absl/time/clock.h"
#include "absl/time/time.h"

namespace visforce::metrology {
namespace {

// PRAGMA application_id of our files ("VFMT").
constexpr int32_t kApplicationId = 0x56464D54;
constexpr int kSchemaVersion = 1;

// One row per set; a replaced set is deleted and inserted anew (new seq).
constexpr char kSchema[] = R"sql(
CREATE TABLE point_sets (
  seq INTEGER PRIMARY KEY AUTOINCREMENT,
  name TEXT NOT NULL UNIQUE,
  created_at_unix_us INTEGER NOT NULL,
  probe_calibration_id TEXT NOT NULL,
  relative_to_body TEXT NOT NULL,
  point_count INTEGER NOT NULL,
  point_set BLOB NOT NULL  -- visforce.v1.PointSet
);
)sql";

absl::StatusOr<v1::PointSet> Parse(const store::SqliteDb& db,
                                   const std::string& blob) {
  v1::PointSet set;
  if (!set.ParseFromString(blob)) {
    return absl::DataLossError(
        absl::StrCat(db.Where(), ": a stored point set cannot be parsed"));
  }
  return set;
}

std::string NotFound(absl::string_view name) {
  return absl::StrCat("name: no point set \"", name,
                      "\"; see ListPointSets");
}

}  // namespace

absl::StatusOr<std::unique_ptr<PointSetStore>> PointSetStore::Open(
    const std::string& path) {
  store::Schema schema;
  schema.what = "point-set store";
  schema.application_id = kApplicationId;
  schema.version = kSchemaVersion;
  schema.create_sql = kSchema;
  schema.tables = {"point_sets"};
  absl::StatusOr<std::unique_ptr<store::SqliteDb>> db =
      store::SqliteDb::Open(path, schema);
  if (!db.ok()) return db.status();
  return std::unique_ptr<PointSetStore>(new PointSetStore(path, *std::move(db)));
}

PointSetStore::~PointSetStore() = default;

absl::Status PointSetStore::Backup(const std::string& dest_path) const {
  absl::MutexLock lock(&mu_);
  return db_->BackupTo(dest_path);
}

absl::StatusOr<v1::PointSet> PointSetStore::Put(const v1::PointSet& set,
                                                bool overwrite) {
  if (set.name().empty()) {
    return absl::InvalidArgumentError("set_name: empty; name the point set");
  }
  const int64_t now_us = absl::ToUnixMicros(absl::Now());
  v1::PointSet stored = set;
  stored.mutable_created_at()->set_seconds(now_us / 1000000);
  stored.mutable_created_at()->set_nanos(
      static_cast<int32_t>(now_us % 1000000) * 1000);

  absl::MutexLock lock(&mu_);
  store::Transaction tx(*db_);
  if (!tx.status().ok()) return tx.status();
  store::Statement existing(
      *db_, "SELECT created_at_unix_us FROM point_sets WHERE name = ?1");
  if (!existing.status().ok()) return existing.status();
  existing.Bind(1, set.name());
  const int rc = existing.Step();
  if (rc == SQLITE_ROW) {
    if (!overwrite) {
      return absl::AlreadyExistsError(absl::StrCat(
          "set_name: a point set \"", set.name(), "\" exists (stored ",
          absl::FormatTime(absl::FromUnixMicros(existing.Int(0)),
                           absl::UTCTimeZone()),
          "); set overwrite to replace it, or choose another name"));
    }
    store::Statement remove(*db_, "DELETE FROM point_sets WHERE name = ?1");
    if (!remove.status().ok()) return remove.status();
    remove.Bind(1, set.name());
    if (absl::Status s = remove.Run("replace point set"); !s.ok()) return s;
  } else if (rc != SQLITE_DONE) {
    return db_->Error(rc, "look up point set");
  }
  store::Statement insert(
      *db_,
      "INSERT INTO point_sets (name, created_at_unix_us, probe_calibration_id,"
      " relative_to_body, point_count, point_set) VALUES (?1, ?2, ?3, ?4, ?5,"
      " ?6)");
  if (!insert.status().ok()) return insert.status();
  insert.Bind(1, stored.name());
  insert.Bind(2, now_us);
  insert.Bind(3, stored.probe_calibration_id());
  insert.Bind(4, stored.relative_to_body());
  insert.Bind(5, static_cast<int64_t>(stored.points_world_size()));
  insert.BindBlob(6, stored.SerializeAsString());
  if (absl::Status s = insert.Run("insert point set"); !s.ok()) return s;
  if (absl::Status s = tx.Commit(); !s.ok()) return s;
  return stored;
}

absl::StatusOr<v1::PointSet> PointSetStore::Get(absl::string_view name) const {
  absl::MutexLock lock(&mu_);
  store::Statement st(*db_, "SELECT point_set FROM point_sets WHERE name = ?1");
  if (!st.status().ok()) return st.status();
  st.Bind(1, name);
  const int rc = st.Step();
  if (rc == SQLITE_DONE) return absl::NotFoundError(NotFound(name));
  if (rc != SQLITE_ROW) return db_->Error(rc, "read point set");
  return Parse(*db_, st.Blob(0));
}

absl::StatusOr<bool> PointSetStore::Exists(absl::string_view name) const {
  absl::MutexLock lock(&mu_);
  store::Statement st(*db_, "SELECT 1 FROM point_sets WHERE name = ?1");
  if (!st.status().ok()) return st.status();
  st.Bind(1, name);
  const int rc = st.Step();
  if (rc != SQLITE_ROW && rc != SQLITE_DONE) {
    return db_->Error(rc, "look up point set");
  }
  return rc == SQLITE_ROW;
}

absl::Status PointSetStore::Delete(absl::string_view name) {
  absl::MutexLock lock(&mu_);
  store::Transaction tx(*db_);
  if (!tx.status().ok()) return tx.status();
  store::Statement st(*db_, "DELETE FROM point_sets WHERE name = ?1");
  if (!st.status().ok()) return st.status();
  st.Bind(1, name);
  if (absl::Status s = st.Run("delete point set"); !s.ok()) return s;
  if (sqlite3_changes(db_->raw()) == 0) {
    return absl::NotFoundError(NotFound(name));
  }
  return tx.Commit();
}

absl::StatusOr<PointSetPage> PointSetStore::List(
    uint32_t page_size, absl::string_view page_token) const {
  absl::StatusOr<int64_t> before =
      store::DecodePageToken(page_token, "ListPointSets");
  if (!before.ok()) return before.status();
  if (page_size == 0) page_size = kDefaultPageSize;
  if (page_size > kMaxPageSize) page_size = kMaxPageSize;

  absl::MutexLock lock(&mu_);
  store::Statement st(*db_,
                      "SELECT point_set, seq FROM point_sets WHERE seq < ?1 "
                      "ORDER BY seq DESC LIMIT ?2");
  if (!st.status().ok()) return st.status();
  st.Bind(1, *before);
  st.Bind(2, static_cast<int64_t>(page_size) + 1);  // one more: is there more?
  PointSetPage page;
  store::PageBytes page_bytes;
  int64_t last_seq = 0;
  for (;;) {
    const int rc = st.Step();
    if (rc == SQLITE_DONE) break;
    if (rc != SQLITE_ROW) return db_->Error(rc, "list point sets");
    if (page.point_sets.size() == page_size) {
      page.next_page_token = store::EncodePageToken(last_seq);
      break;
    }
    absl::StatusOr<v1::PointSet> set = Parse(*db_, st.Blob(0));
    if (!set.ok()) return set.status();
    if (!page_bytes.Take(set->ByteSizeLong())) {
      page.next_page_token = store::EncodePageToken(last_seq);
      break;
    }
    page.point_sets.push_back(*std::move(set));
    last_seq = st.Int(1);
  }
  return page;
}

absl::StatusOr<int64_t> PointSetStore::Count() const {
  absl::MutexLock lock(&mu_);
  return db_->QueryInt("SELECT COUNT(*) FROM point_sets");
}

}  // namespace visforce::metrology
