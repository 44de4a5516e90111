// Timing helpers shared by the emulators: a steady-clock readiness wait with
// sub-millisecond resolution, an optional SCHED_FIFO priority for a cycle
// thread, and a window of interval samples with percentiles.
#ifndef VISFORCE_SIM_WIRE_REALTIME_H_
#define VISFORCE_SIM_WIRE_REALTIME_H_

#include <chrono>
#include <cstddef>
#include <cstdint>
#include <random>
#include <vector>

#include "absl/status/status.h"
#include "libs/drivers/common/thread_priority.h"

namespace visforce::sim::wire {

using SteadyClock = std::chrono::steady_clock;

// Waits until `fd` is readable or `deadline` passes (ppoll, nanosecond
// timeout; the socket helpers' poll rounds up to whole milliseconds, too
// coarse inside a 4 ms cycle). OK = readable; DeadlineExceeded = timed out.
absl::Status WaitReadable(int fd, SteadyClock::time_point deadline);

// SCHED_FIFO for a cycle thread (libs/drivers/common/thread_priority.h).
using drivers::TryRealtimePriority;

// Seeded packet loss on an emulated link: each datagram is lost with the
// set probability. Not thread-safe; the emulator guards it.
class PacketLoss {
 public:
  explicit PacketLoss(uint64_t seed, double probability = 0)
      : rng_(seed), probability_(probability) {}
  // InvalidArgument outside [0, 1] (the old probability stays).
  absl::Status Set(double probability);
  double probability() const { return probability_; }
  // True: lose this datagram.
  bool Draw();

 private:
  std::mt19937_64 rng_;
  double probability_;
};

// The last `capacity` samples (seconds) and how many were ever added.
class IntervalWindow {
 public:
  explicit IntervalWindow(size_t capacity) : capacity_(capacity) {}
  void Add(double seconds);
  size_t size() const { return samples_.size(); }
  size_t total() const { return total_; }
  // Nearest-rank percentile of the window, q in [0, 1]; 0 when empty.
  double Percentile(double q) const;
  double Max() const;
  // The share of the window in [lo, hi]; 0 when empty.
  double ShareWithin(double lo, double hi) const;

 private:
  size_t capacity_;
  size_t next_ = 0;
  size_t total_ = 0;
  std::vector<double> samples_;
};

}  // namespace visforce::sim::wire

#endif  // VISFORCE_SIM_WIRE_REALTIME_H_
