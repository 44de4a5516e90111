#include "libs/store/sqlite_db.h"

#include <sqlite3.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>

#include "absl/strings/str_cat.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace visforce::store {
namespace {

using ::testing::HasSubstr;

Schema TestSchema() {
  Schema s;
  s.what = "test store";
  s.application_id = 0x56465453;  // "VFTS"
  s.version = 3;
  s.create_sql =
      "CREATE TABLE items (id INTEGER PRIMARY KEY, name TEXT NOT NULL, "
      "payload BLOB NOT NULL);";
  s.tables = {"items"};
  return s;
}

std::string TempPath(const std::string& name) {
  const std::string dir = absl::StrCat(
      ::testing::TempDir(), "/store_",
      ::testing::UnitTest::GetInstance()->current_test_info()->name());
  std::filesystem::create_directories(dir);
  const std::string path = absl::StrCat(dir, "/", name);
  for (const char* suffix : {"", "-wal", "-shm"}) {
    std::filesystem::remove(path + suffix);
  }
  return path;
}

absl::Status Insert(SqliteDb& db, int64_t id, const std::string& payload) {
  Transaction tx(db);
  if (!tx.status().ok()) return tx.status();
  Statement st(db, "INSERT INTO items (id, name, payload) VALUES (?1, ?2, ?3)");
  if (!st.status().ok()) return st.status();
  st.Bind(1, id);
  st.Bind(2, absl::StrCat("item-", id));
  st.BindBlob(3, payload);
  if (absl::Status s = st.Run("insert"); !s.ok()) return s;
  return tx.Commit();
}

int64_t CountRows(const std::string& path) {
  sqlite3* db = nullptr;
  EXPECT_EQ(sqlite3_open_v2(path.c_str(), &db, SQLITE_OPEN_READONLY, nullptr),
            SQLITE_OK);
  sqlite3_stmt* st = nullptr;
  int64_t n = -1;
  if (sqlite3_prepare_v2(db, "SELECT COUNT(*) FROM items", -1, &st, nullptr) ==
          SQLITE_OK &&
      sqlite3_step(st) == SQLITE_ROW) {
    n = sqlite3_column_int64(st, 0);
  }
  sqlite3_finalize(st);
  sqlite3_close(db);
  return n;
}

TEST(SqliteDb, CreatesTheSchemaAndReopens) {
  const std::string path = TempPath("a.db");
  {
    absl::StatusOr<std::unique_ptr<SqliteDb>> db =
        SqliteDb::Open(path, TestSchema());
    ASSERT_TRUE(db.ok()) << db.status();
    ASSERT_TRUE(Insert(**db, 1, "x").ok());
    EXPECT_EQ(*(*db)->QueryText("PRAGMA journal_mode"), "wal");
    // 2 = FULL.
    EXPECT_EQ(*(*db)->QueryInt("PRAGMA synchronous"), 2);
  }
  absl::StatusOr<std::unique_ptr<SqliteDb>> again =
      SqliteDb::Open(path, TestSchema());
  ASSERT_TRUE(again.ok()) << again.status();
  EXPECT_EQ(*(*again)->QueryInt("SELECT COUNT(*) FROM items"), 1);
}

TEST(SqliteDb, EveryAcknowledgedWriteIsInTheMainFile) {
  // The failure this guards against: records that lived only in the -wal
  // file, lost when it was truncated.
  const std::string path = TempPath("b.db");
  absl::StatusOr<std::unique_ptr<SqliteDb>> db =
      SqliteDb::Open(path, TestSchema());
  ASSERT_TRUE(db.ok()) << db.status();
  const std::string payload(20000, 'p');
  for (int i = 1; i <= 300; ++i) ASSERT_TRUE(Insert(**db, i, payload).ok());
  // While the service still runs: copy only the main file, as a truncated or
  // lost WAL would leave it.
  const std::string copy = TempPath("b_main_only.db");
  std::filesystem::copy_file(path, copy);
  EXPECT_EQ(CountRows(copy), 300);
  EXPECT_GE((*db)->checkpoints(), 300u);
  EXPECT_LT(std::filesystem::file_size(path + "-wal"), 4u << 20);
}

// The calibration store's pattern: a SELECT stepped to its row (never to
// SQLITE_DONE) inside the transaction, still alive at Commit. An un-reset
// statement keeps the connection's read transaction open, so the
// checkpoint after the commit moved nothing and every record lived only in
// the -wal (found by tests/store_e2e_test: 30 of 30 records lost).
TEST(SqliteDb, ACommitWithAStatementStillOnARowReachesTheMainFile) {
  const std::string path = TempPath("c.db");
  absl::StatusOr<std::unique_ptr<SqliteDb>> db =
      SqliteDb::Open(path, TestSchema());
  ASSERT_TRUE(db.ok()) << db.status();
  for (int i = 1; i <= 20; ++i) {
    Transaction tx(**db);
    ASSERT_TRUE(tx.status().ok());
    Statement max_id(**db, "SELECT COALESCE(MAX(id), 0) FROM items");
    ASSERT_EQ(max_id.Step(), SQLITE_ROW);
    Statement st(**db,
                 "INSERT INTO items (id, name, payload) VALUES (?1, 'n', 'p')");
    st.Bind(1, max_id.Int(0) + 1);
    ASSERT_TRUE(st.Run("insert").ok());
    ASSERT_TRUE(tx.Commit().ok());
  }
  const std::string copy = TempPath("c_main_only.db");
  std::filesystem::copy_file(path, copy);
  EXPECT_EQ(CountRows(copy), 20);
}

TEST(SqliteDb, UncommittedTransactionRollsBack) {
  const std::string path = TempPath("c.db");
  absl::StatusOr<std::unique_ptr<SqliteDb>> db =
      SqliteDb::Open(path, TestSchema());
  ASSERT_TRUE(db.ok());
  {
    Transaction tx(**db);
    Statement st(**db, "INSERT INTO items (id, name, payload) VALUES (5, 'a', "
                       "x'00')");
    ASSERT_TRUE(st.Run("insert").ok());
  }  // no Commit
  EXPECT_EQ(*(*db)->QueryInt("SELECT COUNT(*) FROM items"), 0);
}

TEST(SqliteDb, RefusesOtherFilesNamingThem) {
  // Another program's SQLite file.
  const std::string other = TempPath("other.db");
  {
    Schema s = TestSchema();
    s.application_id = 0x12345678;
    ASSERT_TRUE(SqliteDb::Open(other, s).ok());
  }
  absl::StatusOr<std::unique_ptr<SqliteDb>> r =
      SqliteDb::Open(other, TestSchema());
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(r.status().message(), HasSubstr("not a visforce test store"));
  EXPECT_THAT(r.status().message(), HasSubstr(other));

  // A newer schema.
  const std::string newer = TempPath("newer.db");
  {
    Schema s = TestSchema();
    s.version = 4;
    ASSERT_TRUE(SqliteDb::Open(newer, s).ok());
  }
  r = SqliteDb::Open(newer, TestSchema());
  ASSERT_FALSE(r.ok());
  EXPECT_THAT(r.status().message(), HasSubstr("written by a newer visforce"));

  // Not SQLite at all.
  const std::string text = TempPath("text.db");
  std::ofstream(text) << std::string(5000, 'z');
  r = SqliteDb::Open(text, TestSchema());
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(r.status().message(), HasSubstr("not a usable SQLite database"));

  // A directory that does not exist.
  r = SqliteDb::Open("/nonexistent-dir/x.db", TestSchema());
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), absl::StatusCode::kUnavailable);
}

TEST(SqliteDb, DamagedFileIsRefusedAndCheckFileSaysSo) {
  const std::string path = TempPath("d.db");
  {
    absl::StatusOr<std::unique_ptr<SqliteDb>> db =
        SqliteDb::Open(path, TestSchema());
    ASSERT_TRUE(db.ok());
    const std::string payload(3000, 'q');
    for (int i = 1; i <= 50; ++i) ASSERT_TRUE(Insert(**db, i, payload).ok());
  }
  ASSERT_EQ(*CheckFile(path), "ok");
  // Scribble over the middle of the file (table b-tree pages).
  {
    std::fstream f(path, std::ios::in | std::ios::out | std::ios::binary);
    f.seekp(4096 * 3 + 100);
    const std::string junk(3000, '\x5a');
    f.write(junk.data(), junk.size());
  }
  absl::StatusOr<std::unique_ptr<SqliteDb>> r =
      SqliteDb::Open(path, TestSchema());
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(r.status().message(), HasSubstr("damaged"));
  absl::StatusOr<std::string> check = CheckFile(path);
  ASSERT_FALSE(check.ok());
  EXPECT_EQ(check.status().code(), absl::StatusCode::kDataLoss);
}

TEST(SqliteDb, BackupIsAConsistentCopyWhileOpen) {
  const std::string path = TempPath("e.db");
  absl::StatusOr<std::unique_ptr<SqliteDb>> db =
      SqliteDb::Open(path, TestSchema());
  ASSERT_TRUE(db.ok());
  for (int i = 1; i <= 20; ++i) ASSERT_TRUE(Insert(**db, i, "r").ok());
  const std::string copy1 = TempPath("e_copy1.db");
  ASSERT_TRUE((*db)->BackupTo(copy1).ok());
  EXPECT_EQ(CountRows(copy1), 20);
  ASSERT_TRUE(Insert(**db, 21, "r").ok());
  const std::string copy2 = TempPath("e_copy2.db");
  absl::Status s = BackupFile(path, copy2);  // a second process's view
  ASSERT_TRUE(s.ok()) << s;
  EXPECT_EQ(CountRows(copy2), 21);
  EXPECT_EQ(*CheckFile(copy2), "ok");
  // The copy is a store of the same kind.
  EXPECT_TRUE(SqliteDb::Open(copy2, TestSchema()).ok());
  EXPECT_FALSE(BackupFile(TempPath("missing.db"), copy2).ok());
}

}  // namespace
}  // namespace visforce::store
