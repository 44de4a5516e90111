// A window of timestamped F/T readings (sensor service): the last few
// seconds of samples in arrival order, their mean and spread over a window,
// the newest and its age, and the samples after a given one (for streams).
#ifndef VISFORCE_LIBS_FORCE_WRENCH_WINDOW_H_
#define VISFORCE_LIBS_FORCE_WRENCH_WINDOW_H_

#include <Eigen/Core>
#include <cstdint>
#include <deque>
#include <optional>

#include "absl/functional/function_ref.h"
#include "absl/status/status.h"
#include "libs/geometry/spatial.h"

namespace visforce::force {

struct TimedWrench {
  uint64_t index = 0;         // arrival order, from 1
  double receive_time_s = 0;  // host monotonic clock
  geometry::Wrench raw;       // as the sensor reports it, in "sensor"
  uint32_t sequence = 0;      // the device's sample sequence number
  uint32_t status = 0;        // the device's status word
};

struct WrenchStats {
  geometry::Wrench mean;
  Eigen::Vector3d force_stddev_n = Eigen::Vector3d::Zero();    // per axis
  Eigen::Vector3d torque_stddev_nm = Eigen::Vector3d::Zero();  // per axis
  uint32_t samples = 0;
  TimedWrench last;  // newest sample in the window
};

// Spread under which the sensor counts as still (taring needs it still).
struct StillLimits {
  double force_stddev_n = 1.0;    // on any axis
  double torque_stddev_nm = 0.1;  // on any axis
};

// OK if no axis of `stats` spreads more than `limits`; otherwise
// FailedPrecondition giving the measured spread over `window_s` seconds.
absl::Status CheckStill(const WrenchStats& stats, double window_s,
                        const StillLimits& limits = {});

// Keeps the samples of the last `capacity_s` seconds before the newest.
// Not thread-safe: the owner guards it.
class WrenchWindow {
 public:
  explicit WrenchWindow(double capacity_s) : capacity_s_(capacity_s) {}

  // Appends a reading received at `receive_time_s` (not earlier than the
  // previous one), numbers it and drops what is older than the capacity.
  const TimedWrench& Add(double receive_time_s, const geometry::Wrench& raw,
                         uint32_t sequence, uint32_t status);

  // Newest sample, or nullptr.
  const TimedWrench* Latest() const;
  // Seconds since the newest sample; nullopt when there is none.
  std::optional<double> LatestAge(double now_s) const;

  // Mean and per-axis standard deviation of the samples received at or
  // after `since_s`; nullopt when there is none.
  std::optional<WrenchStats> Stats(double since_s) const;
  // How many samples were received at or after `since_s`.
  uint64_t CountSince(double since_s) const;

  // Calls `f` on each kept sample with an index above `after`, oldest
  // first.
  void ForEachAfter(uint64_t after,
                    absl::FunctionRef<void(const TimedWrench&)> f) const;

 private:
  double capacity_s_;
  uint64_t count_ = 0;
  std::deque<TimedWrench> samples_;
};

}  // namespace visforce::force

#endif  // VISFORCE_LIBS_FORCE_WRENCH_WINDOW_H_
