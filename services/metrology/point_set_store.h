// The point-set store of visforce-metrology: one SQLite file, kept by the
// rules of libs/store/sqlite_db.h (WAL + synchronous=FULL, checkpointed
// after every write, checked at open, backed up online).
//
// A point set is stored whole (a serialized PointSet: its points in world
// and in the reference body, the probe tip record it was measured with,
// created_at) under its unique name. A set is written in one transaction,
// so a failed or cancelled measurement stores nothing and a replacement
// (overwrite) is never half done.
//
// Thread-safe: one connection, serialized by a mutex. Other processes may
// open the same file (busy timeout 5 s).
#ifndef VISFORCE_SERVICES_METROLOGY_POINT_SET_STORE_H_
#define VISFORCE_SERVICES_METROLOGY_POINT_SET_STORE_H_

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
#include "libs/store/sqlite_db.h"
#include "visforce/v1/metrology.pb.h"

namespace visforce::metrology {

struct PointSetPage {
  std::vector<v1::PointSet> point_sets;  // newest first
  std::string next_page_token;           // empty at the end
};

class PointSetStore {
 public:
  static constexpr uint32_t kDefaultPageSize = 50;
  static constexpr uint32_t kMaxPageSize = 1000;

  // Opens (creating if missing) the store at `path`. UNAVAILABLE if the
  // file cannot be opened; FAILED_PRECONDITION if it is not SQLite, is
  // damaged, is another program's database or a newer schema. Every message
  // names the path.
  static absl::StatusOr<std::unique_ptr<PointSetStore>> Open(
      const std::string& path);
  ~PointSetStore();

  PointSetStore(const PointSetStore&) = delete;
  PointSetStore& operator=(const PointSetStore&) = delete;

  const std::string& path() const { return path_; }

  // Stores `set` under set.name() with created_at now, replacing a set of
  // that name only if `overwrite` (then it lists as the newest). Returns
  // the stored set. ALREADY_EXISTS naming set_name if the name is taken and
  // not `overwrite`; INVALID_ARGUMENT for an empty name. The caller checks
  // names and points (the service's request checks).
  absl::StatusOr<v1::PointSet> Put(const v1::PointSet& set, bool overwrite);

  // NOT_FOUND naming `name` if there is no such set.
  absl::StatusOr<v1::PointSet> Get(absl::string_view name) const;
  absl::Status Delete(absl::string_view name);
  absl::StatusOr<bool> Exists(absl::string_view name) const;

  // Newest first. page_size 0 = 50, larger than 1000 = 1000; page_token
  // empty or the next_page_token of an earlier call (InvalidArgument
  // otherwise).
  absl::StatusOr<PointSetPage> List(uint32_t page_size,
                                    absl::string_view page_token) const;

  absl::StatusOr<int64_t> Count() const;

  // A consistent copy of the whole store into `dest_path` (overwritten).
  absl::Status Backup(const std::string& dest_path) const;

 private:
  PointSetStore(std::string path, std::unique_ptr<store::SqliteDb> db)
      : path_(std::move(path)), db_(std::move(db)) {}

  const std::string path_;
  mutable absl::Mutex mu_;
  std::unique_ptr<store::SqliteDb> db_ ABSL_GUARDED_BY(mu_);
};

}  // namespace visforce::metrology

#endif  // VISFORCE_SERVICES_METROLOGY_POINT_SET_STORE_H_
