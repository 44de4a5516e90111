#include "sim/wire/realtime.h"

#include <errno.h>
#include <poll.h>
#include <string.h>
#include <time.h>

#include <algorithm>
#include <cmath>

#include "absl/strings/str_cat.h"

namespace visforce::sim::wire {

absl::Status WaitReadable(int fd, SteadyClock::time_point deadline) {
  while (true) {
    const auto left = deadline - SteadyClock::now();
    const int64_t ns = std::max<int64_t>(
        0, std::chrono::duration_cast<std::chrono::nanoseconds>(left).count());
    timespec ts{static_cast<time_t>(ns / 1000000000),
                static_cast<long>(ns % 1000000000)};
    pollfd p{fd, POLLIN, 0};
    const int r = ::ppoll(&p, 1, &ts, nullptr);
    if (r > 0) return absl::OkStatus();
    if (r == 0) return absl::DeadlineExceededError("not readable in time");
    if (errno != EINTR) {
      return absl::UnavailableError(absl::StrCat("ppoll: ", strerror(errno)));
    }
  }
}

absl::Status PacketLoss::Set(double probability) {
  if (!(probability >= 0 && probability <= 1)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "packet loss probability must be in [0, 1], got ", probability));
  }
  probability_ = probability;
  return absl::OkStatus();
}

bool PacketLoss::Draw() {
  if (probability_ <= 0) return false;
  return std::uniform_real_distribution<double>(0, 1)(rng_) < probability_;
}

void IntervalWindow::Add(double seconds) {
  ++total_;
  if (capacity_ == 0) return;
  if (samples_.size() < capacity_) {
    samples_.push_back(seconds);
  } else {
    samples_[next_] = seconds;
    next_ = (next_ + 1) % capacity_;
  }
}

double IntervalWindow::Percentile(double q) const {
  if (samples_.empty()) return 0;
  std::vector<double> s = samples_;
  const double clamped = std::clamp(q, 0.0, 1.0);
  size_t rank = static_cast<size_t>(std::ceil(clamped * s.size()));
  rank = std::clamp<size_t>(rank, 1, s.size());
  std::nth_element(s.begin(), s.begin() + (rank - 1), s.end());
  return s[rank - 1];
}

double IntervalWindow::ShareWithin(double lo, double hi) const {
  if (samples_.empty()) return 0;
  const auto n = std::count_if(samples_.begin(), samples_.end(),
                               [&](double v) { return v >= lo && v <= hi; });
  return static_cast<double>(n) / static_cast<double>(samples_.size());
}

double IntervalWindow::Max() const {
  if (samples_.empty()) return 0;
  return *std::max_element(samples_.begin(), samples_.end());
}

}  // namespace visforce::sim::wire
