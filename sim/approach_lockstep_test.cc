// MoveLinear and the visually guided Approach (libs/motion) on the lockstep
// twin, judged by its truth: the tool on its line, the pins' lateral error
// at contact open vs closed loop with the robot's absolute error on
// (sim/approach_trial.h), contact detected within 2 cycles of the true
// force crossing, and a halt when the tracker loses the body.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <vector>

#include "libs/motion/moves.h"
#include "sim/approach_trial.h"
#include "sim/lockstep_motion.h"
#include "sim/scenario_loader.h"

namespace visforce::sim {
namespace {

Scenario PaperDefault() {
  absl::StatusOr<Scenario> s = LoadScenarioFile(
      VISFORCE_SOURCE_DIR "/sim/scenarios/paper_default.textproto");
  EXPECT_TRUE(s.ok()) << s.status();
  return *s;
}

// The commanded joints' FK stays on the straight line every cycle, and the
// robot (its encoders, through the same model) follows it.
TEST(MoveLinearLockstep, TheToolMovesOnTheLine) {
  const Scenario scenario = PaperDefault();
  motion::RsiControlOptions options;
  options.cell = LockstepMotion::CellModelFromScenario(scenario);
  auto lm = LockstepMotion::Create(scenario, options);
  ASSERT_TRUE(lm.ok()) << lm.status();
  (*lm)->StepFor(0.02);
  motion::RsiControl& control = (*lm)->control();
  const auto kin =
      *kinematics::Kr210Kinematics::Create(options.cell.kinematics);
  const auto fk = [&](const geometry::Joints& q) {
    return *kin.Forward(q, options.cell.X_flange_tool);
  };
  const Eigen::Isometry3d X0 = fk(control.snapshot().commanded);
  Eigen::Isometry3d X1 = X0;
  X1.translation() += Eigen::Vector3d(-0.10, 0.08, 0.06);
  X1.linear() = X0.linear() * Eigen::AngleAxisd(5 * kinematics::kDegToRad,
                                                Eigen::Vector3d::UnitX())
                                  .toRotationMatrix();
  auto law = motion::PrepareMoveLinear(control.cell(), control.snapshot(), X1,
                                       0.1, 0.5);
  ASSERT_TRUE(law.ok()) << law.status();
  const double L = (X1.translation() - X0.translation()).norm();
  const Eigen::Vector3d u = (X1.translation() - X0.translation()) / L;
  const auto off_line = [&](const Eigen::Isometry3d& X) {
    const Eigen::Vector3d d = X.translation() - X0.translation();
    return (d - d.dot(u) * u).norm();
  };
  double worst_commanded = 0, worst_measured = 0;
  int cycles = 0;
  (*lm)->SetObserver([&](LockstepMotion& m) {
    ++cycles;
    worst_commanded = std::max(worst_commanded,
                               off_line(fk(m.control().snapshot().commanded)));
    worst_measured =
        std::max(worst_measured, off_line(fk(m.control().snapshot().measured)));
  });
  ASSERT_NE((*lm)->Start(*std::move(law)), 0u);
  ASSERT_TRUE((*lm)->RunUntilEnded(10));
  const motion::MoveSnapshot& move = control.snapshot().move;
  EXPECT_EQ(move.result, motion::MoveResult::kDone)
      << motion::FormatStop(move.stop);
  EXPECT_GT(cycles, 300);
  EXPECT_LT(worst_commanded, 1e-6);
  EXPECT_LT(worst_measured, 0.2e-3);  // servo lag and encoder noise
  const Eigen::Isometry3d end = fk(control.snapshot().measured);
  EXPECT_LT((end.translation() - X1.translation()).norm(), 0.2e-3);
  std::printf(
      "MoveLinear %.0f mm: %d cycles, commanded off the line %.2g m, "
      "measured %.3f mm\n",
      L * 1e3, cycles, worst_commanded, worst_measured * 1e3);
}

// The comparison: from 50 mm in front of the true at-contact pose,
// with the robot's absolute error (seeded per trial), open loop vs closed
// loop lateral pin error at contact.
TEST(ApproachLockstep, ClosedLoopBeatsOpenLoopWellInsideTheCaptureRadius) {
  const Scenario scenario = PaperDefault();
  constexpr double kCaptureRadiusM = 3.05e-3;
  std::vector<double> open, closed;
  for (uint64_t seed : {11, 12, 13}) {
    for (bool closed_loop : {false, true}) {
      ApproachTrialSpec spec;
      spec.seed = seed;
      spec.closed_loop = closed_loop;
      absl::StatusOr<ApproachTrialResult> r = RunApproachTrial(scenario, spec);
      ASSERT_TRUE(r.ok()) << r.status();
      EXPECT_EQ(r->move.result, motion::MoveResult::kDone)
          << "seed " << seed << (closed_loop ? " closed: " : " open: ")
          << motion::FormatStop(r->move.stop);
      EXPECT_EQ(r->move.phase, motion::MotionPhase::kContact);
      EXPECT_LT(r->peak_force_n, 80.0);  // Insert's abort limit
      (closed_loop ? closed : open).push_back(r->end_pin_error_m);
      std::printf(
          "seed %d %s loop: pin error %.3f mm at contact (%.3f mm at "
          "the stand-off), %.2f s, peak |F| %.1f N\n",
          static_cast<int>(seed), closed_loop ? "closed" : "open  ",
          r->end_pin_error_m * 1e3, r->start_pin_error_m * 1e3, r->time_s,
          r->peak_force_n);
    }
  }
  const auto mean = [](const std::vector<double>& v) {
    double s = 0;
    for (double x : v) s += x;
    return s / v.size();
  };
  const double worst_closed = *std::max_element(closed.begin(), closed.end());
  std::printf(
      "open loop mean %.3f mm, closed loop mean %.3f mm (worst %.3f "
      "mm): %.1fx better\n",
      mean(open) * 1e3, mean(closed) * 1e3, worst_closed * 1e3,
      mean(open) / mean(closed));
  EXPECT_LT(worst_closed, kCaptureRadiusM / 3);
  EXPECT_LT(mean(closed), mean(open) / 2);
}

// The job's two steps on one twin: the approach from the 50 mm stand-off,
// closed loop on the tracker, to its contact with the pins, then the
// insertion from there with the seat depth the job would give it
// (sim/insertion_trial.h InsertFromHere). The approach's switch trips at
// 30 N on a bore pressed on its pin's cone, and the stiff cone keeps rising
// for the cycles of the stop (25-43 N; 29-50 N frozen). Frozen there, the
// robot held the load on by its servo's lag until the insertion started:
// its first cycle read 4.2-10.5 N·m (median 7.5, seeds 21-32) at the tool
// with the pins 0.29 m out, which it released first. Stepped back by the
// lag (ApproachParams::contact_step_back_s), 2.0-6.7 N·m (median 4.0).
// Seated by the truth; the true |F| under the abort limit; and from the
// release on (true |F_xy| under 30 N and |T| under 3 N·m) within the
// issue's 40 N lateral and 4 N·m.
TEST(ApproachLockstep, ThenTheInsertionSeatsFromItsContact) {
  const Scenario scenario = PaperDefault();
  for (uint64_t seed : {21, 22, 23, 24}) {
    ApproachTrialSpec spec;
    spec.seed = seed;
    spec.then_insert.emplace();
    spec.then_insert->max_s = 240.0;
    bool released = false;
    double start_torque = -1, lateral = 0, torque = 0;
    spec.then_insert->observer = [&](LockstepMotion& m) {
      const geometry::Wrench& w = m.cycle_contact_mean();
      const double f_xy = std::hypot(w.force.x(), w.force.y());
      if (start_torque < 0) start_torque = w.torque.norm();
      released = released || (f_xy < 30.0 && w.torque.norm() < 3.0);
      if (!released) return;
      lateral = std::max(lateral, f_xy);
      torque = std::max(torque, w.torque.norm());
    };
    absl::StatusOr<ApproachTrialResult> r = RunApproachTrial(scenario, spec);
    ASSERT_TRUE(r.ok()) << r.status();
    ASSERT_EQ(r->move.result, motion::MoveResult::kDone)
        << "seed " << seed << ": " << motion::FormatStop(r->move.stop);
    ASSERT_TRUE(r->insertion.has_value());
    const InsertionTrialResult& in = *r->insertion;
    std::printf(
        "seed %d: contact at pin error %.3f mm, peak |F| %.1f N; the "
        "insertion's first cycle %.2f N·m; %s in %.1f s; from the release "
        "on peak lateral %.1f N, |T| %.2f N·m; push %.1f N\n",
        static_cast<int>(seed), r->end_pin_error_m * 1e3, r->peak_force_n,
        start_torque,
        in.law_done ? "seated" : motion::FormatStop(in.stop).c_str(),
        in.time_s, lateral, torque, in.peak_push_n);
    EXPECT_TRUE(in.law_done) << "seed " << seed << ": "
                             << motion::FormatStop(in.stop);
    EXPECT_TRUE(in.pins_seated) << "seed " << seed;
    EXPECT_LT(in.peak_force_n, spec.then_insert->params.abort_force_n)
        << "seed " << seed;
    EXPECT_TRUE(released) << "seed " << seed;
    EXPECT_LT(start_torque, 6.0) << "seed " << seed;
    EXPECT_LE(lateral, 40.0) << "seed " << seed;
    EXPECT_LE(torque, 4.0) << "seed " << seed;
  }
}

// A hand-eye 2 mrad off (the real-time twin's calibrations come out at
// 1.8-2.2 mrad rms): the first tracker frames turn the goal at once. The
// law's turn rate is acceleration-bound, so the payload's inertia does not
// read as a contact: the law's contact |F| stays under 2.5 N until the
// truth touches (an unbounded rate step reads 3.6 N here, bounded 1.8 N),
// and the approach ends at the true contact. (On the real-time twin a rate
// step read 31-42 N and ended approaches at the stand-off, 50 mm short of
// the pins.)
TEST(ApproachLockstep, AnOrientationCorrectionAtTheStartIsNoContact) {
  ApproachTrialSpec spec;
  spec.seed = 14;
  spec.hand_eye_error_rad = 2e-3;
  double peak_before_touch_n = 0;
  bool touched = false;
  spec.observer = [&](LockstepMotion& m, double) {
    touched = touched || m.cycle_contact_mean().force.norm() > 1.0;
    if (touched) return;
    const motion::Vec3& f = m.control().snapshot().F_tool;
    peak_before_touch_n = std::max(
        peak_before_touch_n, std::sqrt(f[0] * f[0] + f[1] * f[1] + f[2] * f[2]));
  };
  absl::StatusOr<ApproachTrialResult> r =
      RunApproachTrial(PaperDefault(), spec);
  ASSERT_TRUE(r.ok()) << r.status();
  ASSERT_EQ(r->move.result, motion::MoveResult::kDone)
      << motion::FormatStop(r->move.stop);
  ASSERT_GE(r->force_crossed_cycle, 0);
  EXPECT_GE(r->end_cycle, r->force_crossed_cycle);
  EXPECT_LT(peak_before_touch_n, 2.5);
  std::printf("before the pins: law |F| peak %.2f N; contact at cycle %lld, "
              "ended at %lld\n",
              peak_before_touch_n,
              static_cast<long long>(r->force_crossed_cycle),
              static_cast<long long>(r->end_cycle));
}

// The law ends within 2 cycles of the F/T sensor's reports crossing the
// threshold (raw, less the reading at rest: independent of the law's
// gravity compensation), and the robot stops there. The contact at the
// pins leads the sensor's reports by a few cycles on the twin (see
// ApproachTrialResult::sensor_crossed_cycle): printed.
TEST(ApproachLockstep, ContactIsDetectedWithinTwoCycles) {
  ApproachTrialSpec spec;
  spec.seed = 21;
  spec.standoff_m = 0.001;
  absl::StatusOr<ApproachTrialResult> r =
      RunApproachTrial(PaperDefault(), spec);
  ASSERT_TRUE(r.ok()) << r.status();
  ASSERT_EQ(r->move.result, motion::MoveResult::kDone)
      << motion::FormatStop(r->move.stop);
  ASSERT_GE(r->sensor_crossed_cycle, 0);
  EXPECT_LE(r->end_cycle - r->sensor_crossed_cycle, 2);
  EXPECT_GE(r->end_cycle - r->sensor_crossed_cycle, 0);
  // Stopped: at 1 mm/s the setpoint steps back 12 um, the robot trailing
  // it by 8 ms of servo lag (8 um): it comes to rest within 20 um of where
  // it was when the law ended (4.6 um on with the setpoint frozen there).
  EXPECT_LT(r->coast_m, 0.02e-3);
  std::printf(
      "contact: at the pins at cycle %lld, in the sensor at %lld, "
      "the law ended at %lld; the tool moved %.1f um after, peak "
      "|F| %.1f N\n",
      static_cast<long long>(r->force_crossed_cycle),
      static_cast<long long>(r->sensor_crossed_cycle),
      static_cast<long long>(r->end_cycle), r->coast_m * 1e6, r->peak_force_n);
}

// The F/T stream stalls in the fast phase (at 20 mm/s, 50 mm from the
// pins): nothing moves on the old wrench, but stopping there would read
// as a contact (the payload's inertia), so the setpoint coasts on along
// its twist, braking; a stall shorter than max_wrench_gap_s (50 ms) is
// ridden out and the approach ends at the contact; a longer one fails
// kWrenchStale once the gap has passed.
struct StallRun {
  absl::StatusOr<ApproachTrialResult> result;
  bool moved_while_stale = false;
  double speed_before_mps = 0;  // commanded tool speed, last fresh cycle
  double speed_stale_mps = 0;   // the largest while stale
};

StallRun RunWithWrenchStall(uint64_t seed, double stall_at_s,
                            double stall_s) {
  ApproachTrialSpec spec;
  spec.seed = seed;
  StallRun run;
  bool stalled = false;
  motion::Joints last{};
  Eigen::Vector3d last_p = Eigen::Vector3d::Zero();
  spec.observer = [&](LockstepMotion& m, double t) {
    const motion::ControlSnapshot& snap = m.control().snapshot();
    absl::StatusOr<Eigen::Isometry3d> fk = m.control().kinematics().Forward(
        snap.commanded, m.control().cell().X_flange_tool);
    ASSERT_TRUE(fk.ok());
    const double speed = (fk->translation() - last_p).norm() / 0.004;
    if (stalled) {
      if (snap.commanded != last) run.moved_while_stale = true;
      run.speed_stale_mps = std::max(run.speed_stale_mps, speed);
    } else if (t < stall_at_s) {
      run.speed_before_mps = speed;
    }
    const bool stall = t >= stall_at_s && t < stall_at_s + stall_s;
    if (stall != stalled) m.SetWrenchStalled(stall);
    stalled = stall;
    last = snap.commanded;
    last_p = fk->translation();
  };
  run.result = RunApproachTrial(PaperDefault(), spec);
  return run;
}

TEST(ApproachLockstep, AShortWrenchStallAtSpeedCoastsAndTheApproachGoesOn) {
  StallRun run = RunWithWrenchStall(41, 0.6, 0.030);
  ASSERT_TRUE(run.result.ok()) << run.result.status();
  EXPECT_EQ(run.result->move.result, motion::MoveResult::kDone)
      << motion::FormatStop(run.result->move.stop);
  EXPECT_EQ(run.result->move.phase, motion::MotionPhase::kContact);
  EXPECT_GT(run.speed_before_mps, 0.015);  // it was in the fast phase
  EXPECT_TRUE(run.moved_while_stale);      // coasting, not stopped
  EXPECT_LE(run.speed_stale_mps, run.speed_before_mps + 1e-4);  // braking
  std::printf("stall of 30 ms at %.1f mm/s: coasted at up to %.1f mm/s, %s\n",
              run.speed_before_mps * 1e3, run.speed_stale_mps * 1e3,
              motion::FormatStop(run.result->move.stop).c_str());
}

// The same in the slow zone, where the lateral correction adds to the
// 1 mm/s (the hold once failed there at once: its speed test counted the
// lateral part): held, then on to the contact.
TEST(ApproachLockstep, AShortWrenchStallInTheSlowZoneHoldsAndTheApproachGoesOn) {
  ApproachTrialSpec spec;
  spec.seed = 41;
  spec.hand_eye_error_m = 1.0e-3;  // a lateral correction still closing
  double slow_since = -1;
  bool stalled = false, held = true, stalled_once = false;
  motion::Joints last{};
  spec.observer = [&](LockstepMotion& m, double t) {
    const motion::ControlSnapshot& snap = m.control().snapshot();
    if (slow_since < 0 && snap.move.phase == motion::MotionPhase::kSlow) {
      slow_since = t;
    }
    // The last sample turns stale (over 8 ms) on the third stalled cycle.
    if (stalled && t >= slow_since + 0.5 + 0.012 && snap.commanded != last) {
      held = false;
    }
    const bool stall =
        slow_since >= 0 && t >= slow_since + 0.5 && t < slow_since + 0.53;
    if (stall != stalled) m.SetWrenchStalled(stall);
    stalled_once = stalled_once || stall;
    stalled = stall;
    last = snap.commanded;
  };
  absl::StatusOr<ApproachTrialResult> r =
      RunApproachTrial(PaperDefault(), spec);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_TRUE(stalled_once);
  EXPECT_EQ(r->move.result, motion::MoveResult::kDone)
      << motion::FormatStop(r->move.stop);
  EXPECT_TRUE(held);
}

TEST(ApproachLockstep, AWrenchStallLongerThanTheGapFailsWrenchStale) {
  constexpr double kStallAtS = 0.6;
  StallRun run = RunWithWrenchStall(41, kStallAtS, 10.0);
  ASSERT_TRUE(run.result.ok()) << run.result.status();
  const ApproachTrialResult& r = *run.result;
  ASSERT_EQ(r.move.result, motion::MoveResult::kFailed);
  EXPECT_EQ(r.move.stop.reason, motion::StopReason::kWrenchStale)
      << motion::FormatStop(r.move.stop);
  // The last fresh sample is up to 2 cycles older than the stall; failed
  // once stale for longer than the gap.
  const double gap = ApproachTrialSpec().params.max_wrench_gap_s;
  EXPECT_GT(r.time_s, kStallAtS + gap);
  EXPECT_LT(r.time_s, kStallAtS + gap + 0.02);
  EXPECT_EQ(r.setpoint_moved_rad, 0.0);  // frozen after the failure
}

// The tracker loses ee_body mid-approach: the law halts within the gap
// (the setpoint stops), and the true robot stops.
TEST(ApproachLockstep, TrackerLostHalts) {
  ApproachTrialSpec spec;
  spec.seed = 31;
  constexpr double kLostAtS = 1.0;
  spec.observer = [&](LockstepMotion& m, double t) {
    if (t >= kLostAtS && t < kLostAtS + 0.004) {
      ASSERT_TRUE(m.cell().tracker().SetBodyHidden("ee_body", true).ok());
    }
  };
  absl::StatusOr<ApproachTrialResult> r =
      RunApproachTrial(PaperDefault(), spec);
  ASSERT_TRUE(r.ok()) << r.status();
  ASSERT_EQ(r->move.result, motion::MoveResult::kFailed);
  EXPECT_EQ(r->move.stop.reason, motion::StopReason::kTrackingStale)
      << motion::FormatStop(r->move.stop);
  // Lost at 1.0 s: the last frame was exposed before that; halted once its
  // age passed the gap (plus the tracker's latency and one cycle).
  const double gap = spec.params.max_tracking_gap_s;
  EXPECT_GT(r->time_s, kLostAtS + gap - 0.01);
  EXPECT_LT(r->time_s, kLostAtS + gap + 0.02);
  EXPECT_GT(r->move.stop.value, gap);
  EXPECT_EQ(r->setpoint_moved_rad, 0.0);  // frozen
  // Truth: the robot stops (at 20 mm/s, 8 ms of servo lag is 0.16 mm).
  EXPECT_LT(r->coast_m, 0.16e-3);
  std::printf(
      "tracker lost at %.3f s: halted at %.3f s (%s); the tool moved "
      "%.1f um after\n",
      kLostAtS, r->time_s, motion::FormatStop(r->move.stop).c_str(),
      r->coast_m * 1e6);
}

}  // namespace
}  // namespace visforce::sim
