// The control laws (libs/motion) on the lockstep twin, judged by its truth
// (sim/insertion_trial.h: the true workpiece placed off its seat, the
// twin's true contact wrench and pin states).
#include <gtest/gtest.h>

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
// tool axis against the pins): seated by the law and in the physics, with
// the force bounds.
TEST(InsertLockstep, SeatsWhenAligned) {
  InsertionTrialSpec spec;
  spec.dx_m = 10e-6;
  absl::StatusOr<InsertionTrialResult> r =
      RunInsertionTrial(PaperDefault(), spec);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_TRUE(r->law_done) << motion::FormatStop(r->stop);
  EXPECT_TRUE(r->pins_seated);
  EXPECT_LE(r->peak_lateral_n, 40.0);
  EXPECT_LE(r->peak_torque_nm, 4.0);
  EXPECT_LE(r->peak_push_n, spec.params.insertion_force_n + 10.0);
  EXPECT_LT(r->time_s, 10.0);
}

}  // namespace
}  // namespace visforce::sim
