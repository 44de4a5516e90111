// Bookkeeping of a tracker link (tracking service): frame gaps, frame rate,
// latency, whether frames still arrive, and when to drop the link and
// connect again. Fed frame numbers and host times; no sockets, no clock.
#ifndef VISFORCE_LIBS_TRACKING_LINK_MONITOR_H_
#define VISFORCE_LIBS_TRACKING_LINK_MONITOR_H_

#include <cstdint>
#include <deque>
#include <optional>

namespace visforce::tracking {

struct LinkMonitorOptions {
  // The newest frame is older than this: the link is not live.
  double frame_timeout_s = 0.1;
  // A link that delivered frames and then fell silent this long is dropped
  // and connected again.
  double reconnect_after_s = 2.0;
};

// Camera mid-exposure to transmit, in seconds, from the tracker's
// high-resolution clock; nullopt when the tracker gives no clock frequency
// or the ticks are not in order.
std::optional<double> FrameLatencySeconds(uint64_t camera_mid_exposure_ticks,
                                          uint64_t transmit_ticks,
                                          uint64_t clock_frequency_hz);

// Not thread-safe: the owner guards it.
class LinkMonitor {
 public:
  explicit LinkMonitor(const LinkMonitorOptions& options) : options_(options) {}

  // A new connection at `now_s`: the silence clock starts now and the
  // received count starts again (gaps and the last frame number carry on).
  void OnConnected(double now_s);

  // Records a frame received at `now_s` (host monotonic clock), with the
  // latency the tracker reports for it, if any. Returns the number of
  // frames missing before it (a gap in the frame numbers; 0 if none).
  uint64_t OnFrame(int64_t frame_number, double now_s,
                   std::optional<double> latency_s);

  // The newest frame is younger than frame_timeout_s.
  bool Live(double now_s) const {
    return now_s - last_frame_time_s_ < options_.frame_timeout_s;
  }
  // The link delivered frames since it connected and then none for
  // reconnect_after_s.
  bool ShouldReconnect(double now_s) const {
    return now_s - last_frame_time_s_ > options_.reconnect_after_s &&
           frames_received_ > 0;
  }

  // -1 before the first frame.
  int64_t last_frame_number() const { return last_frame_number_; }
  // Host time of the newest frame (or of the connection, if later).
  double last_frame_time_s() const { return last_frame_time_s_; }
  double last_frame_age_s(double now_s) const {
    return now_s - last_frame_time_s_;
  }
  // Age of the newest frame itself (not of the connection); nullopt before
  // the first frame.
  std::optional<double> newest_frame_age_s(double now_s) const {
    if (newest_frame_s_ < 0) return std::nullopt;
    return now_s - newest_frame_s_;
  }
  // Since the last OnConnected.
  uint64_t frames_received() const { return frames_received_; }
  // Over the monitor's life (every connection).
  uint64_t frames_received_total() const { return frames_received_total_; }
  // Gaps in the frame numbers, summed over the monitor's life.
  uint64_t frames_missing() const { return frames_missing_; }
  // Frames in the second up to the newest one.
  double frame_rate_hz() const {
    return static_cast<double>(frame_times_s_.size());
  }
  // Of the newest frame that reported one; 0 before.
  double latency_s() const { return latency_s_; }

 private:
  const LinkMonitorOptions options_;
  double last_frame_time_s_ = -1e9;
  int64_t last_frame_number_ = -1;
  double newest_frame_s_ = -1;
  uint64_t frames_received_ = 0;
  uint64_t frames_received_total_ = 0;
  uint64_t frames_missing_ = 0;
  double latency_s_ = 0;
  std::deque<double> frame_times_s_;  // the last second
};

}  // namespace visforce::tracking

#endif  // VISFORCE_LIBS_TRACKING_LINK_MONITOR_H_
