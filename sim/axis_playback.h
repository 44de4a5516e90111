// The robot's axes played back to the real-time physics by the controller's
// own clock.
//
// The KUKA emulator's servo model has the axes at the end of each RSI
// cycle, at its controller time (cycles x rsi_cycle_s). The physics thread
// reads them every 2 ms chunk of a jittery wall clock, so when a new reading
// is first seen wanders by up to a chunk and more. Ramping to each new
// reading from when it was seen made the payload's speed follow that
// wander: on the whole job at 20 mm/s the approach read 7-31 moving cycles
// over 10 N along the motion (the weld's reaction to the payload's
// acceleration), none of them within 3 cycles of a late RSI reply. Played
// back at physics time minus the clocks' offset and a fixed delay,
// linearly between the readings around it, the payload moves as the servo
// did: none in two runs, one of them beside two busy loops. The delay
// covers a chunk's ramp and a reading seen up to that late; a later one is
// stood in for by the last speed, for up to a cycle.
//
// Pure: no clock, no threads. The offset (physics time - controller time)
// follows the least seen over the last kWindow readings (the one seen
// soonest) at most kSlewRate seconds a second, so the playback runs up to
// 2.5 % fast or slow while it does and never goes back. A controller whose
// clock lost a few ms (its emulator resynchronizes after an overrun) is so
// taken up smoothly; an offset that only ever fell (the least seen since
// the start) had the playback run ahead of its readings after each such
// loss, hold and jump: 49 such cycles in one run. A reading more than
// kReanchorCycles cycles later than the offset says (the controller's
// thread stalled, RSI stopped and restarted) starts the playback anew from
// it.
#ifndef VISFORCE_SIM_AXIS_PLAYBACK_H_
#define VISFORCE_SIM_AXIS_PLAYBACK_H_

#include <array>
#include <optional>

#include "libs/geometry/spatial.h"

namespace visforce::sim {

class AxisPlayback {
 public:
  static constexpr double kReanchorCycles = 3;
  static constexpr int kWindow = 64;
  static constexpr double kSlewRate = 0.025;

  // cycle_s: the RSI cycle (the unit of the re-anchoring); delay_s: how far
  // behind the readings the playback runs.
  AxisPlayback(double cycle_s, double delay_s)
      : cycle_s_(cycle_s), delay_s_(delay_s) {}

  // The controller's axes `q` at its time `controller_s`, read when the
  // physics is at `physics_s`. A reading at the same controller time as the
  // newest is ignored; an older one resets the playback to it.
  void Push(double controller_s, const geometry::Joints& q, double physics_s);

  // The axes at physics time `physics_s` (nullopt before the first reading):
  // the readings interpolated at physics_s - offset - delay_s (the oldest
  // kept before them); past the newest, on at the last two's speed for up
  // to one cycle (the next reading is late or not seen yet), and beyond
  // that the newest (the robot stands where its controller has it when it
  // sends nothing more).
  std::optional<geometry::Joints> At(double physics_s) const;

 private:
  struct Reading {
    double t = 0;  // controller time
    geometry::Joints q{};
  };
  // The newest readings, oldest first: enough for a delay of two cycles.
  static constexpr int kKept = 4;
  void Keep(const Reading& r);
  const Reading& Newest() const { return kept_[n_ - 1]; }

  double cycle_s_, delay_s_;
  std::array<Reading, kKept> kept_{};
  int n_ = 0;
  // The offset played back at physics time p: from offset_ref_s_ at
  // ref_physics_s_ towards target_s_ at kSlewRate.
  double OffsetAt(double physics_s) const;
  double offset_ref_s_ = 0, ref_physics_s_ = 0, target_s_ = 0;
  // The lags (physics time - controller time) of the last kWindow readings
  // when seen: a ring of lags_n_, the next one at lags_next_.
  std::array<double, kWindow> lags_{};
  int lags_n_ = 0, lags_next_ = 0;
};

}  // namespace visforce::sim

#endif  // VISFORCE_SIM_AXIS_PLAYBACK_H_
