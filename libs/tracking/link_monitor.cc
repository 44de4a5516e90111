#include "libs/tracking/link_monitor.h"

namespace visforce::tracking {

std::optional<double> FrameLatencySeconds(uint64_t camera_mid_exposure_ticks,
                                          uint64_t transmit_ticks,
                                          uint64_t clock_frequency_hz) {
  if (clock_frequency_hz == 0 || transmit_ticks <= camera_mid_exposure_ticks) {
    return std::nullopt;
  }
  return static_cast<double>(transmit_ticks - camera_mid_exposure_ticks) /
         static_cast<double>(clock_frequency_hz);
}

void LinkMonitor::OnConnected(double now_s) {
  last_frame_time_s_ = now_s;
  frames_received_ = 0;
}

uint64_t LinkMonitor::OnFrame(int64_t frame_number, double now_s,
                              std::optional<double> latency_s) {
  ++frames_received_;
  ++frames_received_total_;
  newest_frame_s_ = now_s;
  uint64_t gap = 0;
  if (last_frame_number_ >= 0 && frame_number > last_frame_number_ + 1) {
    gap = static_cast<uint64_t>(frame_number - last_frame_number_ - 1);
    frames_missing_ += gap;
  }
  last_frame_number_ = frame_number;
  last_frame_time_s_ = now_s;
  frame_times_s_.push_back(now_s);
  while (!frame_times_s_.empty() && frame_times_s_.front() < now_s - 1.0) {
    frame_times_s_.pop_front();
  }
  if (latency_s.has_value()) latency_s_ = *latency_s;
  return gap;
}

}  // namespace visforce::tracking
