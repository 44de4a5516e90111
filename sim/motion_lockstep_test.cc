// The control laws (libs/motion) on the lockstep twin, judged by its truth
// (sim/insertion_trial.h: the true workpiece placed off its seat, the
// twin's true contact wrench and pin states).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "sim/insertion_trial.h"
#include "sim/scenario_loader.h"

namespace visforce::sim {
namespace {

Scenario PaperDefault() {
  absl::StatusOr<Scenario> s = LoadScenarioFile(
      VISFORCE_SOURCE_DIR "/sim/scenarios/paper_default.textproto");
  EXPECT_TRUE(s.ok()) << s.status();
  return *s;
}

// Aligned to 10 um (the grasp offset of the scenario seed still tilts the
// tool axis against the pins), from the pin tips: the whole 25 mm of
// pins inserted by the law, seated by it and in the physics, within the
// issue's bounds: peak true |T| 3.17 N·m (4.9 before the twin's weld took
// impacts as a spring), lateral 8.3 N.
TEST(InsertLockstep, SeatsWhenAligned) {
  InsertionTrialSpec spec;
  spec.dx_m = 10e-6;
  // Aligned, the pins are not felt before the face, so the lead-in never
  // says the shanks (InsertParams::lead_in_length_m); the seat depth does,
  // 16 mm short of it (shank_length_m): 98 s (70 s at the cone speed).
  spec.max_s = 150.0;
  absl::StatusOr<InsertionTrialResult> r =
      RunInsertionTrial(PaperDefault(), spec);
  ASSERT_TRUE(r.ok()) << r.status();
  std::printf("seated %d (truth %d) in %.1f s: lateral %.1f N, |T| %.2f N·m, "
              "push %.1f N\n",
              r->law_done, r->pins_seated, r->time_s, r->peak_lateral_n,
              r->peak_torque_nm, r->peak_push_n);
  EXPECT_TRUE(r->law_done) << motion::FormatStop(r->stop);
  EXPECT_TRUE(r->pins_seated);
  EXPECT_LE(r->peak_lateral_n, 40.0);
  EXPECT_LE(r->peak_torque_nm, 4.0);
  EXPECT_LE(r->peak_push_n, spec.params.insertion_force_n + 10.0);
  EXPECT_LT(r->time_s, 120.0);
}

// Started 15 mm short of the pins (an approach that stopped on a false
// contact), 1.5 mm off: nothing is felt for the first 15 mm, so the
// lead-in is not taken for passed and the pins' cones are met at the cone
// speed (0.5 mm/s), not the shank's (2 mm/s, which on the real-time twin
// met them at 9.5 N·m and aborted): it seats within the lateral
// bound and the true |F| stays under the abort limit.
TEST(InsertLockstep, StartedShortOfThePinsMeetsThemAtTheConeSpeed) {
  InsertionTrialSpec spec;
  spec.dx_m = 1.5e-3;
  spec.start_clearance_m = 0.015;
  spec.max_s = 150.0;
  double fastest_at_touch_mps = 0;
  bool touched = false;
  double last_depth = 0;
  spec.observer = [&](LockstepMotion& m) {
    if (m.records().empty()) return;
    const double depth = m.records().back().depth_m;
    if (!touched && m.cycle_contact_mean().force.norm() > 1.0) {
      touched = true;
      fastest_at_touch_mps = (depth - last_depth) / 0.004;
    }
    last_depth = depth;
  };
  absl::StatusOr<InsertionTrialResult> r =
      RunInsertionTrial(PaperDefault(), spec);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_TRUE(touched);
  EXPECT_LE(fastest_at_touch_mps, spec.params.max_speed_mps * 1.01);
  EXPECT_TRUE(r->law_done) << motion::FormatStop(r->stop);
  EXPECT_TRUE(r->pins_seated);
  EXPECT_LT(r->peak_force_n, spec.params.abort_force_n);
  std::printf("met the pins at %.2f mm/s; %s in %.1f s, peak |F| %.1f N, "
              "|T| %.2f N·m\n",
              fastest_at_touch_mps * 1e3,
              r->law_done ? "seated" : motion::FormatStop(r->stop).c_str(),
              r->time_s, r->peak_force_n, r->peak_torque_nm);
}

// 4.5 mm off, outside the pins' 3.05 mm capture: the pin tip stands on the
// face beside its hole. Detected (blocked at the push short of the seat
// without a side load), backed off along the axis, the reason in the
// result, and the true force never above the abort limit.
TEST(InsertLockstep, BeyondCaptureIsDetectedAndBackedOff) {
  InsertionTrialSpec spec;
  spec.dx_m = 4.5e-3;
  absl::StatusOr<InsertionTrialResult> r =
      RunInsertionTrial(PaperDefault(), spec);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_FALSE(r->law_done);
  EXPECT_FALSE(r->pins_seated);
  EXPECT_EQ(r->stop.reason, motion::StopReason::kBeyondCapture)
      << motion::FormatStop(r->stop);
  EXPECT_TRUE(r->backed_off);
  EXPECT_GE(r->depth_m - r->final_depth_m, spec.params.backoff_m - 1e-4);
  EXPECT_LT(r->peak_force_n, spec.params.abort_force_n);
  EXPECT_LT(r->depth_m, 0.005);  // blocked near the pin tip
}

// Faults mid-insert, on the cone (1.5 mm off, 4 s in): the sensor stream
// stalls -> from the cycle its last sample is older than max_wrench_age_s
// (8 ms, within 2 RSI cycles) the setpoint holds, and after
// max_wrench_gap_s (50 ms) of that the law fails, the setpoint frozen (no
// back-off: nothing to guide it); the RSI link drops -> the move fails,
// link lost.
TEST(InsertLockstep, WrenchStallHoldsWithinTwoCyclesThenStops) {
  InsertionTrialSpec spec;
  spec.dx_m = 1.5e-3;
  int cycle = 0;
  int stopped_cycle = 0;
  motion::Joints held{};
  bool moved_while_stale = false;
  spec.observer = [&](LockstepMotion& m) {
    if (++cycle == 1000) m.SetWrenchStalled(true);
    const motion::ControlSnapshot& snap = m.control().snapshot();
    if (cycle == 1003) held = snap.commanded;
    if (cycle > 1003 && stopped_cycle == 0 && snap.commanded != held) {
      moved_while_stale = true;
    }
    if (stopped_cycle == 0 &&
        snap.move.result == motion::MoveResult::kFailed) {
      stopped_cycle = cycle;
    }
  };
  spec.max_s = 6.0;
  absl::StatusOr<InsertionTrialResult> r =
      RunInsertionTrial(PaperDefault(), spec);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_EQ(r->stop.reason, motion::StopReason::kWrenchStale)
      << motion::FormatStop(r->stop);
  EXPECT_FALSE(r->backed_off);  // no inputs to guide a retraction
  EXPECT_FALSE(moved_while_stale);
  // The last fresh sample is at most 2 cycles old on the cycle after the
  // stall, older on the third: held from then, failed 50 ms later.
  const int gap_cycles = static_cast<int>(
      std::ceil(spec.params.max_wrench_gap_s / 0.004));
  EXPECT_GT(stopped_cycle, 1000 + gap_cycles);
  EXPECT_LE(stopped_cycle, 1003 + gap_cycles + 1);
}

TEST(InsertLockstep, RsiLinkLossFailsTheMove) {
  InsertionTrialSpec spec;
  spec.dx_m = 1.5e-3;
  int cycle = 0;
  spec.observer = [&](LockstepMotion& m) {
    if (++cycle == 1000) m.SetRsiLinkDown(true);
  };
  spec.max_s = 6.0;
  absl::StatusOr<InsertionTrialResult> r =
      RunInsertionTrial(PaperDefault(), spec);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_FALSE(r->law_done);
  EXPECT_EQ(r->stop.reason, motion::StopReason::kLinkLost)
      << motion::FormatStop(r->stop);
}

}  // namespace
}  // namespace visforce::sim
