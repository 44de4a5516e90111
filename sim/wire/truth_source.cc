#include "sim/wire/truth_source.h"

#include <utility>

#include "absl/strings/str_cat.h"

namespace visforce::sim::wire {

SnapshotTruthSource::SnapshotTruthSource(std::vector<std::string> bodies)
    : bodies_(std::move(bodies)) {}

void SnapshotTruthSource::Publish(const CellTruth& truth) {
  Snapshot next;
  next.time_s_ = truth.time_s();
  next.F_sensor_ = truth.F_sensor();
  for (const std::string& body : bodies_) {
    next.poses_.emplace(body, truth.X_world(body));
  }
  absl::MutexLock lock(&mu_);
  snapshot_ = std::move(next);
}

void SnapshotTruthSource::Read(
    absl::FunctionRef<void(const CellTruth&)> read) const {
  absl::ReaderMutexLock lock(&mu_);
  read(snapshot_);
}

absl::StatusOr<Eigen::Isometry3d> SnapshotTruthSource::Snapshot::X_world(
    const std::string& body) const {
  auto it = poses_.find(body);
  if (it == poses_.end()) {
    return absl::NotFoundError(absl::StrCat("no body \"", body, "\""));
  }
  return it->second;
}

}  // namespace visforce::sim::wire
