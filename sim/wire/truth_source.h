// How the wire emulators read the cell's truth while physics runs on its own
// thread.
//
// The emulators never hold a CellTruth across calls: each sample calls
// TruthSource::Read with a short function that copies what it needs (a
// tracker frame, an F/T record). The source guarantees the truth is not
// being stepped during that call. The real-time twin (sim/realtime_cell.h)
// publishes a SnapshotTruthSource after each physics chunk, so that a
// device keeps its own rate while physics steps (a real Net F/T box does not
// wait for the world); tests wrap a FakeCellTruth in a LockedTruthSource.
#ifndef VISFORCE_SIM_WIRE_TRUTH_SOURCE_H_
#define VISFORCE_SIM_WIRE_TRUTH_SOURCE_H_

#include <map>
#include <string>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/functional/function_ref.h"
#include "absl/synchronization/mutex.h"
#include "sim/cell_truth.h"

namespace visforce::sim::wire {

class TruthSource {
 public:
  virtual ~TruthSource() = default;
  // Calls `read` once with a consistent truth. Keep `read` short: it runs
  // while physics waits.
  virtual void Read(absl::FunctionRef<void(const CellTruth&)> read) const = 0;
};

// `truth` guarded by `mu` (a reader lock is taken); both outlive this.
class LockedTruthSource final : public TruthSource {
 public:
  LockedTruthSource(const CellTruth* truth, absl::Mutex* mu)
      : truth_(truth), mu_(mu) {}
  void Read(absl::FunctionRef<void(const CellTruth&)> read) const override {
    absl::ReaderMutexLock lock(mu_);
    read(*truth_);
  }

 private:
  const CellTruth* truth_;
  absl::Mutex* mu_;
};

// A copy of a truth's time, wrench and the poses of `bodies`, as of the
// last Publish: Read holds only the copy's own lock, never the truth's.
// X_world of a body not copied is NotFound, as the physics would say of an
// unknown one.
class SnapshotTruthSource final : public TruthSource {
 public:
  explicit SnapshotTruthSource(std::vector<std::string> bodies);
  // Copies `truth` (the caller keeps it from being stepped meanwhile).
  void Publish(const CellTruth& truth);
  void Read(absl::FunctionRef<void(const CellTruth&)> read) const override;

 private:
  class Snapshot final : public CellTruth {
   public:
    double time_s() const override { return time_s_; }
    absl::StatusOr<Eigen::Isometry3d> X_world(
        const std::string& body) const override;
    geometry::Wrench F_sensor() const override { return F_sensor_; }

    double time_s_ = 0;
    std::map<std::string, absl::StatusOr<Eigen::Isometry3d>> poses_;
    geometry::Wrench F_sensor_;
  };

  const std::vector<std::string> bodies_;
  mutable absl::Mutex mu_;
  Snapshot snapshot_ ABSL_GUARDED_BY(mu_);
};

}  // namespace visforce::sim::wire

#endif  // VISFORCE_SIM_WIRE_TRUTH_SOURCE_H_
