// One SQLite file as a service's store: the safety rules every visforce
// store follows, in one place (calibration's records, metrology's point
// sets, the coordinator's jobs).
//
// - WAL journal (readers never wait for the writer) with synchronous=FULL, so
//   an acknowledged commit survives a power loss, not only a crash.
// - A passive checkpoint after every committed write and a truncating one at
//   close, so the main file always holds every acknowledged record: losing
//   or truncating the -wal file loses nothing that was acknowledged.
// - PRAGMA quick_check at open: a damaged file is refused (the service does
//   not start) with one line naming the file and what to do.
// - An application_id and schema version per kind of store, so another
//   program's SQLite file (or a newer schema) is refused, never written into.
// - BackupTo: a consistent online copy (SQLite's backup API) while the
//   service runs; `visforce store backup` uses it.
//
// Not thread-safe: the owning store serialises access (one connection).
#ifndef VISFORCE_LIBS_STORE_SQLITE_DB_H_
#define VISFORCE_LIBS_STORE_SQLITE_DB_H_

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"

struct sqlite3;
struct sqlite3_stmt;

namespace visforce::store {

struct Schema {
  // For messages: `<what> "<path>"`, e.g. "calibration store".
  std::string what;
  // The config field that names the file, for the advice in messages.
  std::string path_option = "database_path";
  int32_t application_id = 0;  // PRAGMA application_id of our files
  int version = 1;             // PRAGMA user_version
  // Creates every table of `tables` on a new file.
  std::string create_sql;
  std::vector<std::string> tables;
};

class SqliteDb {
 public:
  static constexpr int kBusyTimeoutMs = 5000;

  // Opens (creating if missing) and checks the file as described above.
  // UNAVAILABLE if it cannot be opened (missing directory, permission, busy);
  // FAILED_PRECONDITION if it is not SQLite, is damaged (quick_check), is
  // another program's file, has another schema version or misses a table.
  // Every message names the file.
  static absl::StatusOr<std::unique_ptr<SqliteDb>> Open(const std::string& path,
                                                        const Schema& schema);
  // Checkpoints (TRUNCATE) and closes.
  ~SqliteDb();
  SqliteDb(const SqliteDb&) = delete;
  SqliteDb& operator=(const SqliteDb&) = delete;

  sqlite3* raw() const { return db_; }
  const std::string& path() const { return path_; }
  // `calibration store "/var/lib/visforce/calibration.db"`.
  std::string Where() const;

  // An SQLite failure as a status: busy/locked/I/O -> UNAVAILABLE, corrupt
  // -> DATA_LOSS, read-only -> FAILED_PRECONDITION, else INTERNAL.
  absl::Status Error(int rc, absl::string_view what) const;
  absl::Status Exec(const char* sql, absl::string_view what);
  // One row, one column.
  absl::StatusOr<std::string> QueryText(const char* sql);
  absl::StatusOr<int64_t> QueryInt(const char* sql);

  // Moves the WAL's content into the main file. `truncate` also empties the
  // -wal file (needs no reader active). Called after every commit
  // (Transaction::Commit) and at close.
  absl::Status Checkpoint(bool truncate = false);
  // A consistent copy of the whole database into `dest_path` (overwritten),
  // while this connection stays usable.
  absl::Status BackupTo(const std::string& dest_path);

  uint64_t checkpoints() const { return checkpoints_; }

 private:
  SqliteDb(std::string path, sqlite3* db, Schema schema)
      : path_(std::move(path)), db_(db), schema_(std::move(schema)) {}
  absl::Status Init();

  const std::string path_;
  sqlite3* db_;
  const Schema schema_;
  uint64_t checkpoints_ = 0;
};

// A prepared statement of one SqliteDb.
class Statement {
 public:
  Statement(SqliteDb& db, const std::string& sql);
  ~Statement();
  Statement(const Statement&) = delete;
  Statement& operator=(const Statement&) = delete;

  // The prepare error, if any (check before binding).
  absl::Status status() const;
  void Bind(int i, int64_t v);
  void Bind(int i, absl::string_view text);
  void BindBlob(int i, absl::string_view bytes);
  // SQLITE_ROW, SQLITE_DONE or an error code.
  int Step();
  // Step expecting SQLITE_DONE; the error names `what`.
  absl::Status Run(absl::string_view what);
  int64_t Int(int col) const;
  std::string Text(int col) const;
  std::string Blob(int col) const;
  bool IsNull(int col) const;

 private:
  SqliteDb& db_;
  sqlite3_stmt* stmt_ = nullptr;
  int rc_ = 0;
};

// BEGIN IMMEDIATE (the write lock up front, so the busy timeout applies at
// the start rather than as a failed upgrade); rolls back unless committed.
// Commit checkpoints (passive) after the commit.
class Transaction {
 public:
  explicit Transaction(SqliteDb& db);
  ~Transaction();
  const absl::Status& status() const { return status_; }
  absl::Status Commit();

 private:
  SqliteDb& db_;
  absl::Status status_;
  bool committed_ = false;
};

// Page tokens of a store's List calls: web-safe base64 of "v1:<seq of the
// last row returned>". Decode gives INT64_MAX for an empty token (the first
// page) and INVALID_ARGUMENT naming page_token and `list_rpc` otherwise.
std::string EncodePageToken(int64_t seq);
absl::StatusOr<int64_t> DecodePageToken(absl::string_view token,
                                        absl::string_view list_rpc);

// For the operator's `visforce store` command: a consistent copy of the
// store at `source` (which a service may be using) into `dest`, and an
// integrity check (PRAGMA integrity_check) of a file. Messages name the
// files.
absl::Status BackupFile(const std::string& source, const std::string& dest);
absl::StatusOr<std::string> CheckFile(const std::string& path);

// The byte budget of one page of a List RPC: a page stops before its items
// exceed kMaxPageBytes (a client's default receive limit is 4 MiB), and
// holds at least one item, so an oversized old record still pages through.
class PageBytes {
 public:
  static constexpr size_t kMaxPageBytes = 1 << 20;
  // True (and counted) if an item of `bytes` still fits on the page.
  bool Take(size_t bytes) {
    if (items_ > 0 && bytes_ + bytes > kMaxPageBytes) return false;
    bytes_ += bytes;
    ++items_;
    return true;
  }

 private:
  size_t bytes_ = 0;
  size_t items_ = 0;
};

}  // namespace visforce::store

#endif  // VISFORCE_LIBS_STORE_SQLITE_DB_H_
