#include "sim/cellsim_service.h"

#include <algorithm>
#include <cmath>
#include <memory>
#include <string>
#include <utility>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "libs/geometry/proto_conversions.h"
#include "libs/kinematics/kr210.h"
#include "libs/service_kit/config.h"
#include "libs/service_kit/request_limits.h"
#include "libs/service_kit/status.h"
#include "sim/probe_motion.h"
#include "sim/scenario_loader.h"
#include "spdlog/spdlog.h"

namespace visforce::cellsim {

const char kDefaultScenarioPath[] =
    VISFORCE_SOURCE_DIR "/sim/scenarios/paper_default.textproto";
const char kDefaultScenariosDir[] = VISFORCE_SOURCE_DIR "/sim/scenarios";

namespace {

constexpr double kDefaultPivotAmplitudeRad = M_PI / 6;  // 30 deg
constexpr double kDefaultPivotPeriodS = 4.0;
// A pivot cycle an operator's hand can follow.
constexpr double kMinPivotPeriodS = 0.5, kMaxPivotPeriodS = 600;
// A scenario given as text (the shipped ones are a few kB).
constexpr size_t kMaxScenarioTextBytes = 1 << 20;
constexpr size_t kMaxPathBytes = 4096;
// Faults scheduled at once, and how far ahead and how long.
constexpr size_t kMaxFaults = 64;
constexpr absl::Duration kMaxFaultTime = absl::Hours(24);
constexpr absl::Duration kSchedulerTick = absl::Milliseconds(20);
constexpr absl::Duration kStallSlice = absl::Milliseconds(100);
const Eigen::Vector3d kProbeAwayWorld(100, 100, 100);

grpc::Status Grpc(const absl::Status& s) {
  return service_kit::ToGrpcStatus(s);
}

absl::Duration FromProtoDuration(const google::protobuf::Duration& d) {
  return absl::Seconds(d.seconds()) + absl::Nanoseconds(d.nanos());
}

}  // namespace

CellSimOptions DefaultOptions() {
  CellSimOptions options;
  auto& server = *options.mutable_server();
  server.set_listen("127.0.0.1:50059");
  server.set_metrics_listen("127.0.0.1:9159");
  options.set_rsi_target("127.0.0.1:49152");
  options.set_netft_listen("127.0.0.1:49153");
  options.set_natnet_listen("127.0.0.1:1510");
  options.set_rsi_realtime_priority(80);
  return options;
}

absl::Status ValidateOptions(const CellSimOptions& options) {
  for (const auto& [value, field] :
       {std::pair{options.rsi_target(), "rsi_target"},
        std::pair{options.netft_listen(), "netft_listen"},
        std::pair{options.natnet_listen(), "natnet_listen"}}) {
    if (auto s = service_kit::CheckAddress(value, field); !s.ok()) return s;
  }
  if (options.rsi_realtime_priority() > 99) {
    return absl::InvalidArgumentError(absl::StrCat(
        "rsi_realtime_priority: ", options.rsi_realtime_priority(),
        "; SCHED_FIFO priorities are 1-99 (0 = normal priority)"));
  }
  return absl::OkStatus();
}

CellSimServiceImpl::CellSimServiceImpl(const CellSimOptions& options)
    : options_(options) {}

CellSimServiceImpl::~CellSimServiceImpl() { Shutdown(); }

absl::Status CellSimServiceImpl::Start() {
  const std::string path = options_.scenario_path().empty()
                               ? std::string(kDefaultScenarioPath)
                               : options_.scenario_path();
  auto scenario = sim::LoadScenarioFile(path);
  if (!scenario.ok()) {
    return absl::Status(scenario.status().code(),
                        absl::StrCat("scenario_path: ",
                                     scenario.status().message()));
  }
  {
    absl::MutexLock lock(&mu_);
    if (auto s = StartCell(*scenario); !s.ok()) return s;
  }
  scheduler_ = std::thread([this] { SchedulerLoop(); });
  return absl::OkStatus();
}

void CellSimServiceImpl::Shutdown() {
  {
    absl::MutexLock lock(&mu_);
    stopping_ = true;
  }
  if (scheduler_.joinable()) scheduler_.join();
  std::unique_ptr<sim::RealtimeCell> cell;
  {
    absl::MutexLock lock(&mu_);
    cell = std::move(cell_);
  }
  if (cell) cell->Stop();
}

absl::Status CellSimServiceImpl::StartCell(const sim::Scenario& scenario) {
  auto cell = sim::RealtimeCell::Create(scenario);
  if (!cell.ok()) return cell.status();
  // The new cell is valid: release the old one's ports, then bind.
  ClearAllFaults();
  rsi_was_stopped_ = false;  // a new cell, a new controller
  std::unique_ptr<sim::RealtimeCell> old = std::move(cell_);
  if (old) old->Stop();
  sim::RealtimeCellOptions cell_options;
  cell_options.rsi_target = options_.rsi_target();
  cell_options.netft_listen = options_.netft_listen();
  cell_options.natnet_listen = options_.natnet_listen();
  cell_options.rsi_realtime_priority =
      static_cast<int>(options_.rsi_realtime_priority());
  absl::Status started = (*cell)->Start(cell_options);
  if (!started.ok()) {
    // Put the previous scenario back so the service keeps answering.
    if (old) {
      auto again = sim::RealtimeCell::Create(old->scenario());
      old.reset();
      if (again.ok() && (*again)->Start(cell_options).ok()) {
        cell_ = *std::move(again);
        HideProbe(true);
      }
    }
    return started;
  }
  old.reset();
  cell_ = *std::move(cell);
  probe_state_ = "away";
  probe_hole_.clear();
  HideProbe(true);
  return absl::OkStatus();
}

void CellSimServiceImpl::HideProbe(bool hidden) {
  if (!cell_) return;
  if (hidden) {
    cell_->SetProbeMotion(nullptr);
    cell_->WithPhysics([](sim::CellPhysics& p) {
      Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
      X.translation() = kProbeAwayWorld;
      p.SetProbePose(X).IgnoreError();
    });
  }
  cell_->motive()->SetBodyHidden("probe_body", hidden).IgnoreError();
}

grpc::Status CellSimServiceImpl::LoadScenario(
    grpc::ServerContext*, const v1::LoadScenarioRequest* request,
    v1::ScenarioSummary* response) {
  absl::StatusOr<sim::Scenario> scenario;
  switch (request->source_case()) {
    case v1::LoadScenarioRequest::kPath:
      if (auto s =
              service_kit::CheckLength("path", request->path(), kMaxPathBytes);
          !s.ok()) {
        return Grpc(s);
      }
      scenario = sim::LoadScenarioFromDirectory(
          options_.scenarios_dir().empty() ? std::string(kDefaultScenariosDir)
                                           : options_.scenarios_dir(),
          request->path(), kMaxScenarioTextBytes);
      break;
    case v1::LoadScenarioRequest::kText:
      if (auto s = service_kit::CheckLength("text", request->text(),
                                            kMaxScenarioTextBytes);
          !s.ok()) {
        return Grpc(s);
      }
      scenario = sim::ParseScenarioText(request->text(), "text");
      break;
    default:
      return Grpc(absl::InvalidArgumentError(
          "source: set path (a scenario file on the cellsim host) or text "
          "(a scenario text proto)"));
  }
  if (!scenario.ok()) return Grpc(scenario.status());
  if (request->seed() != 0) scenario->set_seed(request->seed());
  absl::MutexLock lock(&mu_);
  if (auto s = StartCell(*scenario); !s.ok()) return Grpc(s);
  response->set_name(scenario->name());
  for (const auto& hole : scenario->workpiece().holes()) {
    response->add_hole_names(hole.name());
  }
  for (const auto& pin : scenario->mount().pins()) {
    response->add_pin_holes(pin.hole());
  }
  response->set_workpiece_mass_kg(scenario->workpiece().mass_kg());
  return grpc::Status::OK;
}

grpc::Status CellSimServiceImpl::GetSimStatus(grpc::ServerContext*,
                                              const v1::GetSimStatusRequest*,
                                              v1::SimStatus* response) {
  absl::MutexLock lock(&mu_);
  if (!cell_) {
    return Grpc(absl::FailedPreconditionError(
        "no scenario running (the last LoadScenario failed to bind its "
        "ports); load one"));
  }
  response->set_sim_time_s(cell_->sim_time_s());
  response->set_real_time_factor(cell_->real_time_factor());
  response->set_rsi_target(cell_->rsi_target());
  response->set_netft_listen(cell_->netft_address());
  response->set_natnet_listen(cell_->natnet_address());
  const sim::wire::KukaRsiCounters c = cell_->rsi()->counters();
  response->set_rsi_packets_sent(c.packets_sent);
  response->set_rsi_late_replies(c.late_replies);
  response->set_rsi_stopped(c.stopped);
  response->set_rsi_stop_message(c.stop_message);
  response->set_rsi_realtime(c.realtime);
  return grpc::Status::OK;
}

grpc::Status CellSimServiceImpl::RestartRsi(grpc::ServerContext* context,
                                            const v1::RestartRsiRequest*,
                                            v1::SimStatus* response) {
  {
    absl::MutexLock lock(&mu_);
    if (!cell_) {
      return Grpc(
          absl::FailedPreconditionError("no scenario running; load one"));
    }
    if (!cell_->rsi()->counters().stopped) {
      return Grpc(absl::FailedPreconditionError(
          "RSI is running; RestartRsi is for after it stopped"));
    }
    cell_->rsi()->RestartRsi();
  }
  return GetSimStatus(context, nullptr, response);
}

namespace {

// The truth of the twin's errors (sim/twin_errors.h) and the true tool pose.
void FillErrorTruth(const sim::CellPhysics& p, v1::GroundTruth* response) {
  const sim::TwinErrors& e = p.errors();
  auto X_world_base = p.X_world("base");
  auto X_world_tool = p.X_world("tool");
  if (X_world_base.ok() && X_world_tool.ok()) {
    *response->mutable_x_base_tool() = geometry::ToProto(
        X_world_base->inverse() * *X_world_tool, "base", "tool");
  }
  *response->mutable_x_tool_workpiece() =
      geometry::ToProto(e.X_tool_workpiece, "tool", "workpiece");
  *response->mutable_grasp_offset() =
      geometry::ToProto(e.grasp_offset, "workpiece_nominal", "workpiece");
  const sim::MarkerLayout& layout = p.scenario().ee_body_markers();
  auto X_world_eebody = p.X_world("ee_body");
  if (X_world_eebody.ok() && layout.markers_size() > 0) {
    Eigen::Vector3d bias = Eigen::Vector3d::Zero();
    for (const v1::Vector3& m : layout.markers()) {
      bias += e.tracker_bias.At(*X_world_eebody *
                                Eigen::Vector3d(m.x(), m.y(), m.z()));
    }
    *response->mutable_tracker_bias_eebody() =
        geometry::ToProto(Eigen::Vector3d(bias / layout.markers_size()));
  }
}

}  // namespace

grpc::Status CellSimServiceImpl::GetGroundTruth(
    grpc::ServerContext*, const v1::GetGroundTruthRequest*,
    v1::GroundTruth* response) {
  absl::MutexLock lock(&mu_);
  if (!cell_) {
    return Grpc(absl::FailedPreconditionError("no scenario running; load one"));
  }
  const sim::Scenario& s = cell_->scenario();
  *response->mutable_x_world_base() = s.x_world_base();
  *response->mutable_x_tool_eebody() = s.x_tool_eebody();
  *response->mutable_p_probebody_tip() = s.probe().p_probebody_tip();
  *response->mutable_x_world_mount() = s.mount().x_world_mount();
  cell_->WithPhysics([&](sim::CellPhysics& p) {
    if (auto X = p.X_world("ee_body"); X.ok()) {
      *response->mutable_x_world_eebody() =
          geometry::ToProto(*X, "world", "ee_body");
    }
    if (auto X = p.X_world("workpiece"); X.ok()) {
      *response->mutable_x_world_workpiece() =
          geometry::ToProto(*X, "world", "workpiece");
    }
    *response->mutable_f_tool_contact() =
        geometry::ToProto(p.F_contact_tool(), "tool");
    for (const sim::PinState& pin : p.PinStates()) {
      v1::PinState* out = response->add_pins();
      out->set_hole(pin.hole);
      out->set_seated(pin.seated);
      out->set_lateral_offset_m(pin.lateral_offset_m);
      out->set_gap_m(pin.gap_m);
      out->set_tilt_rad(pin.tilt_rad);
    }
    for (const sim::HoleTruth& h : p.WorkpieceHolesWorld()) {
      v1::MeasuredPoint* out = response->add_workpiece_holes();
      out->set_name(h.name);
      out->set_frame("world");
      *out->mutable_position() = geometry::ToProto(h.p_world);
    }
    for (const sim::HoleTruth& h : p.MountHolesWorld()) {
      v1::MeasuredPoint* out = response->add_mount_holes();
      out->set_name(h.name);
      out->set_frame("world");
      *out->mutable_position() = geometry::ToProto(h.p_world);
    }
    FillErrorTruth(p, response);
  });
  const geometry::Joints q = cell_->rsi()->robot().actual;
  *response->mutable_joints() = geometry::ToProto(q);
  // What the KR C4 reports for these axes: its nominal model.
  const absl::StatusOr<sim::ScenarioFrames> frames = sim::GetFrames(s);
  const absl::StatusOr<Eigen::Isometry3d> X_reported =
      frames.ok() ? kinematics::Kr210Kinematics::Create()->Forward(
                        q, frames->X_flange_tool)
                  : absl::StatusOr<Eigen::Isometry3d>(frames.status());
  auto X_true = geometry::FromProto(response->x_base_tool(), "X_base_tool");
  if (X_reported.ok() && X_true.ok()) {
    *response->mutable_x_base_tool_reported() =
        geometry::ToProto(*X_reported, "base", "tool");
    response->set_robot_position_error_m(
        (X_true->translation() - X_reported->translation()).norm());
    response->set_robot_rotation_error_rad(
        Eigen::AngleAxisd(X_reported->linear().transpose() * X_true->linear())
            .angle());
  }
  return grpc::Status::OK;
}

void CellSimServiceImpl::FillProbeState(v1::ProbeState* response) {
  response->set_state(probe_state_);
  response->set_hole(probe_hole_);
  cell_->WithPhysics([&](sim::CellPhysics& p) {
    auto X = p.X_world("probe_body");
    auto tip = geometry::FromProto(p.scenario().probe().p_probebody_tip(),
                                   "probe.p_probebody_tip");
    if (X.ok() && tip.ok()) {
      *response->mutable_p_world_tip() = geometry::ToProto(*X * *tip);
    }
  });
}

grpc::Status CellSimServiceImpl::PlaceProbe(grpc::ServerContext*,
                                            const v1::PlaceProbeRequest* request,
                                            v1::ProbeState* response) {
  if (!std::isfinite(request->tremor_m()) || request->tremor_m() < 0) {
    return Grpc(absl::InvalidArgumentError(absl::StrCat(
        "tremor_m: must be finite and >= 0 (got ", request->tremor_m(), ")")));
  }
  std::string name = request->hole();
  bool workpiece = false;
  if (absl::StartsWith(name, "mount/") || absl::StartsWith(name, "mount_")) {
    name = name.substr(6);
  } else if (absl::StartsWith(name, "workpiece/") ||
             absl::StartsWith(name, "workpiece_")) {
    name = name.substr(10);
    workpiece = true;
  } else {
    return Grpc(absl::InvalidArgumentError(absl::StrCat(
        "hole: \"", service_kit::Echo(request->hole()),
        "\" must be \"mount/<hole>\" or \"workpiece/<hole>\", e.g. "
        "\"mount/hole_03\"")));
  }
  absl::MutexLock lock(&mu_);
  if (!cell_) {
    return Grpc(absl::FailedPreconditionError("no scenario running; load one"));
  }
  std::optional<Eigen::Vector3d> hole_axis_world;
  std::string names;
  cell_->WithPhysics([&](sim::CellPhysics& p) {
    for (const auto& h :
         workpiece ? p.WorkpieceHolesWorld() : p.MountHolesWorld()) {
      if (h.name == name) hole_axis_world = h.axis_world;
      absl::StrAppend(&names, names.empty() ? "" : ", ", h.name);
    }
  });
  if (!hole_axis_world.has_value()) {
    return Grpc(absl::NotFoundError(
        absl::StrCat("hole: no ", workpiece ? "workpiece" : "mount",
                     " hole \"", name, "\" in this scenario (", names, ")")));
  }
  const sim::Scenario& scenario = cell_->scenario();
  const Eigen::Vector3d p_tip = *geometry::FromProto(
      scenario.probe().p_probebody_tip(), "probe.p_probebody_tip");
  std::vector<Eigen::Vector3d> markers;
  for (const auto& m : scenario.probe().markers().markers()) {
    markers.push_back(*geometry::FromProto(m, "probe.markers"));
  }
  const Eigen::Vector3d depth = *geometry::FromProto(
      scenario.tracker().depth_axis_world(), "tracker.depth_axis_world");
  // Each hole held its own way (seeded by the scenario and the hole), the
  // orientation taken in world when the probe is put in.
  const uint32_t seed = sim::HoldSeed(scenario.seed(), request->hole());
  std::mt19937 hold_rng(seed);
  const Eigen::Matrix3d R =
      sim::HoldOrientation(markers, p_tip, *hole_axis_world, depth, hold_rng);
  auto hand = std::make_shared<sim::HandTremor>(request->tremor_m(), seed + 1);
  cell_->SetProbeMotion(
      [=](const sim::CellPhysics& p, double t) -> std::optional<Eigen::Isometry3d> {
        for (const auto& h :
             workpiece ? p.WorkpieceHolesWorld() : p.MountHolesWorld()) {
          if (h.name != name) continue;
          Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
          X.linear() = R;
          X.translation() = h.p_world + hand->At(t) - R * p_tip;
          return X;
        }
        return std::nullopt;
      });
  cell_->motive()->SetBodyHidden("probe_body", false).IgnoreError();
  probe_state_ = "in_hole";
  probe_hole_ = request->hole();
  FillProbeState(response);
  return grpc::Status::OK;
}

grpc::Status CellSimServiceImpl::PivotProbe(grpc::ServerContext*,
                                            const v1::PivotProbeRequest* request,
                                            v1::ProbeState* response) {
  const double amplitude = request->amplitude_rad() == 0
                               ? kDefaultPivotAmplitudeRad
                               : request->amplitude_rad();
  if (!std::isfinite(amplitude) || amplitude < 0 || amplitude >= M_PI / 2) {
    return Grpc(absl::InvalidArgumentError(absl::StrCat(
        "amplitude_rad: must be in [0, pi/2) (got ", amplitude, ")")));
  }
  const absl::StatusOr<double> period_s = service_kit::RequestSeconds(
      request->period(), "period", kDefaultPivotPeriodS, kMinPivotPeriodS,
      kMaxPivotPeriodS);
  if (!period_s.ok()) return Grpc(period_s.status());
  const double period = *period_s;
  absl::MutexLock lock(&mu_);
  if (!cell_) {
    return Grpc(absl::FailedPreconditionError("no scenario running; load one"));
  }
  const Eigen::Vector3d p_tip = *geometry::FromProto(
      cell_->scenario().probe().p_probebody_tip(), "probe.p_probebody_tip");
  Eigen::Isometry3d X_now = Eigen::Isometry3d::Identity();
  double t0 = 0;
  cell_->WithPhysics([&](sim::CellPhysics& p) {
    X_now = p.X_world("probe_body").value_or(Eigen::Isometry3d::Identity());
    t0 = p.time_s();
  });
  Eigen::Vector3d pivot = X_now * p_tip;
  if (request->has_p_world_pivot()) {
    auto given = geometry::FromProto(request->p_world_pivot(), "p_world_pivot");
    if (!given.ok()) return Grpc(given.status());
    pivot = *given;
  } else if (probe_state_ == "away") {
    return Grpc(absl::FailedPreconditionError(
        "p_world_pivot: the probe is away; give a pivot point or PlaceProbe "
        "first"));
  }
  // Cone about the probe's current shaft direction (or +z world when away).
  Eigen::Vector3d axis = X_now.linear() * (-p_tip);
  if (probe_state_ == "away" || axis.norm() < 1e-9) axis = Eigen::Vector3d::UnitZ();
  const sim::PivotCone cone(p_tip, pivot, axis, amplitude, period, t0);
  cell_->SetProbeMotion(
      [cone](const sim::CellPhysics&,
             double t) -> std::optional<Eigen::Isometry3d> { return cone.At(t); });
  cell_->motive()->SetBodyHidden("probe_body", false).IgnoreError();
  probe_state_ = "pivoting";
  FillProbeState(response);
  return grpc::Status::OK;
}

grpc::Status CellSimServiceImpl::RemoveProbe(grpc::ServerContext*,
                                             const v1::RemoveProbeRequest*,
                                             v1::ProbeState* response) {
  absl::MutexLock lock(&mu_);
  if (!cell_) {
    return Grpc(absl::FailedPreconditionError("no scenario running; load one"));
  }
  HideProbe(true);
  probe_state_ = "away";
  probe_hole_.clear();
  FillProbeState(response);
  return grpc::Status::OK;
}

void CellSimServiceImpl::ApplyFault(ActiveFault& f, bool on) {
  if (!cell_) return;
  const v1::Fault& fault = f.fault;
  switch (fault.kind()) {
    case v1::FAULT_KIND_TRACKER_DROPOUT:
      if (fault.target().empty()) {
        cell_->motive()->SetBodyHidden("ee_body", on).IgnoreError();
        if (probe_state_ != "away") {
          cell_->motive()->SetBodyHidden("probe_body", on).IgnoreError();
        }
      } else if (fault.target() != "probe_body" || probe_state_ != "away") {
        cell_->motive()->SetBodyHidden(fault.target(), on).IgnoreError();
      }
      break;
    case v1::FAULT_KIND_SENSOR_STALL:
      if (on) {
        cell_->netft()->InjectStall(kStallSlice);
        f.stall_renew = absl::Now() + kStallSlice / 2;
      }
      break;
    case v1::FAULT_KIND_PACKET_LOSS: {
      // Checked in ScheduleFault; the probability is in [0, 1].
      const double p = on ? fault.probability() : 0;
      if (fault.target() == "rsi") {
        cell_->rsi()->SetPacketLoss(p).IgnoreError();
      } else if (fault.target() == "natnet") {
        cell_->motive()->SetPacketLoss(p).IgnoreError();
      } else {
        cell_->netft()->SetPacketLoss(p).IgnoreError();
      }
      break;
    }
    case v1::FAULT_KIND_ROBOT_STOP:
      if (on) {
        cell_->rsi()->RequestStop("ROBOT_STOP fault (cellsim ScheduleFault)");
      } else {
        cell_->rsi()->RestartRsi();
      }
      break;
    default:
      break;
  }
  f.active = on;
}

void CellSimServiceImpl::ClearAllFaults() {
  for (ActiveFault& f : faults_) {
    if (f.active) ApplyFault(f, false);
  }
  faults_.clear();
}

void CellSimServiceImpl::FillSchedule(v1::FaultSchedule* response) {
  for (const ActiveFault& f : faults_) *response->add_faults() = f.fault;
}

void CellSimServiceImpl::LogRsiTransitions() {
  if (!cell_) return;
  const sim::wire::KukaRsiCounters c = cell_->rsi()->counters();
  if (c.stopped && !rsi_was_stopped_) {
    spdlog::warn("RSI stopped after {} telegrams: {}", c.packets_sent,
                 c.stop_message.empty() ? "no reason given" : c.stop_message);
  } else if (!c.stopped && rsi_was_stopped_) {
    spdlog::info("RSI restarted: a new session to {}", cell_->rsi_target());
  }
  rsi_was_stopped_ = c.stopped;
}

void CellSimServiceImpl::SchedulerLoop() {
  absl::MutexLock lock(&mu_);
  while (!stopping_) {
    mu_.AwaitWithTimeout(absl::Condition(&stopping_), kSchedulerTick);
    if (stopping_) break;
    const absl::Time now = absl::Now();
    LogRsiTransitions();
    for (ActiveFault& f : faults_) {
      if (!f.active && now >= f.start && now < f.end) ApplyFault(f, true);
      if (f.active && now >= f.end) ApplyFault(f, false);
      if (f.active && f.fault.kind() == v1::FAULT_KIND_SENSOR_STALL &&
          now >= f.stall_renew && cell_) {
        cell_->netft()->InjectStall(kStallSlice);
        f.stall_renew = now + kStallSlice / 2;
      }
    }
    faults_.erase(std::remove_if(faults_.begin(), faults_.end(),
                                 [&](const ActiveFault& f) {
                                   return !f.active && now >= f.end;
                                 }),
                  faults_.end());
  }
}

grpc::Status CellSimServiceImpl::ScheduleFault(
    grpc::ServerContext*, const v1::ScheduleFaultRequest* request,
    v1::FaultSchedule* response) {
  const v1::Fault& fault = request->fault();
  switch (fault.kind()) {
    case v1::FAULT_KIND_TRACKER_DROPOUT:
      if (!fault.target().empty() && fault.target() != "ee_body" &&
          fault.target() != "probe_body") {
        return Grpc(absl::InvalidArgumentError(absl::StrCat(
            "fault.target: tracker dropout of \"",
            service_kit::Echo(fault.target()),
            "\"; use \"ee_body\", \"probe_body\" or empty (all)")));
      }
      break;
    case v1::FAULT_KIND_PACKET_LOSS:
      if (!(fault.probability() >= 0 && fault.probability() <= 1)) {
        return Grpc(absl::InvalidArgumentError(absl::StrCat(
            "fault.probability: must be in [0, 1] (got ", fault.probability(),
            ")")));
      }
      if (fault.target() != "netft" && fault.target() != "rsi" &&
          fault.target() != "natnet") {
        return Grpc(absl::InvalidArgumentError(
            absl::StrCat("fault.target: packet loss on \"",
                         service_kit::Echo(fault.target()),
                         "\"; use \"netft\", \"rsi\" or \"natnet\"")));
      }
      break;
    case v1::FAULT_KIND_SENSOR_STALL:
    case v1::FAULT_KIND_ROBOT_STOP:
      break;
    default:
      return Grpc(absl::InvalidArgumentError(
          "fault.kind: set TRACKER_DROPOUT, SENSOR_STALL, PACKET_LOSS or "
          "ROBOT_STOP"));
  }
  const absl::Duration start_after = FromProtoDuration(fault.start_after());
  const absl::Duration duration = FromProtoDuration(fault.duration());
  if (start_after < absl::ZeroDuration() ||
      (fault.has_duration() && duration <= absl::ZeroDuration())) {
    return Grpc(absl::InvalidArgumentError(
        "fault.start_after must be >= 0 and fault.duration > 0 (or unset)"));
  }
  if (start_after > kMaxFaultTime || duration > kMaxFaultTime) {
    return Grpc(absl::InvalidArgumentError(
        absl::StrCat("fault.start_after and fault.duration: at most ",
                     absl::FormatDuration(kMaxFaultTime), " each")));
  }
  if (fault.kind() == v1::FAULT_KIND_ROBOT_STOP && fault.has_duration() &&
      duration < absl::Seconds(1)) {
    // Its end restarts RSI, which on a KR C4 takes an operator: seconds.
    // A restart within a few cycles is not physical, and a PC could take
    // the new session for the old one.
    return Grpc(absl::InvalidArgumentError(absl::StrCat(
        "fault.duration: a ROBOT_STOP lasts at least 1 s (its end restarts "
        "RSI, as an operator would), got ",
        absl::FormatDuration(duration))));
  }
  absl::MutexLock lock(&mu_);
  if (!cell_) {
    return Grpc(absl::FailedPreconditionError("no scenario running; load one"));
  }
  if (faults_.size() >= kMaxFaults) {
    return Grpc(absl::ResourceExhaustedError(
        absl::StrCat("fault: ", kMaxFaults,
                     " faults are scheduled, the most kept; "
                     "ClearFaults first")));
  }
  ActiveFault f;
  f.fault = fault;
  f.start = absl::Now() + start_after;
  f.end = fault.has_duration() ? f.start + duration : absl::InfiniteFuture();
  if (start_after == absl::ZeroDuration()) ApplyFault(f, true);
  faults_.push_back(std::move(f));
  FillSchedule(response);
  return grpc::Status::OK;
}

grpc::Status CellSimServiceImpl::ClearFaults(grpc::ServerContext*,
                                             const v1::ClearFaultsRequest*,
                                             v1::FaultSchedule* response) {
  absl::MutexLock lock(&mu_);
  ClearAllFaults();
  FillSchedule(response);
  return grpc::Status::OK;
}

absl::StatusOr<std::unique_ptr<service_kit::ServiceInstance>> Create(
    const CellSimOptions& options, service_kit::ServiceHost& host) {
  auto instance =
      std::make_unique<service_kit::OwningInstance<CellSimServiceImpl>>(
          options);
  if (auto s = instance->service.Start(); !s.ok()) return s;
  host.AddService(&instance->service,
                  visforce::v1::CellSimService::service_full_name());
  host.OnShutdown([service = &instance->service] { service->Shutdown(); });
  return instance;
}

}  // namespace visforce::cellsim
