// The probe procedures of visforce-metrology — CalibrateProbe's recording
// (PivotRecorder) and solve (libs/calibration SolvePivot), MeasurePoint's
// dwell and estimate (PointMeasurement, with the tip's uncertainty from the
// pivot) — on the twin's own tracker model (sim/devices/tracker.h) and
// operator (sim/probe_motion.h), frame by frame with no clock, over many
// seeds. tests/metrology_twin_test.cc runs one seed of the same through the
// processes. The figures are printed for the report.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "libs/calibration/pivot.h"
#include "libs/geometry/proto_conversions.h"
#include "libs/metrology/pivot_coverage.h"
#include "libs/metrology/point_measurement.h"
#include "sim/devices/fake_cell_truth.h"
#include "sim/devices/tracker.h"
#include "sim/physics/cell_physics.h"
#include "sim/probe_motion.h"
#include "sim/scenario_loader.h"

namespace visforce::metrology {
namespace {

constexpr double kMm = 1e-3;
constexpr double kDeg = M_PI / 180;
constexpr double kTremorM = 0.02e-3;
constexpr int kHolesPerSet = 8;  // the paper's 8 + 8 (Table 1)

double Median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0 : v[v.size() / 2];
}

// The twin without physics stepping: the robot holds still, the tracker
// model sees the ee_body where the physics put it and the probe where the
// operator holds it.
class Twin {
 public:
  explicit Twin(uint64_t seed) {
    auto s = sim::LoadScenarioFile(VISFORCE_SOURCE_DIR
                                   "/sim/scenarios/paper_default.textproto");
    EXPECT_TRUE(s.ok()) << s.status();
    scenario_ = *s;
    scenario_.set_seed(seed);
    auto physics = sim::CellPhysics::Create(scenario_);
    EXPECT_TRUE(physics.ok()) << physics.status();
    physics_ = *std::move(physics);
    auto tracker = sim::devices::Tracker::FromScenario(scenario_);
    EXPECT_TRUE(tracker.ok()) << tracker.status();
    tracker_ = std::make_unique<sim::devices::Tracker>(*std::move(tracker));
    X_world_eebody_ = *physics_->X_world("ee_body");
    truth_.set_pose("ee_body", X_world_eebody_);
    p_tip_ = *geometry::FromProto(scenario_.probe().p_probebody_tip(), "tip");
    for (const auto& m : scenario_.probe().markers().markers()) {
      markers_.push_back(*geometry::FromProto(m, "marker"));
    }
    depth_ = geometry::FromProto(scenario_.tracker().depth_axis_world(), "d")
                 ->normalized();
  }

  // One tracker frame with the probe at X (true pose): the streamed
  // samples, ee_body first as tracking sends them.
  std::vector<BodyPose> Frame(const Eigen::Isometry3d& X_world_probebody) {
    t_s_ += 1 / tracker_->frame_rate_hz();
    truth_.set_time_s(t_s_);
    truth_.set_pose("probe_body", X_world_probebody);
    const sim::devices::TrackerFrame f = tracker_->Measure(truth_);
    std::vector<BodyPose> out;
    for (const auto& b : f.bodies) {
      BodyPose p;
      p.body = b.name;
      p.frame = f.frame_number;
      p.time_s = t_s_;
      p.valid = b.tracking_valid;
      p.X_world_body = b.X_world_body;
      out.push_back(p);
    }
    std::sort(out.begin(), out.end(),
              [](const BodyPose& a, const BodyPose& b) { return a.body < b.body; });
    return out;
  }

  // The operator's hold of `hole` ("mount/hole_03"), as PlaceProbe.
  Eigen::Matrix3d Hold(const std::string& hole, const sim::HoleTruth& h) {
    std::mt19937 rng(sim::HoldSeed(scenario_.seed(), hole));
    return sim::HoldOrientation(markers_, p_tip_, h.axis_world, depth_, rng);
  }

  // What characterising the twin's tracker shows (its scenario): the
  // frame-to-frame correlation and the bias field's spread, the latter as
  // a covariance in world (depth_rms along the depth axis, lateral_rms
  // across).
  NoiseCorrelation correlation() const {
    return {scenario_.tracker().correlated_fraction(),
            scenario_.tracker().correlation_time_s()};
  }
  double frame_dt_s() const { return 1 / tracker_->frame_rate_hz(); }
  Eigen::Matrix3d systematic_covariance_world() const {
    const double depth = scenario_.tracker().bias().depth_rms_m();
    const double lateral = scenario_.tracker().bias().lateral_rms_m();
    return lateral * lateral * Eigen::Matrix3d::Identity() +
           (depth * depth - lateral * lateral) * depth_ * depth_.transpose();
  }

  double t_s() const { return t_s_; }
  const Eigen::Vector3d& p_tip() const { return p_tip_; }
  const Eigen::Vector3d& depth() const { return depth_; }
  const Eigen::Isometry3d& X_world_eebody() const { return X_world_eebody_; }
  const sim::Scenario& scenario() const { return scenario_; }
  sim::CellPhysics& physics() { return *physics_; }

 private:
  sim::Scenario scenario_;
  std::unique_ptr<sim::CellPhysics> physics_;
  std::unique_ptr<sim::devices::Tracker> tracker_;
  sim::devices::FakeCellTruth truth_;
  Eigen::Isometry3d X_world_eebody_;
  Eigen::Vector3d p_tip_, depth_;
  std::vector<Eigen::Vector3d> markers_;
  double t_s_ = 0;
};

struct PivotRun {
  calibration::PivotResult ls, difference;
  Eigen::Matrix3d tip_covariance;
  double seconds = 0;
  int poses = 0;
};

// CalibrateProbe's path: PlaceProbe in a divot, PivotProbe about it (30 deg,
// 4 s), record until the coverage and the predicted tip precision (for the
// tracker's correlated noise) are enough or kPivotLimitS, solve.
constexpr double kPivotLimitS = 90;
PivotRun Pivot(Twin& twin) {
  const auto holes = twin.physics().MountHolesWorld();
  const sim::HoleTruth& divot = holes[8];  // hole_09, off the 8 measured
  const Eigen::Matrix3d R_hold = twin.Hold("mount/" + divot.name, divot);
  const sim::PivotCone cone(twin.p_tip(), divot.p_world,
                            R_hold * -twin.p_tip(), 30 * kDeg, 4.0, twin.t_s());
  PivotCoverageOptions coverage;
  const double variance_factor =
      LongRunVarianceFactor(twin.correlation(), twin.frame_dt_s());
  coverage.variance_factor = variance_factor;
  PivotRecorder recorder("probe_body", coverage);
  const double start = twin.t_s();
  bool enough = false;
  while (!enough && twin.t_s() - start < kPivotLimitS) {
    for (const BodyPose& p : twin.Frame(cone.At(twin.t_s()))) {
      enough = recorder.Add(p);
    }
  }
  EXPECT_TRUE(recorder.Check().ok()) << recorder.Check();
  PivotRun run;
  run.seconds = twin.t_s() - start;
  run.poses = static_cast<int>(recorder.poses().size());
  calibration::PivotOptions options;
  options.trim_median_factor = 5;
  auto ls = calibration::SolvePivotLeastSquares(recorder.poses(), options);
  // The paper's formulation on the poses CalibrateProbe gives it.
  auto diff = calibration::SolvePivotDifference(
      ThinForDifferences(recorder.poses(), 10 * kDeg), options);
  EXPECT_TRUE(ls.ok()) << ls.status();
  EXPECT_TRUE(diff.ok()) << diff.status();
  if (!ls.ok() || !diff.ok()) return run;
  run.ls = *ls;
  run.difference = *diff;
  std::vector<Eigen::Isometry3d> used;
  for (size_t i = 0, d = 0; i < recorder.poses().size(); ++i) {
    if (d < ls->dropped_indices.size() && ls->dropped_indices[d] == static_cast<int>(i)) {
      ++d;
      continue;
    }
    used.push_back(recorder.poses()[i]);
  }
  run.tip_covariance =
      PivotTipCovariance(used, ls->p_probebody_tip, ls->p_world_pivot,
                         LongRunVarianceFactor(twin.correlation(),
                                               twin.frame_dt_s() *
                                                   recorder.stride()));
  return run;
}

struct HoleRun {
  std::string name;
  Eigen::Vector3d error_world;  // measured - truth
  Eigen::Matrix3d covariance_world;
  bool within_3_sigma = false;
  double elapsed_s = 0;
};

// MeasurePoint of one hole: PlaceProbe(hole, tremor), dwell, estimate.
// Workpiece holes are taken relative to ee_body, as the service is asked
// to; the error is judged in that frame and reported in world.
HoleRun Measure(Twin& twin, const ProbeTipModel& tip, const std::string& set,
                const sim::HoleTruth& hole, bool relative) {
  const std::string name = set + "/" + hole.name;
  const Eigen::Matrix3d R = twin.Hold(name, hole);
  sim::HandTremor hand(kTremorM, sim::HoldSeed(twin.scenario().seed(), name) + 1);
  PointMeasurementOptions options;
  options.noise_correlation = twin.correlation();
  options.systematic_covariance_world = twin.systematic_covariance_world();
  PointMeasurement m(tip, relative ? "ee_body" : "", options);
  bool done = false;
  while (!done) {
    Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
    X.linear() = R;
    X.translation() = hole.p_world + hand.At(twin.t_s()) - R * twin.p_tip();
    for (const BodyPose& p : twin.Frame(X)) {
      absl::StatusOr<bool> r = m.Add(p);
      EXPECT_TRUE(r.ok()) << r.status();
      if (!r.ok()) return {};
      done = done || *r;
    }
  }
  const MeasuredTip r = m.Result();
  HoleRun out;
  out.name = name;
  out.elapsed_s = r.elapsed_s;
  Eigen::Vector3d e;
  Eigen::Matrix3d cov;
  if (relative) {
    const Eigen::Isometry3d& X_we = twin.X_world_eebody();
    e = r.body->position - X_we.inverse() * hole.p_world;
    cov = r.body->covariance;
    out.error_world = X_we.linear() * e;
    out.covariance_world = X_we.linear() * cov * X_we.linear().transpose();
  } else {
    e = r.world.position - hole.p_world;
    cov = r.world.covariance;
    out.error_world = e;
    out.covariance_world = cov;
  }
  out.within_3_sigma = true;
  for (int axis = 0; axis < 3; ++axis) {
    out.within_3_sigma &= std::abs(e[axis]) <= 3 * std::sqrt(cov(axis, axis));
  }
  return out;
}

TEST(ProbeAccuracyOnTheTwinTest, TipCalibrationAndHolesOverSeeds) {
  const int seeds = 12;
  std::vector<double> tip_errors, tip_errors_difference;
  int points = 0, covered = 0;
  double depth_sq = 0, lateral_sq = 0, elapsed = 0;
  double depth_var = 0, lateral_var = 0;  // reported
  std::printf(
      "seed  pivot s  poses | LS: tip err  rms3d  mean |e|  rms x/y/z (mm) | "
      "difference: tip err  rms3d | holes within 3 sigma\n");
  for (uint64_t seed = 1; seed <= seeds; ++seed) {
    Twin twin(20181026 + seed);
    const PivotRun pivot = Pivot(twin);
    const double tip_error = (pivot.ls.p_probebody_tip - twin.p_tip()).norm();
    tip_errors.push_back(tip_error);
    tip_errors_difference.push_back(
        (pivot.difference.p_probebody_tip - twin.p_tip()).norm());
    const ProbeTipModel tip{"probe_tip", "probe_body", pivot.ls.p_probebody_tip,
                            pivot.tip_covariance};
    int seed_covered = 0;
    const auto wp = twin.physics().WorkpieceHolesWorld();
    const auto mount = twin.physics().MountHolesWorld();
    for (int i = 0; i < kHolesPerSet; ++i) {
      for (const HoleRun& h : {Measure(twin, tip, "workpiece", wp[i], true),
                               Measure(twin, tip, "mount", mount[i], false)}) {
        ++points;
        seed_covered += h.within_3_sigma;
        const double along = h.error_world.dot(twin.depth());
        depth_sq += along * along;
        lateral_sq += (h.error_world - along * twin.depth()).squaredNorm() / 2;
        const double var_along = twin.depth().dot(h.covariance_world * twin.depth());
        depth_var += var_along;
        lateral_var += (h.covariance_world.trace() - var_along) / 2;
        elapsed += h.elapsed_s;
        if (!h.within_3_sigma) {
          const Eigen::Vector3d sigma =
              h.covariance_world.diagonal().cwiseSqrt();
          std::printf(
              "  outside 3 sigma: seed %d %s error (%.3f %.3f %.3f) mm, "
              "sigma (%.3f %.3f %.3f) mm\n",
              static_cast<int>(seed), h.name.c_str(), h.error_world.x() / kMm,
              h.error_world.y() / kMm, h.error_world.z() / kMm,
              sigma.x() / kMm, sigma.y() / kMm, sigma.z() / kMm);
        }
      }
    }
    covered += seed_covered;
    std::printf(
        "%4d  %6.2f  %5d | %6.3f  %6.3f  %6.3f  %5.3f/%5.3f/%5.3f | %6.3f  "
        "%6.3f | %d/16\n",
        static_cast<int>(seed), pivot.seconds, pivot.poses, tip_error / kMm,
        pivot.ls.rms_3d_m / kMm, pivot.ls.mean_distance_m / kMm,
        pivot.ls.rms_x_m / kMm, pivot.ls.rms_y_m / kMm, pivot.ls.rms_z_m / kMm,
        tip_errors_difference.back() / kMm, pivot.difference.rms_3d_m / kMm,
        seed_covered);
  }
  const double depth_rms = std::sqrt(depth_sq / points);
  const double lateral_rms = std::sqrt(lateral_sq / points);
  std::printf(
      "median tip error: LS %.3f mm, paper's difference %.3f mm (max LS %.3f)\n"
      "holes within 3 sigma: %d of %d (%.1f%%); error rms along depth %.3f mm, "
      "across %.3f mm per axis (reported sigma %.3f and %.3f); mean dwell "
      "%.2f s\n",
      Median(tip_errors) / kMm, Median(tip_errors_difference) / kMm,
      *std::max_element(tip_errors.begin(), tip_errors.end()) / kMm, covered,
      points, 100.0 * covered / points, depth_rms / kMm, lateral_rms / kMm,
      std::sqrt(depth_var / points) / kMm, std::sqrt(lateral_var / points) / kMm,
      elapsed / points);
  EXPECT_LE(Median(tip_errors), 0.1 * kMm);
  // ">= 99% within 3 sigma" of 192 points: a sigma exactly right misses
  // ~1.5 (0.27% per axis, 3 axes), and a 99% coverage misses 1.9 on
  // average; 6 or more misses would happen 1.3% of the time at 99%, so
  // they reject it (binomial, n = 192, p = 0.01).
  EXPECT_LE(points - covered, 5);
  EXPECT_EQ(points, 192);
  // Per axis the depth axis carries the larger error, as in the paper's
  // Table 3 — but here only by ~1.2x: the tracker's bias is 3x larger
  // along depth, but with the tree facing the cameras single frames
  // scatter mostly across the depth axis (the depth noise tilts the tree,
  // and the 0.15 m shaft turns the tilt into a sideways tip error). The
  // paper's 2.9 vs 0.8 mm is a larger systematic error than the twin's.
  EXPECT_GT(depth_rms, lateral_rms);
}

}  // namespace
}  // namespace visforce::metrology
