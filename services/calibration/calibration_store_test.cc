#include "services/calibration/calibration_store.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <sqlite3.h>
#include <unistd.h>

#include <cstdio>
#include <fstream>
#include <set>
#include <string>

#include "absl/strings/str_cat.h"

namespace visforce::calibration {
namespace {

using ::testing::HasSubstr;

void RemoveDb(const std::string& path) {
  for (const char* suffix : {"", "-wal", "-shm"}) {
    std::remove(absl::StrCat(path, suffix).c_str());
  }
}

// Each test has a db file of its own (parallel-safe), removed around it.
class CalibrationStoreTest : public ::testing::Test {
 protected:
  void SetUp() override {
    const ::testing::TestInfo* info =
        ::testing::UnitTest::GetInstance()->current_test_info();
    path_ = absl::StrCat(::testing::TempDir(), "/calstore_", info->name(), "_",
                         getpid(), ".db");
    RemoveDb(path_);
  }
  void TearDown() override { RemoveDb(path_); }
  std::string path_;
};

v1::CalibrationRecord HandEyeRecord(double x, const std::string& note = "") {
  v1::CalibrationRecord r;
  r.set_kind(v1::CALIBRATION_KIND_HAND_EYE);
  r.set_created_by("test");
  r.set_note(note);
  r.set_method("refined");
  r.mutable_hand_eye()->mutable_x_world_base()->mutable_position()->set_x(x);
  return r;
}

v1::CalibrationRecord ProbeRecord(double tip_z) {
  v1::CalibrationRecord r;
  r.set_kind(v1::CALIBRATION_KIND_PROBE_TIP);
  r.set_method("least_squares");
  r.mutable_probe_tip()->set_probe_body("probe");
  r.mutable_probe_tip()->mutable_p_probebody_tip()->set_z(tip_z);
  return r;
}

v1::CalibrationInputs HandEyeInputs(int samples) {
  v1::CalibrationInputs in;
  for (int i = 0; i < samples; ++i) in.mutable_hand_eye()->add_samples();
  in.mutable_hand_eye()->set_note("inputs");
  return in;
}

TEST_F(CalibrationStoreTest, AssignsIdsAndVersionsPerKind) {
  auto store = CalibrationStore::Open(path_);
  ASSERT_TRUE(store.ok()) << store.status();
  auto a = (*store)->Add(HandEyeRecord(1), HandEyeInputs(3), false);
  auto b = (*store)->Add(ProbeRecord(0.1), {}, false);
  auto c = (*store)->Add(HandEyeRecord(2), HandEyeInputs(4), true);
  ASSERT_TRUE(a.ok() && b.ok() && c.ok());
  EXPECT_EQ(a->id(), "hand_eye-000001");
  EXPECT_EQ(a->version(), 1u);
  EXPECT_EQ(b->id(), "probe_tip-000001");
  EXPECT_EQ(b->version(), 1u);
  EXPECT_EQ(c->id(), "hand_eye-000002");
  EXPECT_EQ(c->version(), 2u);
  EXPECT_FALSE(a->active());
  EXPECT_TRUE(c->active());
  EXPECT_GT(a->created_at().seconds(), 1600000000);  // after 2020
  EXPECT_EQ(a->created_by(), "test");
  EXPECT_EQ(a->method(), "refined");

  auto got = (*store)->Get("hand_eye-000001", true);
  ASSERT_TRUE(got.ok()) << got.status();
  EXPECT_EQ(got->record.hand_eye().x_world_base().position().x(), 1.0);
  EXPECT_EQ(got->inputs.hand_eye().samples_size(), 3);
  EXPECT_FALSE(got->record.active());
  auto no_inputs = (*store)->Get("hand_eye-000001", false);
  ASSERT_TRUE(no_inputs.ok());
  EXPECT_FALSE(no_inputs->inputs.has_hand_eye());

  auto active = (*store)->GetActive(v1::CALIBRATION_KIND_HAND_EYE, false);
  ASSERT_TRUE(active.ok()) << active.status();
  EXPECT_EQ(active->record.id(), "hand_eye-000002");
  EXPECT_TRUE(active->record.active());
  EXPECT_EQ(*(*store)->Count(v1::CALIBRATION_KIND_HAND_EYE), 2);
  EXPECT_EQ(*(*store)->Count(v1::CALIBRATION_KIND_UNSPECIFIED), 3);
}

TEST_F(CalibrationStoreTest, ReopenKeepsRecordsActiveAndVersionSequence) {
  const std::string& path = path_;
  {
    auto store = CalibrationStore::Open(path);
    ASSERT_TRUE(store.ok()) << store.status();
    ASSERT_TRUE((*store)->Add(HandEyeRecord(1), {}, true).ok());
    ASSERT_TRUE((*store)->Add(HandEyeRecord(2), {}, false).ok());
  }
  auto store = CalibrationStore::Open(path);
  ASSERT_TRUE(store.ok()) << store.status();
  auto active = (*store)->GetActive(v1::CALIBRATION_KIND_HAND_EYE, false);
  ASSERT_TRUE(active.ok()) << active.status();
  EXPECT_EQ(active->record.id(), "hand_eye-000001");
  EXPECT_EQ(active->record.hand_eye().x_world_base().position().x(), 1.0);
  auto next = (*store)->Add(HandEyeRecord(3), {}, false);
  ASSERT_TRUE(next.ok());
  EXPECT_EQ(next->id(), "hand_eye-000003");

  // The file really is in WAL mode (it persists in the file).
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open_v2(path.c_str(), &db, SQLITE_OPEN_READONLY, nullptr),
            SQLITE_OK);
  sqlite3_stmt* st = nullptr;
  ASSERT_EQ(sqlite3_prepare_v2(db, "PRAGMA journal_mode", -1, &st, nullptr),
            SQLITE_OK);
  ASSERT_EQ(sqlite3_step(st), SQLITE_ROW);
  EXPECT_STREQ(reinterpret_cast<const char*>(sqlite3_column_text(st, 0)),
               "wal");
  sqlite3_finalize(st);
  sqlite3_close(db);
}

TEST_F(CalibrationStoreTest, ActivateSwitchesTheActiveRecordOfThatKindOnly) {
  auto store = CalibrationStore::Open(path_);
  ASSERT_TRUE(store.ok()) << store.status();
  ASSERT_TRUE((*store)->Add(HandEyeRecord(1), {}, true).ok());
  ASSERT_TRUE((*store)->Add(HandEyeRecord(2), {}, false).ok());
  ASSERT_TRUE((*store)->Add(ProbeRecord(0.1), {}, true).ok());

  auto activated = (*store)->Activate("hand_eye-000002");
  ASSERT_TRUE(activated.ok()) << activated.status();
  EXPECT_TRUE(activated->active());
  EXPECT_EQ(activated->hand_eye().x_world_base().position().x(), 2.0);
  EXPECT_EQ(
      (*store)->GetActive(v1::CALIBRATION_KIND_HAND_EYE, false)->record.id(),
      "hand_eye-000002");
  EXPECT_FALSE((*store)->Get("hand_eye-000001", false)->record.active());
  EXPECT_EQ(
      (*store)->GetActive(v1::CALIBRATION_KIND_PROBE_TIP, false)->record.id(),
      "probe_tip-000001");
}

TEST_F(CalibrationStoreTest, ListPagesNewestFirstWithKindFilter) {
  auto store = CalibrationStore::Open(path_);
  ASSERT_TRUE(store.ok()) << store.status();
  for (int i = 0; i < 7; ++i) {
    ASSERT_TRUE((*store)->Add(HandEyeRecord(i), {}, false).ok());
    if (i % 2 == 0) {
      ASSERT_TRUE((*store)->Add(ProbeRecord(i), {}, false).ok());
    }
  }
  // 7 hand-eye + 4 probe records.
  std::vector<std::string> ids;
  std::string token;
  int pages = 0;
  do {
    auto page = (*store)->List(v1::CALIBRATION_KIND_HAND_EYE, 3, token);
    ASSERT_TRUE(page.ok()) << page.status();
    EXPECT_LE(page->records.size(), 3u);
    for (const auto& r : page->records) ids.push_back(r.id());
    token = page->next_page_token;
    ++pages;
  } while (!token.empty() && pages < 10);
  EXPECT_EQ(pages, 3);
  EXPECT_EQ(ids, (std::vector<std::string>{"hand_eye-000007", "hand_eye-000006",
                                           "hand_eye-000005", "hand_eye-000004",
                                           "hand_eye-000003", "hand_eye-000002",
                                           "hand_eye-000001"}));

  auto all = (*store)->List(v1::CALIBRATION_KIND_UNSPECIFIED, 0, "");
  ASSERT_TRUE(all.ok());
  ASSERT_EQ(all->records.size(), 11u);
  EXPECT_TRUE(all->next_page_token.empty());
  // Written as he-1, pt-1, he-2, he-3, pt-2, ... he-7, pt-4.
  EXPECT_EQ(all->records.front().id(), "probe_tip-000004");
  EXPECT_EQ(all->records[1].id(), "hand_eye-000007");
  EXPECT_EQ(all->records.back().id(), "hand_eye-000001");

  // Exactly one full page: no token (nothing more to fetch).
  auto exact = (*store)->List(v1::CALIBRATION_KIND_PROBE_TIP, 4, "");
  ASSERT_TRUE(exact.ok());
  EXPECT_EQ(exact->records.size(), 4u);
  EXPECT_TRUE(exact->next_page_token.empty());
}

// Writes probe records `first`..`last` straight into the file in one
// transaction: the store commits (and syncs) once per Add, and a thousand
// of those take seconds. Mirrors the schema in calibration_store.cc.
void BulkInsertProbeRecords(const std::string& path, int first, int last) {
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open(path.c_str(), &db), SQLITE_OK);
  ASSERT_EQ(sqlite3_exec(db, "BEGIN", nullptr, nullptr, nullptr), SQLITE_OK);
  sqlite3_stmt* st = nullptr;
  ASSERT_EQ(sqlite3_prepare_v2(
                db,
                "INSERT INTO records (id, kind, version, created_at_unix_us, "
                "created_by, note, method, result, inputs) VALUES (?1, 2, ?2, "
                "0, '', '', 'least_squares', ?3, x'')",
                -1, &st, nullptr),
            SQLITE_OK);
  for (int v = first; v <= last; ++v) {
    v1::CalibrationRecord r = ProbeRecord(v);
    r.set_id(absl::StrCat("probe_tip-",
                          std::string(6 - std::to_string(v).size(), '0'), v));
    r.set_version(v);
    const std::string blob = r.SerializeAsString();
    sqlite3_bind_text(st, 1, r.id().c_str(), -1, SQLITE_TRANSIENT);
    sqlite3_bind_int(st, 2, v);
    sqlite3_bind_blob(st, 3, blob.data(), static_cast<int>(blob.size()),
                      SQLITE_TRANSIENT);
    ASSERT_EQ(sqlite3_step(st), SQLITE_DONE);
    sqlite3_reset(st);
  }
  sqlite3_finalize(st);
  ASSERT_EQ(sqlite3_exec(db, "COMMIT", nullptr, nullptr, nullptr), SQLITE_OK);
  sqlite3_close(db);
}

TEST_F(CalibrationStoreTest, PageSizeDefaultsTo50AndCapsAt1000) {
  const std::string& path = path_;
  auto store = CalibrationStore::Open(path);
  ASSERT_TRUE(store.ok()) << store.status();
  ASSERT_TRUE((*store)->Add(ProbeRecord(1), {}, false).ok());
  ASSERT_TRUE((*store)->Add(ProbeRecord(2), {}, false).ok());
  BulkInsertProbeRecords(path, 3, 1002);
  // The store numbers on from what is in the file.
  auto next = (*store)->Add(ProbeRecord(0), {}, false);
  ASSERT_TRUE(next.ok()) << next.status();
  EXPECT_EQ(next->id(), "probe_tip-001003");
  EXPECT_EQ(*(*store)->Count(v1::CALIBRATION_KIND_PROBE_TIP), 1003);

  auto by_default = (*store)->List(v1::CALIBRATION_KIND_UNSPECIFIED, 0, "");
  ASSERT_TRUE(by_default.ok());
  EXPECT_EQ(by_default->records.size(), 50u);
  EXPECT_FALSE(by_default->next_page_token.empty());
  auto capped = (*store)->List(v1::CALIBRATION_KIND_UNSPECIFIED, 5000, "");
  ASSERT_TRUE(capped.ok());
  EXPECT_EQ(capped->records.size(), 1000u);
  auto rest = (*store)->List(v1::CALIBRATION_KIND_UNSPECIFIED, 5000,
                             capped->next_page_token);
  ASSERT_TRUE(rest.ok());
  ASSERT_EQ(rest->records.size(), 3u);
  EXPECT_EQ(rest->records.front().id(), "probe_tip-000003");
  EXPECT_EQ(rest->records.back().id(), "probe_tip-000001");
}

// Free text is bounded at write; a page stops before 1 MiB, so even 1000
// records with the longest notes page through, none lost or repeated.
TEST_F(CalibrationStoreTest, NotesAreBoundedAndPagesStopBefore1MiB) {
  auto store = CalibrationStore::Open(path_);
  ASSERT_TRUE(store.ok()) << store.status();
  const std::string longest(CalibrationStore::kMaxNoteBytes, 'n');
  auto too_long = (*store)->Add(HandEyeRecord(0, longest + "n"), {}, false);
  EXPECT_EQ(too_long.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(too_long.status().message(),
            "note: 4097 bytes, at most 4096 are accepted");
  v1::CalibrationRecord who = HandEyeRecord(0);
  who.set_created_by(std::string(257, 'c'));
  EXPECT_THAT((*store)->Add(who, {}, false).status().message(),
              HasSubstr("created_by: 257 bytes, at most 256"));
  EXPECT_EQ(*(*store)->Count(v1::CALIBRATION_KIND_UNSPECIFIED), 0);

  constexpr int kRecords = 600;  // 600 x 4 kB = 2.4 MB
  for (int i = 0; i < kRecords; ++i) {
    ASSERT_TRUE((*store)->Add(HandEyeRecord(i, longest), {}, false).ok());
  }
  std::set<std::string> seen;
  std::string token;
  int pages = 0;
  do {
    auto page = (*store)->List(v1::CALIBRATION_KIND_UNSPECIFIED, 1000, token);
    ASSERT_TRUE(page.ok()) << page.status();
    size_t bytes = 0;
    for (const auto& r : page->records) {
      bytes += r.ByteSizeLong();
      EXPECT_TRUE(seen.insert(r.id()).second) << r.id();
    }
    EXPECT_LE(bytes, store::PageBytes::kMaxPageBytes);
    if (!page->next_page_token.empty()) {
      EXPECT_GT(page->records.size(), 200u);  // full pages, not one by one
    }
    token = page->next_page_token;
    ++pages;
  } while (!token.empty());
  EXPECT_EQ(seen.size(), static_cast<size_t>(kRecords));
  EXPECT_EQ(pages, 3);
}

TEST_F(CalibrationStoreTest, BadRequestsChangeNothing) {
  auto store = CalibrationStore::Open(path_);
  ASSERT_TRUE(store.ok()) << store.status();
  ASSERT_TRUE((*store)->Add(HandEyeRecord(1), {}, true).ok());

  // Kind missing, result of another kind, unknown kind.
  v1::CalibrationRecord no_kind = HandEyeRecord(9);
  no_kind.set_kind(v1::CALIBRATION_KIND_UNSPECIFIED);
  EXPECT_EQ((*store)->Add(no_kind, {}, true).status().code(),
            absl::StatusCode::kInvalidArgument);
  v1::CalibrationRecord mismatch = ProbeRecord(1);
  mismatch.set_kind(v1::CALIBRATION_KIND_HAND_EYE);
  EXPECT_EQ((*store)->Add(mismatch, {}, true).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ((*store)
                ->GetActive(static_cast<v1::CalibrationKind>(42), false)
                .status()
                .code(),
            absl::StatusCode::kInvalidArgument);

  auto missing = (*store)->Activate("hand_eye-000099");
  EXPECT_EQ(missing.status().code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(std::string(missing.status().message()),
              HasSubstr("hand_eye-000099"));
  EXPECT_EQ((*store)->Get("nope", false).status().code(),
            absl::StatusCode::kNotFound);
  EXPECT_EQ(
      (*store)->GetActive(v1::CALIBRATION_KIND_PAYLOAD, false).status().code(),
      absl::StatusCode::kNotFound);

  auto bad_token = (*store)->List(v1::CALIBRATION_KIND_UNSPECIFIED, 1, "xyz!");
  EXPECT_EQ(bad_token.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(bad_token.status().message()),
              HasSubstr("page_token"));
  ASSERT_TRUE((*store)->Add(HandEyeRecord(2), {}, false).ok());
  auto page = (*store)->List(v1::CALIBRATION_KIND_HAND_EYE, 1, "");
  ASSERT_TRUE(page.ok());
  ASSERT_FALSE(page->next_page_token.empty());
  auto other_kind =
      (*store)->List(v1::CALIBRATION_KIND_PROBE_TIP, 1, page->next_page_token);
  EXPECT_EQ(other_kind.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(other_kind.status().message()),
              HasSubstr("same kind"));

  // Everything that was there is still there, the active one unchanged.
  EXPECT_EQ(*(*store)->Count(v1::CALIBRATION_KIND_UNSPECIFIED), 2);
  EXPECT_EQ(
      (*store)->GetActive(v1::CALIBRATION_KIND_HAND_EYE, false)->record.id(),
      "hand_eye-000001");
}

TEST_F(CalibrationStoreTest, GarbageFileIsAClearFailedPrecondition) {
  const std::string& path = path_;
  {
    std::ofstream out(path, std::ios::binary);
    for (int i = 0; i < 64; ++i) out << "this is not an SQLite database. ";
  }
  auto store = CalibrationStore::Open(path);
  ASSERT_FALSE(store.ok());
  EXPECT_EQ(store.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(std::string(store.status().message()), HasSubstr(path));
  EXPECT_THAT(std::string(store.status().message()),
              HasSubstr("not a usable SQLite database"));
  // Nothing was written into the file.
  std::ifstream in(path, std::ios::binary);
  std::string head(32, '\0');
  in.read(head.data(), 32);
  EXPECT_EQ(head, "this is not an SQLite database. ");
}

TEST_F(CalibrationStoreTest, SomeoneElsesDatabaseIsRefused) {
  const std::string& path = path_;
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open(path.c_str(), &db), SQLITE_OK);
  ASSERT_EQ(sqlite3_exec(db, "CREATE TABLE jobs (id TEXT)", nullptr, nullptr,
                         nullptr),
            SQLITE_OK);
  sqlite3_close(db);
  auto store = CalibrationStore::Open(path);
  ASSERT_FALSE(store.ok());
  EXPECT_EQ(store.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(std::string(store.status().message()),
              HasSubstr("not a visforce calibration store"));
  EXPECT_THAT(std::string(store.status().message()), HasSubstr(path));
}

TEST_F(CalibrationStoreTest, UnopenablePathIsUnavailableNamingIt) {
  const std::string path =
      absl::StrCat(::testing::TempDir(), "/no_such_dir_", getpid(), "/cal.db");
  auto store = CalibrationStore::Open(path);
  ASSERT_FALSE(store.ok());
  EXPECT_EQ(store.status().code(), absl::StatusCode::kUnavailable);
  EXPECT_THAT(std::string(store.status().message()), HasSubstr(path));
  EXPECT_THAT(std::string(store.status().message()), HasSubstr("cannot open"));
  EXPECT_EQ(std::string(store.status().message()).find('\n'),
            std::string::npos);
}

TEST_F(CalibrationStoreTest, TwoStoresOnOneFileSeeEachOthersWrites) {
  const std::string& path = path_;
  auto a = CalibrationStore::Open(path);
  auto b = CalibrationStore::Open(path);
  ASSERT_TRUE(a.ok() && b.ok());
  ASSERT_TRUE((*a)->Add(HandEyeRecord(1), {}, false).ok());
  auto second = (*b)->Add(HandEyeRecord(2), {}, true);
  ASSERT_TRUE(second.ok()) << second.status();
  EXPECT_EQ(second->id(), "hand_eye-000002");
  EXPECT_EQ((*a)->GetActive(v1::CALIBRATION_KIND_HAND_EYE, false)->record.id(),
            "hand_eye-000002");
}

}  // namespace
}  // namespace visforce::calibration
