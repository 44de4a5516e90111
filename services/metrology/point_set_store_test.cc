#include "services/metrology/point_set_store.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <sqlite3.h>
#include <unistd.h>

#include <string>

#include "absl/strings/str_cat.h"

namespace visforce::metrology {
namespace {

using ::testing::HasSubstr;

std::string Path(const std::string& name) {
  const std::string path = absl::StrCat(::testing::TempDir(), "/pointsets_",
                                        name, "_", getpid(), ".db");
  unlink(path.c_str());
  return path;
}

v1::PointSet Set(const std::string& name, int points, double x = 1) {
  v1::PointSet s;
  s.set_name(name);
  s.set_relative_to_body("ee_body");
  s.set_probe_calibration_id("probe_tip-000002");
  for (int i = 0; i < points; ++i) {
    v1::MeasuredPoint* p = s.add_points_world();
    p->set_name(absl::StrCat("hole_0", i + 1));
    p->set_frame("world");
    p->mutable_position()->set_x(x + i);
    *s.add_points_body() = *p;
    s.mutable_points_body(i)->set_frame("ee_body");
  }
  return s;
}

TEST(PointSetStoreTest, PutGetAndSurviveARestart) {
  const std::string path = Path("restart");
  {
    auto store = PointSetStore::Open(path);
    ASSERT_TRUE(store.ok()) << store.status();
    auto put = (*store)->Put(Set("mount", 8), false);
    ASSERT_TRUE(put.ok()) << put.status();
    EXPECT_GT(put->created_at().seconds(), 1600000000);
    EXPECT_EQ(*(*store)->Count(), 1);
  }
  auto store = PointSetStore::Open(path);
  ASSERT_TRUE(store.ok()) << store.status();
  auto got = (*store)->Get("mount");
  ASSERT_TRUE(got.ok()) << got.status();
  EXPECT_EQ(got->points_world_size(), 8);
  EXPECT_EQ(got->points_body(3).frame(), "ee_body");
  EXPECT_EQ(got->probe_calibration_id(), "probe_tip-000002");
  EXPECT_TRUE(*(*store)->Exists("mount"));
  EXPECT_FALSE(*(*store)->Exists("workpiece"));
  const auto missing = (*store)->Get("workpiece");
  EXPECT_EQ(missing.status().code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(std::string(missing.status().message()),
              HasSubstr("no point set \"workpiece\""));
}

TEST(PointSetStoreTest, NamesAreUniqueAndOverwriteIsExplicit) {
  auto store = PointSetStore::Open(Path("unique"));
  ASSERT_TRUE(store.ok());
  ASSERT_TRUE((*store)->Put(Set("mount", 2, 1.0), false).ok());
  ASSERT_TRUE((*store)->Put(Set("workpiece", 2), false).ok());
  const auto taken = (*store)->Put(Set("mount", 3, 5.0), false);
  EXPECT_EQ(taken.status().code(), absl::StatusCode::kAlreadyExists);
  EXPECT_THAT(std::string(taken.status().message()),
              HasSubstr("set_name: a point set \"mount\" exists (stored "));
  EXPECT_EQ((*store)->Get("mount")->points_world_size(), 2);  // untouched
  ASSERT_TRUE((*store)->Put(Set("mount", 3, 5.0), true).ok());
  EXPECT_EQ((*store)->Get("mount")->points_world_size(), 3);
  EXPECT_EQ((*store)->Get("mount")->points_world(0).position().x(), 5.0);
  EXPECT_EQ(*(*store)->Count(), 2);
  // The replaced set lists as the newest.
  auto page = (*store)->List(0, "");
  ASSERT_TRUE(page.ok());
  ASSERT_EQ(page->point_sets.size(), 2u);
  EXPECT_EQ(page->point_sets[0].name(), "mount");
  EXPECT_EQ(page->point_sets[1].name(), "workpiece");
  EXPECT_EQ((*store)->Put(Set("", 1), false).status().code(),
            absl::StatusCode::kInvalidArgument);
}

TEST(PointSetStoreTest, ListPagesNewestFirstAndDeleteSaysWhatIsMissing) {
  auto store = PointSetStore::Open(Path("list"));
  ASSERT_TRUE(store.ok());
  for (int i = 0; i < 5; ++i) {
    ASSERT_TRUE((*store)->Put(Set(absl::StrCat("set_", i), 1), false).ok());
  }
  std::vector<std::string> names;
  std::string token;
  int pages = 0;
  do {
    auto page = (*store)->List(2, token);
    ASSERT_TRUE(page.ok()) << page.status();
    for (const auto& s : page->point_sets) names.push_back(s.name());
    token = page->next_page_token;
    ++pages;
  } while (!token.empty());
  EXPECT_EQ(pages, 3);
  EXPECT_THAT(names, ::testing::ElementsAre("set_4", "set_3", "set_2", "set_1",
                                            "set_0"));
  EXPECT_EQ((*store)->List(2, "garbage").status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_TRUE((*store)->Delete("set_2").ok());
  const absl::Status again = (*store)->Delete("set_2");
  EXPECT_EQ(again.code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(std::string(again.message()), HasSubstr("name: no point set \"set_2\""));
  EXPECT_EQ(*(*store)->Count(), 4);
}

TEST(PointSetStoreTest, AnotherProgramsDatabaseIsRefused) {
  const std::string path = Path("foreign");
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open(path.c_str(), &db), SQLITE_OK);
  ASSERT_EQ(sqlite3_exec(db, "CREATE TABLE t (x); INSERT INTO t VALUES (1);",
                         nullptr, nullptr, nullptr),
            SQLITE_OK);
  sqlite3_close(db);
  const auto store = PointSetStore::Open(path);
  EXPECT_EQ(store.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(std::string(store.status().message()), HasSubstr(path));
}

}  // namespace
}  // namespace visforce::metrology
