// The Insert law stepped by hand against a prescribed contact wrench (pure:
// libs/motion against the KR210 model, no physics): how it starts when the
// approach's stop left the pins loaded, and how fast it takes the shanks.
// The Monte-Carlo on the twin is sim/insertion_monte_carlo_test.cc.
#include "libs/motion/insert.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <functional>
#include <memory>
#include <vector>

#include "libs/motion/law_test_cell.h"

namespace visforce::motion {
namespace {

class InsertReleaseTest : public ::testing::Test {
 protected:
  InsertReleaseTest() {
    params_.seat_depth_m = 0.02;
    params_.payload.mass_kg = 0;  // the reading is the contact wrench
  }

  // The sensor reading that ContactWrenchInTool turns into `tool` (no
  // payload, no bias).
  geometry::Wrench SensorReading(const geometry::Wrench& tool) const {
    const Eigen::Isometry3d X_tool_sensor =
        cell_.X_flange_tool.inverse() * cell_.X_flange_sensor;
    const Eigen::Matrix3d R = X_tool_sensor.linear();
    geometry::Wrench s;
    s.force = R.transpose() * tool.force;
    s.torque = R.transpose() *
               (tool.torque - X_tool_sensor.translation().cross(tool.force));
    return s;
  }

  // Steps the law until it ends or `cycles` pass; `load(cycle, depth)` is
  // the contact wrench in "tool" (depth: the law's own, along the start's
  // tool z). Returns the last step.
  LawStep Run(MotionLaw& law, int cycles,
              const std::function<geometry::Wrench(int, double)>& load) {
    return testing::StepOpenLoop(
        law, cell_, kin_, cycles, &commanded_, &law_cycles_,
        [&](int i, CycleInputs& in) {
          in.wrench->age_s = 0.001;
          in.wrench->F_sensor = SensorReading(load(i, depth_));
        },
        [&](const LawStep& out) {
          if (!out.has_record) return;
          depth_ = out.record.depth_m;
          min_depth_ = std::min(min_depth_, depth_);
          vz_ = out.record.V_tool[2];
          trace_.push_back({depth_, vz_, out.record.W_tool[0]});
        });
  }

  // A law prepared from the scenario's start, the trace cleared: one of
  // several runs in a test (nullptr, failing the test, if refused).
  std::unique_ptr<MotionLaw> FreshLaw() {
    trace_.clear();
    depth_ = 0;
    commanded_ = testing::kInitialJoints;
    absl::StatusOr<std::unique_ptr<MotionLaw>> law =
        PrepareInsert(cell_, snapshot_, params_);
    EXPECT_TRUE(law.ok()) << law.status();
    return law.ok() ? *std::move(law) : nullptr;
  }

  CellModel cell_ = testing::ScenarioToolCell();
  kinematics::Kr210Kinematics kin_ = *kinematics::Kr210Kinematics::Create();
  ControlSnapshot snapshot_ = testing::IdleSnapshot();
  InsertParams params_;
  Joints commanded_ = testing::kInitialJoints;
  uint64_t law_cycles_ = 0;
  double depth_ = 0, min_depth_ = 0, vz_ = 0;
  struct Sample {
    double depth_m, vz_mps, wx_rad_s;
  };
  std::vector<Sample> trace_;  // each recorded cycle
  // `field` of the first recorded cycle at or past `depth_m` (-1: none).
  double TraceAt(double depth_m, double Sample::*field) const {
    for (const Sample& x : trace_) {
      if (x.depth_m >= depth_m) return x.*field;
    }
    return -1.0;
  }
};

// The demo's start on the real-time twin: the approach stopped at |F| 44 N
// with a pin's cone loaded sideways, 6.6 N·m at the insertion's first
// sample, still rising to 9.0 N·m over the next 12 ms (the servo's lag
// pressing on) while the insertion backed off. Under the abort limits at
// the start, the insertion used to take it as its own load and failed
// torque_limit 16 ms in.
geometry::Wrench DemoStartLoad(int cycle, double depth_m, double growth) {
  // Rises over the first four cycles, then falls with the retraction
  // (gone 0.3 mm back).
  const double rise = 1.0 + (growth - 1.0) * std::min(cycle, 4) / 4.0;
  const double held = std::clamp(1.0 + depth_m / 3e-4, 0.0, 1.0);
  const double k = cycle < 4 ? rise : growth * held;
  geometry::Wrench w;
  w.force = k * Eigen::Vector3d(-40.6, 4.7, -20.5);
  w.torque = k * Eigen::Vector3d(-2.98, -1.70, 5.50);
  return w;
}

TEST_F(InsertReleaseTest, ALoadedStartIsReleasedThenItInserts) {
  auto law = PrepareInsert(cell_, snapshot_, params_);
  ASSERT_TRUE(law.ok()) << law.status();
  // 9.0 / 6.6 N·m: above the 8 N·m abort limit, within 1.25 times it.
  LawStep out = Run(**law, 100, [](int c, double d) {
    return DemoStartLoad(c, d, 9.0 / 6.6);
  });
  EXPECT_EQ(out.result, MoveResult::kRunning)
      << FormatStop(out.stop);
  EXPECT_EQ((*law)->phase(), MotionPhase::kInserting);
  EXPECT_LT(min_depth_, -2e-4);  // it backed off first
  EXPECT_GT(min_depth_, -params_.backoff_m);
  EXPECT_GT(vz_, 0);  // and now advances again
}

// The demo's release on the real-time twin, as the insertion read it: the
// approach's stop left 48 N / 8.64 N·m, which rose to 11.16 N·m over the
// next 8 ms (the loop's delay and the servo's lag pressing on) and was gone
// within 44 ms of backing off. Past 1.2 times its start (10.37 N·m) that
// failed torque_limit at 8 ms; the growth limits apply from 30 ms on.
TEST_F(InsertReleaseTest, ARiseOverTheServosLagIsReleasedToo) {
  auto law = PrepareInsert(cell_, snapshot_, params_);
  ASSERT_TRUE(law.ok()) << law.status();
  LawStep out = Run(**law, 100, [](int c, double) {
    // The raw readings behind the 10 ms filter's 8.64, 10.33, 11.16, 10.54,
    // 8.89, 6.89 N·m, then gone.
    constexpr double k[] = {1.0, 1.68, 1.53, 1.04, 0.55, 0.22};
    geometry::Wrench w;
    if (c >= 6) return w;
    w.force = k[c] * Eigen::Vector3d(-42.3, 3.5, -22.6);
    w.torque = k[c] * Eigen::Vector3d(3.87, 4.69, -6.14);
    return w;
  });
  EXPECT_EQ(out.result, MoveResult::kRunning) << FormatStop(out.stop);
  EXPECT_EQ((*law)->phase(), MotionPhase::kInserting);
  EXPECT_LT(min_depth_, 0);  // it backed off first
  EXPECT_GT(min_depth_, -params_.backoff_m);
  EXPECT_GT(vz_, 0);  // and now advances again
}

TEST_F(InsertReleaseTest, ALoadThatKeepsGrowingFailsAndBacksOff) {
  auto law = PrepareInsert(cell_, snapshot_, params_);
  ASSERT_TRUE(law.ok()) << law.status();
  // 6.6 -> 11 N·m (past 1.25 x 8 N·m) and it stays, whatever the motion.
  LawStep out = Run(**law, 10, [](int c, double) {
    return DemoStartLoad(c, 0.0, 11.0 / 6.6);
  });
  EXPECT_EQ((*law)->phase(), MotionPhase::kBackingOff);
  EXPECT_EQ(out.stop.reason, StopReason::kTorqueLimit) << FormatStop(out.stop);
  EXPECT_NEAR(out.stop.limit, 1.25 * params_.abort_torque_nm, 1e-9);
}

// The speeds along the pins: the cones at max_speed_mps, the shanks (half
// the lead-in past the first touch, no side load) at shank_speed_mps, and
// once a hole has wedged there (a push above wedge_push_n without a side
// load) at wedge_speed_mps on down to the seat zone, even after the push
// has gone: let go at the shank speed a wedged hole wedged again within a
// cycle on the twin.
TEST_F(InsertReleaseTest, AWedgeOnTheShanksSlowsTheRestOfThem) {
  params_.seat_depth_m = 0.03;  // the seat zone from 24 mm
  auto law = PrepareInsert(cell_, snapshot_, params_);
  ASSERT_TRUE(law.ok()) << law.status();
  int wedge_from = -1;
  Run(**law, 100000, [&](int c, double d) {
    geometry::Wrench w;
    if (d < 2e-4) w.force = Eigen::Vector3d(4.0, 0, 0);  // on a cone
    // 12 N of push for 0.1 s once 8 mm deep (the lead-in's half: 5.5 mm).
    if (wedge_from < 0 && d >= 8e-3) wedge_from = c;
    if (wedge_from >= 0 && c < wedge_from + 25) {
      w.force = Eigen::Vector3d(0.5, 0, -12.0);
    }
    return w;
  });
  ASSERT_GE(wedge_from, 0) << "never reached 8 mm";
  auto speed_at = [&](double depth_m) {
    return TraceAt(depth_m, &Sample::vz_mps);
  };
  EXPECT_NEAR(speed_at(3e-3), params_.max_speed_mps, 1e-6);
  EXPECT_NEAR(speed_at(7e-3), params_.shank_speed_mps, 1e-6);
  EXPECT_NEAR(speed_at(12e-3), params_.wedge_speed_mps, 1e-6);
  EXPECT_NEAR(speed_at(20e-3), params_.wedge_speed_mps, 1e-6);
  EXPECT_LT(params_.wedge_speed_mps, params_.shank_speed_mps);
}

// With the pins known, a hole past half the lead-in takes the shank speed
// as soon as either pin is free of side load: one hole already on its shank
// while the other still rides its cone wedged there at the cone speed on the
// twin (20 N on one pin, 4.8 N·m). A side load on each pin is both holes on
// their cones: the cone speed.
TEST_F(InsertReleaseTest, OneHoleOffItsConeTakesTheShankSpeed) {
  params_.seat_depth_m = 0.03;
  params_.guide_pins_tool = {Eigen::Vector3d(-0.2, 0, 0),
                             Eigen::Vector3d(0.2, 0, 0)};
  // Across the pins' line for the first 12 mm: 4 N all at pin 0 (T_z =
  // x F_y), or 8 N, 4 N at each.
  auto speed_at_7mm = [&](double force_y, double torque_z) {
    std::unique_ptr<MotionLaw> law = FreshLaw();
    if (law == nullptr) return -1.0;
    Run(*law, 20000, [&](int, double d) {
      geometry::Wrench w;
      if (d < 12e-3) {
        w.force = Eigen::Vector3d(0, force_y, 0);
        w.torque = Eigen::Vector3d(0, 0, torque_z);
      }
      return w;
    });
    return TraceAt(7e-3, &Sample::vz_mps);
  };
  // The load throttles the cap: 1 - max(|F| / 30 N, |T| / 3 N·m).
  EXPECT_NEAR(speed_at_7mm(4.0, -0.8),
              params_.shank_speed_mps * (1 - 0.8 / 3.0), 1e-6);
  EXPECT_NEAR(speed_at_7mm(8.0, 0.0),
              params_.max_speed_mps * (1 - 8.0 / 30.0), 1e-6);
}

// A hole centred on its pin is first felt deep on its cone, so half the
// lead-in past that touch comes late: from 1 mm short of where the seat
// depth puts the shanks (seat_depth_m - shank_length_m) the bores are on
// them, whatever is felt. At the cone speed a bore tilted 1.2° to its pin
// wedged 2.4 mm onto its shank on the twin, 4.4 N·m (Monte-Carlo trial 312
// of 1000); at the shank speed 3.7 N·m.
TEST_F(InsertReleaseTest, TheSeatDepthSaysWhereTheShanksBegin) {
  params_.seat_depth_m = 0.02;  // the shanks 15 mm below it: from 5 mm
  // The axial speed 4.5 mm deep, riding a cone all the way (4 N of side
  // load, felt from the start).
  auto speed_at_4_5mm = [&](double shank_length_m) {
    params_.shank_length_m = shank_length_m;
    std::unique_ptr<MotionLaw> law = FreshLaw();
    if (law == nullptr) return -1.0;
    Run(*law, 20000, [&](int, double d) {
      geometry::Wrench w;
      if (d < 12e-3) w.force = Eigen::Vector3d(4.0, 0, 0);
      return w;
    });
    return TraceAt(4.5e-3, &Sample::vz_mps);
  };
  const double throttle = 1 - 4.0 / 30.0;
  EXPECT_NEAR(speed_at_4_5mm(0.015), params_.shank_speed_mps * throttle,
              1e-6);
  EXPECT_NEAR(TraceAt(3.9e-3, &Sample::vz_mps),
              params_.max_speed_mps * throttle, 1e-6);
  // Not known (0): the cone speed until the lead-in says otherwise.
  EXPECT_NEAR(speed_at_4_5mm(0), params_.max_speed_mps * throttle, 1e-6);
}

// A bore striking its cone: the twist couple rose 3.4 N·m in two cycles on
// the twin, and the 10 ms filter read under a third of it before the
// throttle stopped the axis. Short of half the lead-in past the first touch
// the unfiltered torque throttles the advance on the cycle it is read; past
// it (a hole on its shank, stick-slip) the filtered one alone.
TEST_F(InsertReleaseTest, ABoresStrikeOnTheConesThrottlesAtOnce) {
  params_.seat_depth_m = 0.03;
  // The axial speed on the cycle a 2.4 N·m twist appears at `at_m` (4 N of
  // side load from the start: riding a cone, felt at depth 0).
  auto speed_at_strike = [&](double at_m) {
    std::unique_ptr<MotionLaw> law = FreshLaw();
    if (law == nullptr) return -1.0;
    Run(*law, 20000, [&](int, double d) {
      geometry::Wrench w;
      if (d < 12e-3) w.force = Eigen::Vector3d(4.0, 0, 0);
      if (d >= at_m && d < 12e-3) w.torque = Eigen::Vector3d(0, 0, 2.4);
      return w;
    });
    for (size_t i = 0; i + 1 < trace_.size(); ++i) {
      if (trace_[i].depth_m >= at_m) return trace_[i + 1].vz_mps;
    }
    return -1.0;
  };
  const double riding = params_.max_speed_mps * (1 - 4.0 / 30.0);
  const double early = speed_at_strike(2e-3);
  EXPECT_NEAR(TraceAt(1e-3, &Sample::vz_mps), riding, 1e-6);
  EXPECT_NEAR(early, params_.max_speed_mps * (1 - 2.4 / 3.0), 1e-6);
  // 7 mm: past half the lead-in (5.5 mm), the filter's first step of it.
  const double alpha = 0.004 / (params_.wrench_filter_s + 0.004);
  EXPECT_NEAR(speed_at_strike(7e-3),
              params_.max_speed_mps * (1 - alpha * 2.4 / 3.0), 1e-6);
}

// A side load above half the push tilts the face at the cone's gain while
// a hole may be riding its cone, and at the face's once on the shanks: a
// bore wedged there is as stiff as the face, and the cone's gain drove it
// along its pin on the twin (0.2 mm/s at the pins, 4.5 N·m).
TEST_F(InsertReleaseTest, OnTheShanksTheTiltTurnsAtTheFacesGain) {
  params_.seat_depth_m = 0.03;
  auto law = PrepareInsert(cell_, snapshot_, params_);
  ASSERT_TRUE(law.ok()) << law.status();
  // 2 N across and 1 N of push (under follow_force_n: no cone's lead, no
  // pivot), 0.6 N·m of tilt torque about x, for the first 12 mm.
  Run(**law, 100000, [&](int, double d) {
    geometry::Wrench w;
    if (d < 12e-3) {
      w.force = Eigen::Vector3d(2.0, 0, -1.0);
      w.torque = Eigen::Vector3d(0.6, 0, 0);
    }
    return w;
  });
  auto tilt_rate_at = [&](double depth_m) {
    return TraceAt(depth_m, &Sample::wx_rad_s);
  };
  EXPECT_NEAR(tilt_rate_at(3e-3), params_.cone_tilt_gain_rad_s_per_nm * 0.6,
              1e-6);
  EXPECT_NEAR(tilt_rate_at(8e-3), params_.tilt_gain_rad_s_per_nm * 0.6, 1e-6);
}

// A face down on one corner, 0.17 m from the axis, with the push there: the
// law turns about that corner to bring the far side down at the seat speed,
// which moves the axis on by only the corner's share of it (with the push
// held at 8.5 N, 8.5 um in the 0.2 s dwell at 0.12 mm/s: under
// seat_progress_m, and without the turn counted it seated 1.7 s after the
// touch). On the real-time twin such a face passed for seated, 0.3 mm up
// at the far pin. Not seated while it turns; seated once the push comes to
// the middle (the face flat).
TEST_F(InsertReleaseTest, AFaceTurningAboutACornerIsNotSeated) {
  params_.seat_depth_m = 0.005;  // earliest seat 3 mm
  params_.guide_pins_tool.clear();
  auto law = PrepareInsert(cell_, snapshot_, params_);
  ASSERT_TRUE(law.ok()) << law.status();
  const double face_at = 0.0035, stiffness = 2e5;  // N/m
  const int on_corner = 2500;  // cycles: 10 s
  int touched = -1;
  double turn_x = 0;  // the face's turn about x since the start, rad
  double lift = 0;
  const LawStep last = Run(**law, 20000, [&](int i, double d) {
    if (!trace_.empty()) turn_x += trace_.back().wx_rad_s * 0.004;  // 4 ms
    geometry::Wrench w;
    const bool on_it = touched < 0 || i - touched < on_corner;
    const double r = on_it ? 0.17 : 0.0;
    // The corner's travel at (0, r): the axis's plus the turn's there; the
    // face, once flat, is pressed at the axis from where the corner was.
    if (on_it) lift = r * turn_x;
    const double corner = d + lift;
    if (corner < face_at) return w;
    if (touched < 0) touched = i;
    const double push = stiffness * (corner - face_at);
    w.force = Eigen::Vector3d(0, 0, -push);  // on the load, along -z
    w.torque = Eigen::Vector3d(-r * push, 0, 0);  // (0, r, 0) x force
    return w;
  });
  ASSERT_GE(touched, 0) << "never reached the face";
  // Never seated on the corner, where it turned; seated once flat.
  ASSERT_GE(static_cast<int>(trace_.size()), touched + on_corner)
      << "seated on the corner";
  double turned = 0;
  for (int i = touched; i < touched + on_corner; ++i) {
    turned = std::max(turned, std::abs(trace_[i].wx_rad_s));
  }
  EXPECT_GT(turned, 1e-4);
  EXPECT_EQ(last.result, MoveResult::kDone);
  EXPECT_TRUE(last.record.phase == MotionPhase::kSeated);
  EXPECT_LE(static_cast<int>(trace_.size()), touched + on_corner + 500)
      << "not seated within 2 s of the face lying flat";
  std::printf("touched at cycle %d, seated at %zu, turned up to %.2e rad/s\n",
              touched, trace_.size(), turned);
}

}  // namespace
}  // namespace visforce::motion
