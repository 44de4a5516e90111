#include "sim/realtime_cell.h"

#include <algorithm>
#include <chrono>
#include <utility>

#include "absl/strings/str_cat.h"
#include "libs/service_kit/config.h"

namespace visforce::sim {
namespace {

using Clock = std::chrono::steady_clock;

absl::StatusOr<service_kit::HostPort> Parse(const std::string& address,
                                            absl::string_view field) {
  return service_kit::ParseHostPort(address, field);
}

}  // namespace

absl::StatusOr<std::unique_ptr<RealtimeCell>> RealtimeCell::Create(
    const Scenario& scenario) {
  auto physics = CellPhysics::Create(scenario);
  if (!physics.ok()) return physics.status();
  if (absl::Status s = (*physics)->SetArmSmoothing(kArmSmoothingHz); !s.ok()) {
    return s;
  }
  auto robot = devices::RobotController::Create(scenario.robot(),
                                                scenario.seed());
  if (!robot.ok()) return robot.status();
  auto ft = devices::FtSensor::Create(scenario.sensor(), scenario.seed());
  if (!ft.ok()) return ft.status();
  auto tracker = devices::Tracker::FromScenario(scenario);
  if (!tracker.ok()) return tracker.status();
  return std::unique_ptr<RealtimeCell>(
      new RealtimeCell(scenario, *std::move(physics), *std::move(robot),
                       *std::move(ft), *std::move(tracker)));
}

RealtimeCell::RealtimeCell(const Scenario& scenario,
                           std::unique_ptr<CellPhysics> physics,
                           devices::RobotController robot,
                           devices::FtSensor ft, devices::Tracker tracker)
    : scenario_(scenario),
      physics_(std::move(physics)),
      truth_({CellPhysics::kBodies.begin(), CellPhysics::kBodies.end()}),
      robot_model_(std::move(robot)),
      ft_model_(std::move(ft)),
      tracker_model_(std::move(tracker)) {
  absl::MutexLock lock(&mu_);
  PublishTruth();
}

void RealtimeCell::PublishTruth() { truth_.Publish(*physics_); }

RealtimeCell::~RealtimeCell() { Stop(); }

absl::Status RealtimeCell::Start(const RealtimeCellOptions& options) {
  if (!robot_model_ || thread_.joinable()) {
    return absl::FailedPreconditionError("RealtimeCell::Start called twice");
  }
  auto rsi_hp = Parse(options.rsi_target, "rsi_target");
  if (!rsi_hp.ok()) return rsi_hp.status();
  auto netft_hp = Parse(options.netft_listen, "netft_listen");
  if (!netft_hp.ok()) return netft_hp.status();
  auto natnet_hp = Parse(options.natnet_listen, "natnet_listen");
  if (!natnet_hp.ok()) return natnet_hp.status();

  wire::KukaRsiEmulatorOptions rsi_options;
  auto target = drivers::udp::Endpoint::Parse(rsi_hp->host, rsi_hp->port);
  if (!target.ok()) {
    return absl::InvalidArgumentError(
        absl::StrCat("rsi_target: ", target.status().message()));
  }
  rsi_options.target = *target;
  rsi_options.realtime = options.rsi_realtime_priority > 0;
  if (rsi_options.realtime) {
    rsi_options.realtime_priority = options.rsi_realtime_priority;
  }
  auto rsi = wire::KukaRsiEmulator::Start(rsi_options, *std::move(robot_model_));
  robot_model_.reset();
  if (!rsi.ok()) return rsi.status();
  rsi_ = *std::move(rsi);
  rsi_target_ = options.rsi_target;

  wire::NetFtEmulatorOptions netft_options;
  netft_options.bind_host = netft_hp->host;
  netft_options.port = netft_hp->port;
  netft_options.loss_seed = scenario_.seed();
  auto netft = wire::NetFtEmulator::Start(netft_options, *std::move(ft_model_),
                                          &truth_);
  ft_model_.reset();
  if (!netft.ok()) {
    Stop();
    return absl::Status(netft.status().code(),
                        absl::StrCat("netft_listen ", options.netft_listen,
                                     ": ", netft.status().message()));
  }
  netft_ = *std::move(netft);
  netft_address_ = absl::StrCat(netft_hp->host, ":", netft_->port());

  wire::MotiveEmulatorOptions motive_options;
  motive_options.bind_host = natnet_hp->host;
  motive_options.command_port = natnet_hp->port;
  auto motive = wire::MotiveEmulator::Start(
      motive_options, *std::move(tracker_model_), &truth_);
  tracker_model_.reset();
  if (!motive.ok()) {
    Stop();
    return absl::Status(motive.status().code(),
                        absl::StrCat("natnet_listen ", options.natnet_listen,
                                     ": ", motive.status().message()));
  }
  motive_ = *std::move(motive);
  natnet_address_ =
      absl::StrCat(natnet_hp->host, ":", motive_->command_port());

  thread_ = std::thread([this] { Run(); });
  return absl::OkStatus();
}

void RealtimeCell::Stop() {
  stop_ = true;
  if (thread_.joinable()) thread_.join();
  if (motive_) motive_->Stop();
  if (netft_) netft_->Stop();
  if (rsi_) rsi_->Stop();
}

void RealtimeCell::WithPhysics(absl::FunctionRef<void(CellPhysics&)> f) {
  absl::MutexLock lock(&mu_);
  f(*physics_);
  PublishTruth();
}

void RealtimeCell::SetProbeMotion(ProbeMotion motion) {
  absl::MutexLock lock(&mu_);
  probe_motion_ = std::move(motion);
  if (probe_motion_) {
    if (auto pose = probe_motion_(*physics_, physics_->time_s())) {
      physics_->SetProbePose(*pose).IgnoreError();
    }
  }
  PublishTruth();
}

double RealtimeCell::sim_time_s() const {
  absl::ReaderMutexLock lock(&mu_);
  return physics_->time_s();
}

double RealtimeCell::real_time_factor() const {
  absl::ReaderMutexLock lock(&mu_);
  return real_time_factor_;
}

void RealtimeCell::Run() {
  const auto chunk = std::chrono::duration_cast<Clock::duration>(
      std::chrono::duration<double>(kChunkS));
  Clock::time_point last = Clock::now();
  Clock::time_point window_start = last;
  double window_sim_start = sim_time_s();
  Clock::time_point next = last + chunk;
  while (!stop_) {
    std::this_thread::sleep_until(next);
    const Clock::time_point now = Clock::now();
    const double wall_s =
        std::min(std::chrono::duration<double>(now - last).count(),
                 kMaxChunkS);
    last = now;
    // The robot's actual axes (the KUKA emulator's servo model).
    const geometry::Joints q = rsi_->robot().actual;
    {
      absl::MutexLock lock(&mu_);
      // A new reading of the axes: ramp to it over one RSI cycle, the time
      // the robot took to get there (the chunk's wall time jitters).
      if (q != physics_->target_joints()) {
        physics_->SetJoints(q, scenario_.robot().rsi_cycle_s())
            .IgnoreError();  // finite by construction
      }
      if (probe_motion_) {
        if (auto pose = probe_motion_(*physics_, physics_->time_s())) {
          physics_->SetProbePose(*pose).IgnoreError();
        }
      }
      physics_->StepFor(wall_s);
      PublishTruth();
      const double window_wall_s =
          std::chrono::duration<double>(now - window_start).count();
      if (window_wall_s >= 1.0 || real_time_factor_ == 0) {
        if (window_wall_s > 0.05) {
          real_time_factor_ =
              (physics_->time_s() - window_sim_start) / window_wall_s;
          if (window_wall_s >= 1.0) {
            window_start = now;
            window_sim_start = physics_->time_s();
          }
        }
      }
    }
    // Behind schedule: do not try to catch up (simulated time lags).
    next += chunk;
    const Clock::time_point after = Clock::now();
    if (next < after) next = after;
  }
}

}  // namespace visforce::sim
