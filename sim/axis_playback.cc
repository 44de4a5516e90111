#include "sim/axis_playback.h"

#include <algorithm>
#include <cmath>

namespace visforce::sim {

void AxisPlayback::Keep(const Reading& r) {
  if (n_ == kKept) {
    for (int i = 1; i < kKept; ++i) kept_[i - 1] = kept_[i];
    --n_;
  }
  kept_[n_++] = r;
}

void AxisPlayback::Push(double controller_s, const geometry::Joints& q,
                        double physics_s) {
  if (n_ > 0 && controller_s == Newest().t) return;
  const double lag = physics_s - controller_s;
  if (n_ == 0 || controller_s < Newest().t ||
      lag - OffsetAt(physics_s) > kReanchorCycles * cycle_s_) {
    // The first reading, the controller's clock gone back (a new one), or
    // a reading seen far later than the offset says (its clock stood: the
    // thread stalled, or RSI stopped): start over from this reading.
    n_ = 0;
    lags_n_ = 0;
    lags_next_ = 0;
    offset_ref_s_ = target_s_ = lag;
    ref_physics_s_ = physics_s;
  }
  lags_[lags_next_] = lag;
  lags_next_ = (lags_next_ + 1) % kWindow;
  lags_n_ = std::min(lags_n_ + 1, kWindow);
  const double least =
      *std::min_element(lags_.begin(), lags_.begin() + lags_n_);
  offset_ref_s_ = OffsetAt(physics_s);
  ref_physics_s_ = physics_s;
  target_s_ = least;
  Keep({controller_s, q});
}

double AxisPlayback::OffsetAt(double physics_s) const {
  const double most = kSlewRate * std::max(0.0, physics_s - ref_physics_s_);
  return offset_ref_s_ + std::clamp(target_s_ - offset_ref_s_, -most, most);
}

std::optional<geometry::Joints> AxisPlayback::At(double physics_s) const {
  if (n_ == 0) return std::nullopt;
  const double t = physics_s - OffsetAt(physics_s) - delay_s_;
  if (n_ == 1 || t <= kept_[0].t) return kept_[0].q;
  // The bracket [a, b] around t; past the newest, the last two, on at their
  // speed for up to one cycle.
  int b = 1;
  while (b < n_ - 1 && kept_[b].t < t) ++b;
  const Reading& ra = kept_[b - 1];
  const Reading& rb = kept_[b];
  // More than a cycle past the newest: no reading is coming (RSI stopped),
  // and the robot stands where its controller has it.
  if (t > rb.t + cycle_s_) return rb.q;
  const double f = (t - ra.t) / (rb.t - ra.t);
  geometry::Joints out;
  for (int i = 0; i < geometry::kNumJoints; ++i) {
    out[i] = ra.q[i] + f * (rb.q[i] - ra.q[i]);
  }
  return out;
}

}  // namespace visforce::sim
