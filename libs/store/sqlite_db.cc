#include "libs/store/sqlite_db.h"

#include <sqlite3.h>

#include <limits>
#include <utility>

#include "absl/strings/escaping.h"
#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "absl/strings/strip.h"

namespace visforce::store {
namespace {

absl::Status StatusFromCode(int rc, std::string message) {
  switch (rc & 0xff) {
    case SQLITE_BUSY:
    case SQLITE_LOCKED:
    case SQLITE_IOERR:
    case SQLITE_FULL:
    case SQLITE_CANTOPEN:
      return absl::UnavailableError(std::move(message));
    case SQLITE_CORRUPT:
    case SQLITE_NOTADB:
      return absl::DataLossError(std::move(message));
    case SQLITE_READONLY:
    case SQLITE_PERM:
      return absl::FailedPreconditionError(std::move(message));
    default:
      return absl::InternalError(std::move(message));
  }
}

// Opens `path` with `flags`; UNAVAILABLE naming `where` on failure.
absl::StatusOr<sqlite3*> OpenRaw(const std::string& path, int flags,
                                 const std::string& where) {
  sqlite3* db = nullptr;
  const int rc = sqlite3_open_v2(path.c_str(), &db, flags, nullptr);
  if (rc != SQLITE_OK) {
    const std::string reason =
        db != nullptr ? sqlite3_errmsg(db) : sqlite3_errstr(rc);
    sqlite3_close(db);
    return absl::UnavailableError(
        absl::StrCat(where, ": cannot open: ", reason,
                     " (does the file or its directory exist and is it "
                     "accessible?)"));
  }
  sqlite3_extended_result_codes(db, 1);
  sqlite3_busy_timeout(db, SqliteDb::kBusyTimeoutMs);
  return db;
}

absl::Status Backup(sqlite3* from, const std::string& from_where,
                    const std::string& dest) {
  const std::string dest_where = absl::StrCat("backup \"", dest, "\"");
  absl::StatusOr<sqlite3*> to =
      OpenRaw(dest, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE, dest_where);
  if (!to.ok()) return to.status();
  sqlite3_backup* b = sqlite3_backup_init(*to, "main", from, "main");
  if (b == nullptr) {
    absl::Status s = StatusFromCode(
        sqlite3_errcode(*to),
        absl::StrCat(dest_where, ": cannot start the backup of ", from_where,
                     ": ", sqlite3_errmsg(*to)));
    sqlite3_close(*to);
    return s;
  }
  int rc;
  // All pages in one step; on BUSY/LOCKED retry (the busy timeout of the
  // source handles writers).
  do {
    rc = sqlite3_backup_step(b, -1);
    if (rc == SQLITE_BUSY || rc == SQLITE_LOCKED) sqlite3_sleep(20);
  } while (rc == SQLITE_OK || rc == SQLITE_BUSY || rc == SQLITE_LOCKED);
  sqlite3_backup_finish(b);
  absl::Status s;
  if (rc != SQLITE_DONE) {
    s = StatusFromCode(rc, absl::StrCat(dest_where, ": backup of ", from_where,
                                        " failed: ", sqlite3_errstr(rc)));
  }
  sqlite3_close(*to);
  return s;
}

}  // namespace

absl::StatusOr<std::unique_ptr<SqliteDb>> SqliteDb::Open(
    const std::string& path, const Schema& schema) {
  const std::string where = absl::StrCat(schema.what, " \"", path, "\"");
  absl::StatusOr<sqlite3*> db = OpenRaw(
      path,
      SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE | SQLITE_OPEN_FULLMUTEX,
      where);
  if (!db.ok()) return db.status();
  std::unique_ptr<SqliteDb> out(new SqliteDb(path, *db, schema));
  if (absl::Status s = out->Init(); !s.ok()) return s;
  return out;
}

SqliteDb::~SqliteDb() {
  Checkpoint(/*truncate=*/true).IgnoreError();  // best effort at close
  sqlite3_close_v2(db_);
}

std::string SqliteDb::Where() const {
  return absl::StrCat(schema_.what, " \"", path_, "\"");
}

absl::Status SqliteDb::Error(int rc, absl::string_view what) const {
  return StatusFromCode(rc, absl::StrCat(Where(), ": ", what, ": ",
                                         sqlite3_errmsg(db_), " (",
                                         sqlite3_errstr(rc), ")"));
}

absl::Status SqliteDb::Exec(const char* sql, absl::string_view what) {
  const int rc = sqlite3_exec(db_, sql, nullptr, nullptr, nullptr);
  if (rc != SQLITE_OK) return Error(rc, what);
  return absl::OkStatus();
}

absl::StatusOr<std::string> SqliteDb::QueryText(const char* sql) {
  Statement st(*this, sql);
  if (!st.status().ok()) return st.status();
  const int rc = st.Step();
  if (rc != SQLITE_ROW) return Error(rc, sql);
  return st.Text(0);
}

absl::StatusOr<int64_t> SqliteDb::QueryInt(const char* sql) {
  Statement st(*this, sql);
  if (!st.status().ok()) return st.status();
  const int rc = st.Step();
  if (rc != SQLITE_ROW) return Error(rc, sql);
  return st.Int(0);
}

absl::Status SqliteDb::Init() {
  const std::string advice =
      absl::StrCat("point ", schema_.path_option, " at another file");
  // The first real read: a file that is not SQLite fails here.
  absl::StatusOr<std::string> mode = QueryText("PRAGMA journal_mode=WAL");
  if (!mode.ok()) {
    if (absl::IsDataLoss(mode.status())) {
      return absl::FailedPreconditionError(
          absl::StrCat(Where(), ": not a usable SQLite database (",
                       sqlite3_errmsg(db_), "); move the file aside or ",
                       advice));
    }
    if (absl::IsUnavailable(mode.status())) return mode.status();
    return absl::FailedPreconditionError(mode.status().message());
  }
  if (*mode != "wal") {
    return absl::FailedPreconditionError(absl::StrCat(
        Where(), ": cannot switch to WAL journal mode (got \"", *mode,
        "\"); put the file on a local file system"));
  }
  if (absl::Status s = Exec("PRAGMA synchronous=FULL", "set synchronous=FULL");
      !s.ok()) {
    return s;
  }
  absl::StatusOr<std::string> check = QueryText("PRAGMA quick_check");
  if (!check.ok() || *check != "ok") {
    return absl::FailedPreconditionError(absl::StrCat(
        Where(), ": the database is damaged (quick_check: ",
        check.ok() ? *check : std::string(check.status().message()),
        "); restore it from a backup (visforce store backup) or ", advice));
  }

  Transaction tx(*this);
  if (!tx.status().ok()) return tx.status();
  absl::StatusOr<int64_t> app_id = QueryInt("PRAGMA application_id");
  absl::StatusOr<int64_t> user_version = QueryInt("PRAGMA user_version");
  absl::StatusOr<int64_t> tables =
      QueryInt("SELECT COUNT(*) FROM sqlite_master WHERE type = 'table'");
  for (const absl::Status* s :
       {&app_id.status(), &user_version.status(), &tables.status()}) {
    if (!s->ok()) return *s;
  }
  if (*app_id == 0 && *user_version == 0 && *tables == 0) {
    // A new (or empty) file: create the schema.
    const std::string pragmas =
        absl::StrFormat("PRAGMA application_id = %d; PRAGMA user_version = %d;",
                        schema_.application_id, schema_.version);
    if (absl::Status s = Exec(schema_.create_sql.c_str(), "create schema");
        !s.ok()) {
      return s;
    }
    if (absl::Status s = Exec(pragmas.c_str(), "create schema"); !s.ok()) {
      return s;
    }
  } else if (*app_id != schema_.application_id) {
    return absl::FailedPreconditionError(absl::StrFormat(
        "%s: not a visforce %s (application_id 0x%08x, %d tables); %s",
        Where(), schema_.what, static_cast<uint32_t>(*app_id), *tables,
        advice));
  } else if (*user_version != schema_.version) {
    return absl::FailedPreconditionError(absl::StrFormat(
        "%s: schema version %d, this build reads version %d%s", Where(),
        *user_version, schema_.version,
        *user_version > schema_.version ? " (written by a newer visforce)"
                                        : ""));
  } else {
    for (const std::string& table : schema_.tables) {
      Statement st(*this,
                   "SELECT COUNT(*) FROM sqlite_master WHERE type = 'table' "
                   "AND name = ?1");
      if (!st.status().ok()) return st.status();
      st.Bind(1, table);
      if (int rc = st.Step(); rc != SQLITE_ROW) return Error(rc, "schema");
      if (st.Int(0) != 1) {
        return absl::FailedPreconditionError(absl::StrCat(
            Where(), ": table \"", table,
            "\" is missing; the file is damaged, restore it from a backup"));
      }
    }
  }
  if (absl::Status s = tx.Commit(); !s.ok()) return s;
  return Exec("PRAGMA foreign_keys = ON", "enable foreign keys");
}

absl::Status SqliteDb::Checkpoint(bool truncate) {
  int wal_frames = 0, checkpointed = 0;
  const int rc = sqlite3_wal_checkpoint_v2(
      db_, nullptr,
      truncate ? SQLITE_CHECKPOINT_TRUNCATE : SQLITE_CHECKPOINT_PASSIVE,
      &wal_frames, &checkpointed);
  if (rc != SQLITE_OK) return Error(rc, "checkpoint");
  ++checkpoints_;
  if (checkpointed < wal_frames) {
    // Another connection reads an older snapshot; the next one catches up.
    return absl::UnavailableError(absl::StrFormat(
        "%s: checkpoint moved %d of %d WAL frames (a reader holds the rest)",
        Where(), checkpointed, wal_frames));
  }
  return absl::OkStatus();
}

absl::Status SqliteDb::BackupTo(const std::string& dest_path) {
  return Backup(db_, Where(), dest_path);
}

Statement::Statement(SqliteDb& db, const std::string& sql) : db_(db) {
  rc_ = sqlite3_prepare_v2(db.raw(), sql.c_str(), -1, &stmt_, nullptr);
}
Statement::~Statement() { sqlite3_finalize(stmt_); }

absl::Status Statement::status() const {
  if (rc_ == SQLITE_OK || rc_ == SQLITE_ROW || rc_ == SQLITE_DONE) {
    return absl::OkStatus();
  }
  return db_.Error(rc_, "prepare");
}
void Statement::Bind(int i, int64_t v) { sqlite3_bind_int64(stmt_, i, v); }
void Statement::Bind(int i, absl::string_view v) {
  sqlite3_bind_text(stmt_, i, v.data(), static_cast<int>(v.size()),
                    SQLITE_TRANSIENT);
}
void Statement::BindBlob(int i, absl::string_view v) {
  sqlite3_bind_blob(stmt_, i, v.data(), static_cast<int>(v.size()),
                    SQLITE_TRANSIENT);
}
int Statement::Step() { return rc_ = sqlite3_step(stmt_); }
absl::Status Statement::Run(absl::string_view what) {
  const int rc = Step();
  if (rc != SQLITE_DONE) return db_.Error(rc, what);
  return absl::OkStatus();
}
int64_t Statement::Int(int col) const {
  return sqlite3_column_int64(stmt_, col);
}
std::string Statement::Text(int col) const {
  const auto* p =
      reinterpret_cast<const char*>(sqlite3_column_text(stmt_, col));
  return p == nullptr ? std::string()
                      : std::string(p, sqlite3_column_bytes(stmt_, col));
}
std::string Statement::Blob(int col) const {
  const auto* p = static_cast<const char*>(sqlite3_column_blob(stmt_, col));
  return p == nullptr ? std::string()
                      : std::string(p, sqlite3_column_bytes(stmt_, col));
}
bool Statement::IsNull(int col) const {
  return sqlite3_column_type(stmt_, col) == SQLITE_NULL;
}

Transaction::Transaction(SqliteDb& db) : db_(db) {
  status_ = db_.Exec("BEGIN IMMEDIATE", "begin transaction");
}
Transaction::~Transaction() {
  if (status_.ok() && !committed_) {
    sqlite3_exec(db_.raw(), "ROLLBACK", nullptr, nullptr, nullptr);
  }
}
absl::Status Transaction::Commit() {
  // A statement left on a row (a SELECT read once, never stepped to its
  // end) keeps the connection's read transaction open past COMMIT, and the
  // checkpoint below then moves nothing: every record would live only in
  // the -wal. Its rows belong to this transaction; reset it.
  for (sqlite3_stmt* st = sqlite3_next_stmt(db_.raw(), nullptr); st != nullptr;
       st = sqlite3_next_stmt(db_.raw(), st)) {
    if (sqlite3_stmt_busy(st)) sqlite3_reset(st);
  }
  absl::Status s = db_.Exec("COMMIT", "commit");
  committed_ = s.ok();
  // The commit is durable in the WAL (synchronous=FULL); the checkpoint puts
  // it in the main file too. A busy checkpoint is caught up by the next.
  if (committed_) db_.Checkpoint().IgnoreError();
  return s;
}

std::string EncodePageToken(int64_t seq) {
  return absl::WebSafeBase64Escape(absl::StrCat("v1:", seq));
}

absl::StatusOr<int64_t> DecodePageToken(absl::string_view token,
                                        absl::string_view list_rpc) {
  if (token.empty()) return std::numeric_limits<int64_t>::max();
  std::string text;
  int64_t seq = 0;
  if (!absl::WebSafeBase64Unescape(token, &text) ||
      !absl::StartsWith(text, "v1:") ||
      !absl::SimpleAtoi(absl::StripPrefix(text, "v1:"), &seq) || seq <= 0) {
    return absl::InvalidArgumentError(absl::StrCat(
        "page_token: not a token from ", list_rpc,
        " (pass back next_page_token unchanged, or leave it empty for the "
        "first page)"));
  }
  return seq;
}

absl::Status BackupFile(const std::string& source, const std::string& dest) {
  const std::string where = absl::StrCat("store \"", source, "\"");
  absl::StatusOr<sqlite3*> from = OpenRaw(source, SQLITE_OPEN_READONLY, where);
  if (!from.ok()) return from.status();
  absl::Status s = Backup(*from, where, dest);
  sqlite3_close(*from);
  return s;
}

absl::StatusOr<std::string> CheckFile(const std::string& path) {
  const std::string where = absl::StrCat("store \"", path, "\"");
  absl::StatusOr<sqlite3*> db = OpenRaw(path, SQLITE_OPEN_READONLY, where);
  if (!db.ok()) return db.status();
  std::vector<std::string> problems;
  sqlite3_stmt* st = nullptr;
  int rc = sqlite3_prepare_v2(*db, "PRAGMA integrity_check", -1, &st, nullptr);
  if (rc == SQLITE_OK) {
    while ((rc = sqlite3_step(st)) == SQLITE_ROW) {
      const auto* p =
          reinterpret_cast<const char*>(sqlite3_column_text(st, 0));
      problems.emplace_back(p == nullptr ? "" : p);
    }
  }
  sqlite3_finalize(st);
  absl::StatusOr<std::string> out;
  if (rc != SQLITE_DONE) {
    out = StatusFromCode(rc, absl::StrCat(where, ": integrity_check: ",
                                          sqlite3_errmsg(*db)));
  } else if (problems.size() == 1 && problems[0] == "ok") {
    out = std::string("ok");
  } else {
    out = absl::DataLossError(absl::StrCat(where, " is damaged: ",
                                           absl::StrJoin(problems, "; ")));
  }
  sqlite3_close(*db);
  return out;
}

}  // namespace visforce::store
