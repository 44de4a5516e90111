#include "sim/lockstep_motion.h"

#include <cmath>
#include <utility>

#include "absl/strings/str_cat.h"
#include "libs/geometry/proto_conversions.h"
#include "libs/motion/moves.h"
#include "sim/scenario_loader.h"

namespace visforce::sim {
namespace {

// motion's RSI watchdog (rsi.link_timeout_s default).
constexpr double kLinkTimeoutS = 0.05;

}  // namespace

motion::CellModel LockstepMotion::CellModelFromScenario(
    const Scenario& scenario) {
  motion::CellModel cell;
  const absl::StatusOr<ScenarioFrames> frames = GetFrames(scenario);
  if (!frames.ok()) return cell;
  cell.X_flange_tool = frames->X_flange_tool;
  cell.X_flange_sensor = frames->X_flange_sensor;
  cell.gravity_base = frames->X_world_base.linear().transpose() *
                      GravityWorld(scenario);
  return cell;
}

force::Payload LockstepMotion::PayloadFromScenario(
    const Scenario& scenario, const Eigen::Isometry3d* X_tool_workpiece) {
  force::Payload payload;
  const absl::StatusOr<ScenarioFrames> frames = GetFrames(scenario);
  if (!frames.ok()) return payload;
  payload.mass_kg = scenario.workpiece().mass_kg();
  const Eigen::Vector3d p_workpiece_com(
      scenario.workpiece().p_workpiece_com().x(),
      scenario.workpiece().p_workpiece_com().y(),
      scenario.workpiece().p_workpiece_com().z());
  payload.p_sensor_com =
      frames->X_flange_sensor.inverse() * frames->X_flange_tool *
      (X_tool_workpiece != nullptr ? *X_tool_workpiece
                                   : frames->X_tool_workpiece) *
      p_workpiece_com;
  const auto& b = scenario.sensor().bias();
  payload.bias.force = Eigen::Vector3d(b.force().x(), b.force().y(),
                                       b.force().z());
  payload.bias.torque = Eigen::Vector3d(b.torque().x(), b.torque().y(),
                                        b.torque().z());
  return payload;
}

absl::StatusOr<std::unique_ptr<LockstepMotion>>
LockstepMotion::CreateForTrial(const Scenario& scenario_in, uint64_t seed) {
  Scenario scenario = scenario_in;
  if (seed != 0) scenario.set_seed(seed);
  motion::RsiControlOptions options;
  options.cell = CellModelFromScenario(scenario);
  absl::StatusOr<std::unique_ptr<LockstepMotion>> created =
      Create(scenario, options);
  if (!created.ok()) return created.status();
  (*created)->StepFor(0.02);  // the first telegrams start the session
  return created;
}

absl::StatusOr<std::unique_ptr<LockstepMotion>> LockstepMotion::Create(
    const Scenario& scenario, const motion::RsiControlOptions& control,
    const LockstepMotionOptions& options) {
  absl::StatusOr<std::unique_ptr<LockstepCell>> cell =
      LockstepCell::Create(scenario);
  if (!cell.ok()) return cell.status();
  motion::RsiControlOptions control_options = control;
  control_options.cycle_s = (*cell)->robot().cycle_s();
  absl::StatusOr<std::unique_ptr<motion::RsiControl>> rsi =
      motion::RsiControl::Create(control_options);
  if (!rsi.ok()) return rsi.status();
  auto out = std::unique_ptr<LockstepMotion>(new LockstepMotion(
      scenario, *std::move(cell), *std::move(rsi), options));
  LockstepMotion* self = out.get();
  self->cell_->SetRsiController(
      [self](const drivers::rsi::RobotState& telegram) {
        return self->OnTelegram(telegram);
      });
  return out;
}

LockstepMotion::LockstepMotion(const Scenario& scenario,
                               std::unique_ptr<LockstepCell> cell,
                               std::unique_ptr<motion::RsiControl> control,
                               const LockstepMotionOptions& options)
    : scenario_(scenario),
      cell_(std::move(cell)),
      control_(std::move(control)),
      options_(options),
      conversion_(cell_->ft_sensor().conversion()),
      ft_period_s_(cell_->ft_sensor().period_s()),
      tracker_latency_s_(cell_->tracker().latency_s()) {
  records_.reserve(1 << 16);
}

void LockstepMotion::GatherInputs(double t_s) {
  for (drivers::netft::RdtRecord& r : cell_->TakeFtRecords()) {
    // The lockstep cell samples record n (from 0) at (n + 1) periods.
    wrenches_.push_back(
        {(static_cast<double>(r.ft_sequence) + 1) * ft_period_s_, r});
  }
  constexpr double kSlack = 1e-9;
  while (!wrenches_.empty() &&
         wrenches_.front().sample_s + options_.wrench_transport_s <=
             t_s + kSlack) {
    if (!wrench_stalled_) {
      const absl::StatusOr<drivers::netft::Wrench> w =
          drivers::netft::ToWrench(wrenches_.front().record, conversion_);
      if (w.ok()) {
        motion::WrenchInput in;
        in.F_sensor.force = w->F_sensor;
        in.F_sensor.torque = w->T_sensor;
        in.sequence = wrenches_.front().record.ft_sequence;
        in.status_word = wrenches_.front().record.status;
        in.age_s = wrenches_.front().sample_s;  // sample time until below
        inputs_.wrench = in;
      }
    }
    wrenches_.pop_front();
  }
  for (devices::TrackerFrame& f : cell_->TakeTrackerFrames()) {
    const double arrival = f.transmit_s + options_.pose_transport_s;
    frames_.push_back({arrival, std::move(f)});
  }
  while (!frames_.empty() && frames_.front().arrival_s <= t_s + kSlack) {
    const devices::TrackerFrame& f = frames_.front().frame;
    for (const devices::TrackedBody& b : f.bodies) {
      if (b.id != devices::kEeBodyId) continue;
      motion::PoseInput in;
      in.X_world_body = b.X_world_body;
      in.valid = b.tracking_valid;
      in.frame = static_cast<uint64_t>(f.frame_number);
      in.age_s = f.mid_exposure_s;  // exposure time until below
      inputs_.guidance = in;
    }
    frames_.pop_front();
  }
}

std::optional<drivers::rsi::SensorReply> LockstepMotion::OnTelegram(
    const drivers::rsi::RobotState& telegram) {
  const double t = cell_->time_s();
  GatherInputs(t);
  if (rsi_down_) {
    // Nothing reaches motion; its watchdog notices the silence.
    const double silent = t - last_telegram_s_;
    if (silent > kLinkTimeoutS) control_->LinkLost(silent);
    return std::nullopt;
  }
  last_telegram_s_ = t;
  motion::CycleInputs inputs = inputs_;
  if (inputs.wrench.has_value()) inputs.wrench->age_s = t - inputs.wrench->age_s;
  if (inputs.guidance.has_value()) {
    inputs.guidance->age_s = t - inputs.guidance->age_s;
  }
  last_inputs_ = inputs;
  absl::StatusOr<drivers::rsi::SensorReply> reply =
      control_->OnTelegram(telegram, inputs);
  while (std::optional<motion::MotionRecord> r = control_->records().Pop()) {
    records_.push_back(*r);
  }
  if (!reply.ok()) {
    ++untrusted_;
    drivers::rsi::SensorReply stop;
    stop.stop = true;
    stop.ipoc = telegram.ipoc;
    return stop;
  }
  reply->ipoc = telegram.ipoc;  // what RsiServer does on the wire
  return *reply;
}

void LockstepMotion::Cycle() {
  const long steps = std::lround(cell_->robot().cycle_s() / physics().step_s());
  contact_mean_ = geometry::Wrench{};
  contact_max_ = geometry::Wrench{};
  int free_steps = 0;
  for (long i = 0; i < steps; ++i) {
    cell_->Step();
    const geometry::Wrench w = physics().F_contact_tool();
    contact_mean_.force += w.force / static_cast<double>(steps);
    contact_mean_.torque += w.torque / static_cast<double>(steps);
    if (w.force.norm() > contact_max_.force.norm()) contact_max_ = w;
    if (w.force.norm() < 0.5) ++free_steps;
  }
  loaded_ = contact_max_.force.norm() > 5.0;
  contact_free_steps_ = loaded_ ? free_steps : 0;
  // motion's watchdog (a timer beside the RSI thread in visforce-motion):
  // the twin's controller stops sending once it misses its replies, so the
  // silence must be noticed without a telegram.
  if (rsi_down_) {
    const double silent = cell_->time_s() - last_telegram_s_;
    if (silent > kLinkTimeoutS) control_->LinkLost(silent);
  }
}

void LockstepMotion::StepFor(double seconds) {
  const int cycles =
      static_cast<int>(std::lround(seconds / cell_->robot().cycle_s()));
  for (int i = 0; i < cycles; ++i) {
    Cycle();
    if (observer_) observer_(*this);
  }
}

uint64_t LockstepMotion::Start(std::unique_ptr<motion::MotionLaw> law) {
  std::unique_ptr<motion::MotionLaw> retired;
  const uint64_t id = control_->Start(std::move(law), &retired);
  if (retired != nullptr) retired_.push_back(std::move(retired));
  return id;
}

absl::StatusOr<geometry::Joints> LockstepMotion::EncoderJointsForTrue(
    const Eigen::Isometry3d& X_mount_workpiece) const {
  absl::StatusOr<ScenarioFrames> frames = GetFrames(scenario_);
  if (!frames.ok()) return frames.status();
  const TwinErrors& errors = cell_->errors();
  const Eigen::Isometry3d X_base_tool =
      frames->X_world_base.inverse() * frames->X_world_mount *
      X_mount_workpiece * errors.X_tool_workpiece.inverse();
  return errors.robot.EncoderJointsFor(X_base_tool, frames->X_flange_tool,
                                       control_->snapshot().commanded,
                                       cell_->physics().travel());
}

absl::Status LockstepMotion::RunPrepared(
    absl::StatusOr<std::unique_ptr<motion::MotionLaw>> law, const char* what,
    double max_s) {
  if (!law.ok()) return law.status();
  if (Start(*std::move(law)) == 0) {
    return absl::FailedPreconditionError(absl::StrCat(
        what, " refused at start: ",
        motion::StartRefusalName(control_->snapshot().last_command.refusal)));
  }
  if (!RunUntilEnded(max_s)) {
    return absl::DeadlineExceededError(
        absl::StrCat(what, " still running after ", max_s, " s"));
  }
  const motion::MoveSnapshot& move = control_->snapshot().move;
  if (move.result != motion::MoveResult::kDone) {
    return absl::AbortedError(
        absl::StrCat(what, " failed: ", motion::FormatStop(move.stop)));
  }
  return absl::OkStatus();
}

absl::Status LockstepMotion::MoveTrueWorkpieceTo(
    const Eigen::Isometry3d& X_mount_workpiece, double speed_fraction,
    double max_s) {
  absl::StatusOr<geometry::Joints> q = EncoderJointsForTrue(X_mount_workpiece);
  if (!q.ok()) return q.status();
  return RunPrepared(motion::PrepareMoveJoints(control_->cell(),
                                               control_->snapshot(), *q,
                                               speed_fraction),
                     "MoveJoints", max_s);
}

absl::StatusOr<Eigen::Isometry3d> LockstepMotion::ToolPoseReadForTrue(
    const Eigen::Isometry3d& X_mount_workpiece) const {
  absl::StatusOr<geometry::Joints> q = EncoderJointsForTrue(X_mount_workpiece);
  if (!q.ok()) return q.status();
  return control_->kinematics().Forward(*q, control_->cell().X_flange_tool);
}

absl::Status LockstepMotion::MoveTrueWorkpieceLinearTo(
    const Eigen::Isometry3d& X_mount_workpiece, double speed_mps,
    double max_s) {
  absl::StatusOr<Eigen::Isometry3d> X_base_tool =
      ToolPoseReadForTrue(X_mount_workpiece);
  if (!X_base_tool.ok()) return X_base_tool.status();
  return RunPrepared(
      motion::PrepareMoveLinear(control_->cell(), control_->snapshot(),
                                *X_base_tool, speed_mps),
      "MoveLinear", max_s);
}

bool LockstepMotion::RunUntilEnded(double max_s) {
  const int cycles =
      static_cast<int>(std::lround(max_s / cell_->robot().cycle_s()));
  for (int i = 0; i < cycles; ++i) {
    const motion::ControlMode m = control_->snapshot().mode;
    if (m != motion::ControlMode::kMoving &&
        m != motion::ControlMode::kStopping) {
      return true;
    }
    Cycle();
    if (observer_) observer_(*this);
  }
  const motion::ControlMode m = control_->snapshot().mode;
  return m != motion::ControlMode::kMoving &&
         m != motion::ControlMode::kStopping;
}

}  // namespace visforce::sim
