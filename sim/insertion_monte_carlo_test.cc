// The Monte-Carlo insertion on the lockstep twin, in CI: 50 trials
// (seeds 1..50 of the draw, five tests of ten so that ctest spreads them
// over the cores), each with its own scenario seed (robot error, grasp
// offset, sensor noise), the true workpiece at contact height with both pins
// off their holes within a 3.0 mm disc, +-1 deg of tilt and +-0.25 deg of
// twist, libs/motion's Insert law (the code visforce-motion runs) pushing it
// home, judged by the twin's truth (sim/insertion_trial.h).
//
// What holds for every trial: it seats, in the law's judgement and in the
// physics' truth, at the true seat (the law is given the depth as the job
// would know it: sim/insertion_trial.h seat_depth_sigma_m); the true
// lateral force stays within the 40 N, the axial overshoot within
// its 10 N (at most 5.3 N over these 50; holes wedged on the shanks
// advance at 0.15 mm/s: libs/motion/insert.h wedge_push_n) and the peak |T|
// within its 4 N·m (at most 3.86 N·m, trial 32; 3.87 N·m, trial 7, the
// face landing on the mount, before the seat speed fell from 0.15 to 0.12
// mm/s; 3.97 N·m, trial 32, before the cones' first half throttled on the
// unfiltered load too). The test is deterministic (same
// seeds, same numbers); each trial prints its figures.
// bench/insertion_bench runs 1000 and prints the distributions.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <vector>

#include "libs/geometry/statistics.h"
#include "libs/kinematics/kr210.h"
#include "sim/insertion_trial.h"
#include "sim/scenario_loader.h"

namespace visforce::sim {
namespace {

constexpr int kTrials = 50;
constexpr int kChunk = 10;

const Scenario& PaperDefault() {
  static const Scenario* s = [] {
    absl::StatusOr<Scenario> loaded = LoadScenarioFile(
        VISFORCE_SOURCE_DIR "/sim/scenarios/paper_default.textproto");
    EXPECT_TRUE(loaded.ok()) << loaded.status();
    return new Scenario(loaded.ok() ? *loaded : Scenario());
  }();
  return *s;
}

// The bench's draw (bench/insertion_bench --seed=1): trial i here is its
// trial i.
std::vector<InsertionTrialSpec> Draw() {
  std::vector<InsertionTrialSpec> specs = DrawInsertionTrials(
      PaperDefault(), kTrials, 1, 3.0e-3, 1.0 * kinematics::kDegToRad,
      0.25 * kinematics::kDegToRad);
  for (InsertionTrialSpec& spec : specs) {
    // Past the law's own timeout (and its back-off), so every trial ends
    // by the law.
    spec.max_s = spec.params.timeout_s + 10.0;
  }
  return specs;
}

class InsertionMonteCarlo : public ::testing::TestWithParam<int> {};

TEST_P(InsertionMonteCarlo, EveryTrialSeatsWithinTheForceLimits) {
  const std::vector<InsertionTrialSpec> specs = Draw();
  const int first = GetParam() * kChunk;
  int seated = 0;
  std::vector<double> torque, overshoot, t_seat;
  for (int i = first; i < first + kChunk; ++i) {
    const InsertionTrialSpec& spec = specs[static_cast<size_t>(i)];
    absl::StatusOr<InsertionTrialResult> r =
        RunInsertionTrial(PaperDefault(), spec);
    ASSERT_TRUE(r.ok()) << "trial " << i << ": " << r.status();
    const double push = spec.params.insertion_force_n;
    std::printf(
        "trial %2d: pin off %.2f mm: %-50s lateral %5.1f N, |T| %5.2f N·m, "
        "overshoot %5.1f N, %6.1f s, depth %.2f mm (given %.2f, seat "
        "%.2f), push centred %.0f mm out\n",
        i, r->start_pin_offset_m * 1e3,
        r->law_done ? "seated" : motion::FormatStop(r->stop).c_str(),
        r->peak_lateral_n, r->peak_torque_nm, r->peak_push_n - push,
        r->time_s, r->depth_m * 1e3, r->seat_depth_m * 1e3,
        r->true_seat_depth_m * 1e3, r->seat_cop_radius_m * 1e3);
    // "Seated" is the truth's too, and a failure is said and backed off.
    EXPECT_EQ(r->law_done, r->pins_seated) << "trial " << i;
    if (r->law_done) {
      ++seated;
      t_seat.push_back(r->time_s);
      // Where the law stopped is the true seat (as the robot's FK reads
      // it), not merely somewhere near the depth it was given.
      EXPECT_NEAR(r->depth_m, r->true_seat_depth_m, 1e-4) << "trial " << i;
      // The push it judged spread over the face, as its records show it
      // over the dwell (on trials 0-199: 33-217 mm out).
      EXPECT_GE(r->seat_cop_radius_m, 0) << "trial " << i;
      EXPECT_LE(r->seat_cop_radius_m, spec.params.seat_cop_radius_m)
          << "trial " << i;
    } else {
      EXPECT_NE(r->stop.reason, motion::StopReason::kNone) << "trial " << i;
      EXPECT_TRUE(r->backed_off) << "trial " << i;
      EXPECT_GE(r->depth_m - r->final_depth_m, spec.params.backoff_m - 1e-4)
          << "trial " << i << ": " << motion::FormatStop(r->stop);
    }
    EXPECT_TRUE(r->law_done) << "trial " << i << ": "
                             << motion::FormatStop(r->stop);
    EXPECT_LE(r->peak_lateral_n, 40.0) << "trial " << i;
    EXPECT_LE(r->peak_push_n - push, 10.0) << "trial " << i;
    EXPECT_LE(r->peak_torque_nm, 4.0) << "trial " << i;
    torque.push_back(r->peak_torque_nm);
    overshoot.push_back(r->peak_push_n - push);
  }
  std::printf(
      "trials %d..%d: %d of %d seated; peak |T| p50 %.2f N·m, overshoot p50 "
      "%.1f N, time to seat p50 %.1f s\n",
      first, first + kChunk - 1, seated, kChunk,
      geometry::Quantile(torque, 0.5), geometry::Quantile(overshoot, 0.5),
      t_seat.empty() ? 0.0 : geometry::Quantile(t_seat, 0.5));
  EXPECT_EQ(seated, kChunk);
}

INSTANTIATE_TEST_SUITE_P(Chunks, InsertionMonteCarlo,
                         ::testing::Range(0, kTrials / kChunk));

}  // namespace
}  // namespace visforce::sim
