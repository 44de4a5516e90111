#include "sim/insertion_trial.h"

#include <algorithm>
#include <cmath>
#include <memory>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "libs/geometry/proto_conversions.h"
#include "libs/kinematics/kr210.h"
#include "sim/lockstep_motion.h"
#include "sim/physics/model_xml.h"
#include "sim/scenario_loader.h"

namespace visforce::sim {
namespace {

// The workpiece holes that have a pin, in the workpiece frame.
std::vector<Eigen::Vector3d> PinnedHoles(const Scenario& scenario) {
  std::vector<Eigen::Vector3d> out;
  for (const Pin& pin : scenario.mount().pins()) {
    for (const Hole& h : scenario.workpiece().holes()) {
      if (h.name() != pin.hole()) continue;
      out.emplace_back(h.position().x(), h.position().y(), h.position().z());
    }
  }
  return out;
}

Eigen::Matrix3d Rotation(double rx, double ry, double rz) {
  return (Eigen::AngleAxisd(rz, Eigen::Vector3d::UnitZ()) *
          Eigen::AngleAxisd(ry, Eigen::Vector3d::UnitY()) *
          Eigen::AngleAxisd(rx, Eigen::Vector3d::UnitX()))
      .toRotationMatrix();
}

// Height above the mount face at which a hole `offset_m` off its pin's
// axis first touches the pin: its rim on the cone, or on the flat tip when
// it is beyond the lead-in. A hole that clears the shank touches nothing
// on the way down: the trial starts it at the pin's tip (starting lower,
// with the pins already in their holes, the setup's position-controlled
// moves rubbed them at 0.05 mm clearance: 0.4-2.5 kN).
double ContactHeight(const PinInfo& pin, double offset_m) {
  const double rim = pin.bore_radius_m - offset_m;  // nearest rim point
  if (rim >= pin.pin_radius_m) return pin.height_m;
  if (rim <= pin.tip_radius_m) return pin.height_m;
  return pin.shank_length_m + pin.lead_in_length_m *
                                  (pin.pin_radius_m - rim) /
                                  (pin.pin_radius_m - pin.tip_radius_m);
}

// The offset of the trial pose from the seat, in the seated workpiece
// frame (z into the mount), with the first hole rim `clearance` above the
// point of its pin it will touch.
Eigen::Isometry3d TrialOffset(const std::vector<PinInfo>& pins,
                              const InsertionTrialSpec& spec) {
  const Eigen::Matrix3d R = Rotation(spec.rx_rad, spec.ry_rad, spec.rz_rad);
  const Eigen::Vector3d t(spec.dx_m, spec.dy_m, 0);
  double h = 0;
  for (const PinInfo& pin : pins) {
    const Eigen::Vector3d moved = R * pin.p_workpiece + t;
    const double offset = std::hypot(moved.x() - pin.p_workpiece.x(),
                                     moved.y() - pin.p_workpiece.y());
    h = std::max(h, ContactHeight(pin, offset) + moved.z());
  }
  Eigen::Isometry3d out = Eigen::Isometry3d::Identity();
  out.translation() = t - Eigen::Vector3d(0, 0, h + spec.start_clearance_m);
  out.linear() = R;
  return out;
}

// Worst lateral offset of a pinned hole from its pin for `offset`.
double WorstPinOffset(const std::vector<Eigen::Vector3d>& holes,
                      const Eigen::Isometry3d& offset) {
  double worst = 0;
  for (const Eigen::Vector3d& p : holes) {
    const Eigen::Vector3d d = offset * p - p;  // seated frame
    worst = std::max(worst, std::hypot(d.x(), d.y()));
  }
  return worst;
}

}  // namespace

InsertionTrialSpec DrawInsertionTrial(const Scenario& scenario,
                                      std::mt19937_64& rng, double radius_m,
                                      double tilt_rad, double twist_rad) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  const std::vector<Eigen::Vector3d> holes = PinnedHoles(scenario);
  InsertionTrialSpec spec;
  spec.seed = rng();
  for (;;) {
    double x = 0, y = 0;
    do {
      x = u(rng);
      y = u(rng);
    } while (x * x + y * y > 1.0);
    spec.dx_m = x * radius_m;
    spec.dy_m = y * radius_m;
    spec.rx_rad = u(rng) * tilt_rad;
    spec.ry_rad = u(rng) * tilt_rad;
    spec.rz_rad = u(rng) * twist_rad;
    Eigen::Isometry3d offset = Eigen::Isometry3d::Identity();
    offset.translation() = Eigen::Vector3d(spec.dx_m, spec.dy_m, 0);
    offset.linear() = Rotation(spec.rx_rad, spec.ry_rad, spec.rz_rad);
    if (WorstPinOffset(holes, offset) <= radius_m) {
      return spec;
    }
  }
}

std::vector<InsertionTrialSpec> DrawInsertionTrials(const Scenario& scenario,
                                                    int n, uint64_t seed,
                                                    double radius_m,
                                                    double tilt_rad,
                                                    double twist_rad) {
  std::mt19937_64 rng(seed);
  std::vector<InsertionTrialSpec> specs;
  for (int i = 0; i < n; ++i) {
    specs.push_back(
        DrawInsertionTrial(scenario, rng, radius_m, tilt_rad, twist_rad));
  }
  return specs;
}

absl::StatusOr<std::vector<Eigen::Vector3d>> NominalGuidePinsInTool(
    const Scenario& scenario) {
  absl::StatusOr<Eigen::Isometry3d> X_tool_workpiece = geometry::FromProto(
      scenario.workpiece().x_tool_workpiece(), "workpiece.X_tool_workpiece",
      "tool", "workpiece");
  if (!X_tool_workpiece.ok()) return X_tool_workpiece.status();
  std::vector<Eigen::Vector3d> pins;
  for (const Pin& pin : scenario.mount().pins()) {
    const Hole* hole = nullptr;
    for (const Hole& h : scenario.workpiece().holes()) {
      if (h.name() == pin.hole()) hole = &h;
    }
    if (hole == nullptr) {
      return absl::InvalidArgumentError(absl::StrCat(
          "pin hole ", pin.hole(), " is not a workpiece hole"));
    }
    absl::StatusOr<Eigen::Vector3d> p =
        geometry::FromProto(hole->position(), pin.hole());
    if (!p.ok()) return p.status();
    pins.push_back(*X_tool_workpiece * *p);
  }
  return pins;
}

namespace {

// InsertionTrialResult::seat_cop_*: the law's own wrench over its seat
// dwell.
void SeatCentreOfPressure(const std::vector<motion::MotionRecord>& records,
                          double cycle_s, const motion::InsertParams& params,
                          InsertionTrialResult* result) {
  const size_t n =
      std::min(records.size(), static_cast<size_t>(std::lround(
                                   params.seat_dwell_s / cycle_s)));
  if (n == 0) return;
  Eigen::Vector3d F = Eigen::Vector3d::Zero(), T = Eigen::Vector3d::Zero();
  for (size_t i = records.size() - n; i < records.size(); ++i) {
    F += motion::ToVector3d(records[i].F_tool);
    T += motion::ToVector3d(records[i].T_tool);
  }
  const double push = -F.z() / n;
  if (push <= 0) return;
  const Eigen::Vector2d cop = Eigen::Vector2d(T.y(), -T.x()) / (n * push);
  result->seat_cop_radius_m = cop.norm();
  for (const Eigen::Vector3d& pin : params.guide_pins_tool) {
    const double d = (cop - pin.head<2>()).norm();
    if (result->seat_cop_to_pin_m < 0 || d < result->seat_cop_to_pin_m) {
      result->seat_cop_to_pin_m = d;
    }
  }
}

}  // namespace

absl::StatusOr<InsertionTrialResult> RunInsertionTrial(
    const Scenario& scenario_in, const InsertionTrialSpec& spec) {
  absl::StatusOr<std::unique_ptr<LockstepMotion>> created =
      LockstepMotion::CreateForTrial(scenario_in, spec.seed);
  if (!created.ok()) return created.status();
  LockstepMotion& lm = **created;
  const Scenario& scenario = lm.scenario();

  absl::StatusOr<SeatedPose> seated = ComputeSeatedPose(scenario);
  if (!seated.ok()) return seated.status();
  const Eigen::Isometry3d offset =
      TrialOffset(lm.physics().model_info().pins, spec);
  // A joint move from the scenario's start curves by millimetres near its
  // end (one to 10 mm before the start touched a rim: 2.5 kN, stopped by
  // motion's collision guard): a joint move to a stand-off with the pin
  // tips 50 mm out of the holes, then a straight tool line (MoveLinear,
  // 10 mm/s).
  const double pin_height = lm.physics().model_info().max_pin_height_m();
  Eigen::Isometry3d standoff = offset;
  standoff.translation().z() =
      std::min(offset.translation().z() - 0.010, -pin_height - 0.050);
  if (absl::Status s =
          lm.MoveTrueWorkpieceTo(seated->X_mount_workpiece * standoff, 0.05);
      !s.ok()) {
    return s;
  }
  if (absl::Status s = lm.MoveTrueWorkpieceLinearTo(
          seated->X_mount_workpiece * offset, 0.010);
      !s.ok()) {
    return s;
  }
  lm.StepFor(0.1);  // settle
  // A bore tilted to its pin may already rest on the cone there (the rim
  // height above is the nearest rim point's; the bore's wall may meet the
  // cone first): lift it along the mount normal, 0.1 mm at a time, until
  // nothing touches, so the law starts at contact height, unloaded (one in
  // fifty started on a cone at 14 N and 4.7 N·m).
  Eigen::Isometry3d start = offset;
  for (int lift = 0; lift < 20 && !lm.physics().Contacts().empty(); ++lift) {
    start.translation().z() -= 1e-4;
    if (absl::Status s = lm.MoveTrueWorkpieceLinearTo(
            seated->X_mount_workpiece * start, 0.010);
        !s.ok()) {
      return s;
    }
    lm.StepFor(0.1);
  }
  return InsertFromHere(lm, *seated, spec);
}

absl::StatusOr<InsertionTrialResult> InsertFromHere(
    LockstepMotion& lm, const SeatedPose& seated,
    const InsertionTrialSpec& spec) {
  const Scenario& scenario = lm.scenario();
  InsertionTrialResult result;
  for (const PinState& pin : lm.physics().PinStates()) {
    result.start_pin_offset_m =
        std::max(result.start_pin_offset_m, pin.lateral_offset_m);
  }
  // The seat depth the job gives Insert (coordinator ComputeInsertSetup):
  // its target against the robot's own FK at contact. The job's target
  // comes from the probed workpiece and mount holes, so it knows the grasp;
  // its error is the registration's. Modelled here as the true seat, as
  // the controller's FK will read it (ToolPoseReadForTrue: the grasp offset
  // and the robot's absolute error folded in), plus a seeded normal error
  // along the axis (seat_depth_sigma_m). The nominal grasp's target, given
  // before, lay up to 2.4 mm off the true seat: past the law's 2 mm seat
  // tolerance, so a face flat on the mount was taken for a jam.
  absl::StatusOr<Eigen::Isometry3d> X_now = lm.control().kinematics().Forward(
      lm.control().snapshot().commanded, lm.control().cell().X_flange_tool);
  if (!X_now.ok()) return X_now.status();
  absl::StatusOr<Eigen::Isometry3d> X_seat =
      lm.ToolPoseReadForTrue(seated.X_mount_workpiece);
  if (!X_seat.ok()) return X_seat.status();
  result.true_seat_depth_m = (X_seat->translation() - X_now->translation())
                                 .dot(X_now->linear().col(2));
  // Its own generator from the trial's seed: the draws of the offsets
  // (DrawInsertionTrials) stay what they were.
  std::mt19937_64 depth_rng(spec.seed ^ 0x5eadde97b00c5eedULL);
  const double depth_error =
      spec.seat_depth_sigma_m > 0
          ? std::normal_distribution<double>(0, spec.seat_depth_sigma_m)(
                depth_rng)
          : 0.0;
  motion::InsertParams params = spec.params;
  // The payload as sensor's IdentifyPayload finds it for the grasped
  // workpiece: its centre of mass at the TRUE grasp (the nominal one is off
  // by the grasp offset: ~0.3-0.6 N·m of gravity torque on 30 kg).
  params.payload = LockstepMotion::PayloadFromScenario(
      scenario, &lm.cell().errors().X_tool_workpiece);
  if (spec.guide_pins) {
    absl::StatusOr<std::vector<Eigen::Vector3d>> pins =
        NominalGuidePinsInTool(scenario);
    if (!pins.ok()) return pins.status();
    params.guide_pins_tool = *pins;
  }
  params.seat_depth_m = result.true_seat_depth_m + depth_error;
  result.seat_depth_m = params.seat_depth_m;

  absl::StatusOr<std::unique_ptr<motion::MotionLaw>> law =
      motion::PrepareInsert(lm.control().cell(), lm.control().snapshot(),
                            params);
  if (!law.ok()) return law.status();
  lm.ClearRecords();
  const double t0 = lm.cell().time_s();
  int chattering_cycles = 0, free_steps = 0;
  lm.SetObserver([&](LockstepMotion& m) {
    if (spec.observer) spec.observer(m);
    if (m.cycle_loaded()) {
      ++result.loaded_cycles;
      if (m.cycle_contact_free_steps() > 0) ++chattering_cycles;
      free_steps += m.cycle_contact_free_steps();
    }
    const geometry::Wrench& w = m.cycle_contact_mean();
    result.peak_lateral_n =
        std::max(result.peak_lateral_n, std::hypot(w.force.x(), w.force.y()));
    const double at = m.cell().time_s() - t0;
    const double depth = m.records().empty() ? 0 : m.records().back().depth_m;
    const motion::MotionPhase phase = m.control().snapshot().move.phase;
    if (w.torque.norm() > result.peak_torque_nm) {
      result.peak_torque_nm = w.torque.norm();
      result.peak_torque_at_s = at;
      result.peak_torque_depth_m = depth;
      result.peak_torque_phase = phase;
      result.peak_torque_free_steps = m.cycle_contact_free_steps();
    }
    if (m.cycle_contact_free_steps() == 0) {
      result.peak_resting_torque_nm =
          std::max(result.peak_resting_torque_nm, w.torque.norm());
    }
    if (-w.force.z() > result.peak_push_n) {
      result.peak_push_n = -w.force.z();
      result.peak_push_at_s = at;
      result.peak_push_depth_m = depth;
      result.peak_push_phase = phase;
    }
    result.peak_force_n = std::max(result.peak_force_n, w.force.norm());
    result.peak_step_force_n = std::max(result.peak_step_force_n,
                                        m.cycle_contact_max().force.norm());
  });
  if (lm.Start(*std::move(law)) == 0) {
    return absl::FailedPreconditionError(absl::StrCat(
        "the insert was refused at start: ",
        motion::StartRefusalName(
            lm.control().snapshot().last_command.refusal)));
  }
  lm.RunUntilEnded(spec.max_s);
  lm.SetObserver(nullptr);
  if (result.loaded_cycles > 0) {
    const double steps_per_cycle =
        std::round(lm.cell().robot().cycle_s() / lm.physics().step_s());
    result.chatter_cycle_share =
        static_cast<double>(chattering_cycles) / result.loaded_cycles;
    result.chatter_step_share =
        free_steps / (steps_per_cycle * result.loaded_cycles);
  }
  const motion::MoveSnapshot& move = lm.control().snapshot().move;
  result.time_s = lm.cell().time_s() - t0;
  result.law_done = move.result == motion::MoveResult::kDone;
  result.stop = move.stop;
  result.pins_seated = true;
  for (const PinState& pin : lm.physics().PinStates()) {
    result.pins_seated = result.pins_seated && pin.seated;
  }
  if (result.law_done) {
    SeatCentreOfPressure(lm.records(), lm.cell().robot().cycle_s(), params,
                         &result);
  }
  for (const motion::MotionRecord& r : lm.records()) {
    result.depth_m = std::max(result.depth_m, r.depth_m);
    result.final_depth_m = r.depth_m;
    result.backed_off =
        result.backed_off || r.phase == motion::MotionPhase::kBackingOff;
  }
  return result;
}

}  // namespace visforce::sim
