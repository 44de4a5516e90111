// The versioned calibration store: one SQLite file, kept by the rules of
// libs/store/sqlite_db.h (WAL + synchronous=FULL, checkpointed after every
// write, checked at open, backed up online).
//
// Records are immutable once written: id "<kind>-<version, 6 digits>" (e.g.
// "hand_eye-000007"), a per-kind version counting from 1, created_at,
// created_by, note, method, the result (a serialized CalibrationRecord) and
// the inputs it was solved from (a serialized CalibrationInputs, for audit).
// At most one record per kind is active. Every write is one transaction, so
// a failed request never loses or half-changes what is stored.
//
// Thread-safe: one connection, serialized by a mutex. Other processes may
// open the same file (busy timeout 5 s).
#ifndef VISFORCE_SERVICES_CALIBRATION_CALIBRATION_STORE_H_
#define VISFORCE_SERVICES_CALIBRATION_CALIBRATION_STORE_H_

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
#include "visforce/v1/calibration.pb.h"
#include "visforce/v1/common.pb.h"


namespace visforce::calibration {

// "hand_eye", "probe_tip", "payload"; InvalidArgument for UNSPECIFIED or a
// value outside the enum.
absl::StatusOr<std::string> CalibrationKindName(v1::CalibrationKind kind);

struct StoredCalibration {
  v1::CalibrationRecord record;  // `active` reflects the store now
  v1::CalibrationInputs inputs;  // empty unless asked for
};

struct CalibrationPage {
  std::vector<v1::CalibrationRecord> records;  // newest first
  std::string next_page_token;                 // empty at the end
};

class CalibrationStore {
 public:
  static constexpr uint32_t kDefaultPageSize = 50;
  static constexpr uint32_t kMaxPageSize = 1000;
  // Records are immutable: their free text is bounded when written.
  static constexpr size_t kMaxNoteBytes = 4096;
  static constexpr size_t kMaxCreatedByBytes = 256;

  // InvalidArgument naming created_by or note if longer than the above.
  static absl::Status CheckText(absl::string_view created_by,
                                absl::string_view note);

  // Opens (creating if missing) the store at `path` and its schema.
  // UNAVAILABLE if the file cannot be opened (missing directory, no
  // permission, busy beyond the timeout); FAILED_PRECONDITION if it is not a
  // SQLite database, is corrupt, or is some other program's database, or a
  // newer schema. Every message names the path.
  static absl::StatusOr<std::unique_ptr<CalibrationStore>> Open(
      const std::string& path);
  ~CalibrationStore();

  CalibrationStore(const CalibrationStore&) = delete;
  CalibrationStore& operator=(const CalibrationStore&) = delete;

  const std::string& path() const { return path_; }

  // Stores `record`'s kind, created_by, note, method and result with
  // `inputs`; assigns id, version and created_at (now), and makes it the
  // active one of its kind if `activate`, all in one transaction. Returns the
  // stored record. InvalidArgument if the kind is not a real kind, the
  // result is not of that kind, or CheckText refuses the text.
  absl::StatusOr<v1::CalibrationRecord> Add(const v1::CalibrationRecord& record,
                                            const v1::CalibrationInputs& inputs,
                                            bool activate);

  // NotFound if there is no record `id`.
  absl::StatusOr<StoredCalibration> Get(absl::string_view id,
                                        bool include_inputs) const;
  // NotFound if no record of `kind` is active.
  absl::StatusOr<StoredCalibration> GetActive(v1::CalibrationKind kind,
                                              bool include_inputs) const;

  // Makes `id` the active record of its kind (atomically replacing the
  // previous one). NotFound if there is no such record.
  absl::StatusOr<v1::CalibrationRecord> Activate(absl::string_view id);

  // Newest first; `kind` UNSPECIFIED = every kind. page_size 0 = 50, larger
  // than 1000 = 1000; fewer when the page would exceed
  // store::PageBytes::kMaxPageBytes. `page_token` is empty or the
  // next_page_token of an earlier call with the same kind (InvalidArgument
  // otherwise).
  absl::StatusOr<CalibrationPage> List(v1::CalibrationKind kind,
                                       uint32_t page_size,
                                       absl::string_view page_token) const;

  // A consistent copy of the whole store into `dest_path` (overwritten),
  // while it keeps serving.
  absl::Status Backup(const std::string& dest_path) const;

  // Records of `kind` (UNSPECIFIED = all).
  absl::StatusOr<int64_t> Count(v1::CalibrationKind kind) const;

 private:
  CalibrationStore(std::string path, std::unique_ptr<store::SqliteDb> db)
      : path_(std::move(path)), db_(std::move(db)) {}

  const std::string path_;
  mutable absl::Mutex mu_;
  std::unique_ptr<store::SqliteDb> db_ ABSL_GUARDED_BY(mu_);
};

}  // namespace visforce::calibration

#endif  // VISFORCE_SERVICES_CALIBRATION_CALIBRATION_STORE_H_
