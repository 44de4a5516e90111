#include "sim/approach_trial.h"

#include <algorithm>
#include <cmath>
#include <memory>
#include <random>
#include <utility>

#include "absl/strings/str_cat.h"
#include "libs/geometry/rotation.h"
#include "sim/physics/model_xml.h"
#include "sim/scenario_loader.h"

namespace visforce::sim {
namespace {

// X · a seeded error: a translation of `m` and a rotation of `rad` about
// random directions.
Eigen::Isometry3d Perturbed(const Eigen::Isometry3d& X, double m, double rad,
                            std::mt19937_64& rng) {
  std::normal_distribution<double> n(0, 1);
  const auto direction = [&] {
    Eigen::Vector3d d(n(rng), n(rng), n(rng));
    return Eigen::Vector3d(d.normalized());
  };
  Eigen::Isometry3d e = Eigen::Isometry3d::Identity();
  e.translation() = m * direction();
  e.linear() = geometry::ExpSO3(rad * direction());
  return X * e;
}

double WorstPinError(const CellPhysics& physics) {
  double worst = 0;
  for (const PinState& pin : physics.PinStates()) {
    worst = std::max(worst, pin.lateral_offset_m);
  }
  return worst;
}

}  // namespace

absl::StatusOr<ApproachTrialResult> RunApproachTrial(
    const Scenario& scenario_in, const ApproachTrialSpec& spec) {
  absl::StatusOr<std::unique_ptr<LockstepMotion>> created =
      LockstepMotion::CreateForTrial(scenario_in, spec.seed);
  if (!created.ok()) return created.status();
  LockstepMotion& lm = **created;
  const Scenario& scenario = lm.scenario();

  absl::StatusOr<SeatedPose> seated = ComputeSeatedPose(scenario);
  if (!seated.ok()) return seated.status();
  absl::StatusOr<ScenarioFrames> frames = GetFrames(scenario);
  if (!frames.ok()) return frames.status();
  const double pin_height = lm.physics().model_info().max_pin_height_m();
  // The seated workpiece frame's z points into the mount.
  Eigen::Isometry3d standoff = Eigen::Isometry3d::Identity();
  standoff.translation().z() =
      -(pin_height + spec.start_clearance_m + spec.standoff_m);
  if (absl::Status s =
          lm.MoveTrueWorkpieceTo(seated->X_mount_workpiece * standoff, 0.1);
      !s.ok()) {
    return s;
  }
  lm.StepFor(0.2);  // settle

  // What the services would give the law.
  std::mt19937_64 rng(scenario.seed() ^ 0x48616e64457965ULL);
  const Eigen::Isometry3d X_world_base_est =
      Perturbed(frames->X_world_base, spec.hand_eye_error_m,
                spec.hand_eye_error_rad, rng);
  const Eigen::Isometry3d X_tool_eebody_est =
      Perturbed(frames->X_tool_eebody, spec.hand_eye_error_m,
                spec.hand_eye_error_rad, rng);
  const Eigen::Isometry3d X_world_tool_seated =
      frames->X_world_mount * seated->X_mount_workpiece *
      lm.cell().errors().X_tool_workpiece.inverse();
  motion::ApproachParams params = spec.params;
  params.X_base_tool_target = X_world_base_est.inverse() * X_world_tool_seated;
  params.X_world_base = X_world_base_est;
  params.X_tool_eebody = X_tool_eebody_est;
  params.payload = LockstepMotion::PayloadFromScenario(scenario);
  params.closed_loop = spec.closed_loop;

  absl::StatusOr<std::unique_ptr<motion::MotionLaw>> law =
      motion::PrepareApproach(lm.control().cell(), lm.control().snapshot(),
                              params);
  if (!law.ok()) return law.status();
  ApproachTrialResult result;
  result.start_pin_error_m = WorstPinError(lm.physics());
  lm.ClearRecords();
  const double t0 = lm.cell().time_s();
  // The sensor's reading at rest (gravity and bias): what it reads beyond
  // that is contact (and the small inertia of the approach's accelerations).
  const Eigen::Vector3d F_sensor_rest =
      lm.last_inputs().wrench.has_value()
          ? lm.last_inputs().wrench->F_sensor.force
          : Eigen::Vector3d::Zero();
  int64_t cycle = 0;
  lm.SetObserver([&](LockstepMotion& m) {
    ++cycle;
    const double f = m.cycle_contact_mean().force.norm();
    result.peak_force_n = std::max(result.peak_force_n, f);
    if (result.force_crossed_cycle < 0 && f > params.contact_force_n) {
      result.force_crossed_cycle = cycle;
    }
    const double fs =
        m.last_inputs().wrench.has_value()
            ? (m.last_inputs().wrench->F_sensor.force - F_sensor_rest).norm()
            : 0.0;
    if (result.sensor_crossed_cycle < 0 && fs > params.contact_force_n) {
      result.sensor_crossed_cycle = cycle;
    }
    if (spec.observer) spec.observer(m, m.cell().time_s() - t0);
  });
  if (lm.Start(*std::move(law)) == 0) {
    return absl::FailedPreconditionError(
        absl::StrCat("the approach was refused at start: ",
                     motion::StartRefusalName(
                         lm.control().snapshot().last_command.refusal)));
  }
  lm.RunUntilEnded(spec.max_s);
  lm.SetObserver(nullptr);
  result.move = lm.control().snapshot().move;
  result.time_s = lm.cell().time_s() - t0;
  result.end_cycle = static_cast<int64_t>(result.move.cycles);
  result.end_pin_error_m = WorstPinError(lm.physics());
  absl::StatusOr<Eigen::Isometry3d> end = lm.physics().X_world("tool");
  if (!end.ok()) return end.status();
  const geometry::Joints commanded = lm.control().snapshot().commanded;
  lm.StepFor(0.3);
  for (int i = 0; i < geometry::kNumJoints; ++i) {
    result.setpoint_moved_rad =
        std::max(result.setpoint_moved_rad,
                 std::abs(lm.control().snapshot().commanded[i] - commanded[i]));
  }
  absl::StatusOr<Eigen::Isometry3d> later = lm.physics().X_world("tool");
  if (!later.ok()) return later.status();
  result.coast_m = (later->translation() - end->translation()).norm();
  if (spec.then_insert.has_value() &&
      result.move.result == motion::MoveResult::kDone) {
    InsertionTrialSpec insert = *spec.then_insert;
    insert.seed = scenario.seed();
    absl::StatusOr<InsertionTrialResult> inserted =
        InsertFromHere(lm, *seated, insert);
    if (!inserted.ok()) return inserted.status();
    result.insertion = *inserted;
  }
  return result;
}

}  // namespace visforce::sim
