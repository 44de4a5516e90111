// The cell twin in real time: the MuJoCo physics on its own thread, tracking
// the steady clock, and the three wire emulators (RSI, Net F/T, Motive)
// around it.
//
// Physics thread: every kChunkS of wall time it reads the robot's actual
// joints from the KUKA emulator's controller and, when they changed, ramps
// the physics servo to them over one RSI cycle (CellPhysics::SetJoints; the
// arm's low-pass, kArmSmoothingHz, smooths what is left of the steps),
// applies the probe motion
// and steps the physics by the wall time elapsed (at most kMaxChunkS per
// iteration). When stepping is slower than real time, simulated time falls
// behind instead of the thread spinning to catch up: real_time_factor()
// reports simulated seconds per wall second over the last second.
//
// The F/T and Motive emulators read the truth from a snapshot the physics
// thread publishes after each chunk (and after WithPhysics and
// SetProbeMotion), never from the physics itself: a device keeps its rate
// while physics steps, or is descheduled holding its lock. (The Net F/T
// emulator's thread stays at normal priority: SCHED_FIFO there made the
// twin's RSI replies late enough to stop RSI in 2 of 3 e2e jobs.)
#ifndef VISFORCE_SIM_REALTIME_CELL_H_
#define VISFORCE_SIM_REALTIME_CELL_H_

#include <Eigen/Geometry>
#include <atomic>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <thread>

#include "absl/base/thread_annotations.h"
#include "absl/functional/function_ref.h"
#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "sim/physics/cell_physics.h"
#include "sim/scenario.pb.h"
#include "sim/wire/kuka_rsi_emulator.h"
#include "sim/wire/motive_emulator.h"
#include "sim/wire/netft_emulator.h"
#include "sim/wire/truth_source.h"

namespace visforce::sim {

struct RealtimeCellOptions {
  std::string rsi_target = "127.0.0.1:49152";   // HOST:PORT, RSI goes there
  std::string netft_listen = "127.0.0.1:49153";  // HOST:PORT (port 0 = free)
  std::string natnet_listen = "127.0.0.1:1510";  // HOST:PORT (port 0 = free)
  // SCHED_FIFO priority of the RSI controller's thread; 0 = normal.
  int rsi_realtime_priority = 0;
};

// The probe pose as a function of the physics (read-only) and simulated
// time; std::nullopt leaves the probe where it is. Runs on the physics thread
// with the physics lock held: keep it short.
using ProbeMotion = std::function<std::optional<Eigen::Isometry3d>(
    const CellPhysics& physics, double t_s)>;

class RealtimeCell {
 public:
  static constexpr double kChunkS = 0.002;
  static constexpr double kMaxChunkS = 0.02;
  // The physics' arm low-pass (CellPhysics::SetArmSmoothing): the robot's
  // axes change every RSI cycle but reach the physics at a chunk's jittery
  // wall time, so without it the payload moves in steps and the F/T weld
  // rings (a 2 deg A1 move at 20 % read 3.6 kN; 64 N through it). Its lag,
  // 3 / (2 pi 50 Hz) = 9.5 ms, adds to the force loops' delay.
  static constexpr double kArmSmoothingHz = 50;

  // Builds the physics (validating the scenario: InvalidArgument naming the
  // field) and the device models; binds nothing, starts nothing.
  static absl::StatusOr<std::unique_ptr<RealtimeCell>> Create(
      const Scenario& scenario);
  ~RealtimeCell();
  RealtimeCell(const RealtimeCell&) = delete;
  RealtimeCell& operator=(const RealtimeCell&) = delete;

  // Binds the emulators' sockets and starts the threads. Unavailable with the
  // address if a port cannot be bound. Call once.
  absl::Status Start(const RealtimeCellOptions& options);
  // Stops and joins every thread; idempotent.
  void Stop();

  const Scenario& scenario() const { return scenario_; }

  // Runs `f` with the physics locked (no stepping meanwhile).
  void WithPhysics(absl::FunctionRef<void(CellPhysics&)> f);
  // Replaces the probe motion (empty = none) and applies it once now.
  void SetProbeMotion(ProbeMotion motion);

  double sim_time_s() const;
  double real_time_factor() const;

  // Null before Start.
  wire::KukaRsiEmulator* rsi() { return rsi_.get(); }
  wire::NetFtEmulator* netft() { return netft_.get(); }
  wire::MotiveEmulator* motive() { return motive_.get(); }
  // Bound addresses, HOST:PORT ("" before Start).
  const std::string& rsi_target() const { return rsi_target_; }
  const std::string& netft_address() const { return netft_address_; }
  const std::string& natnet_address() const { return natnet_address_; }

 private:
  RealtimeCell(const Scenario& scenario, std::unique_ptr<CellPhysics> physics,
               devices::RobotController robot, devices::FtSensor ft,
               devices::Tracker tracker);
  void Run();
  // Copies the physics into truth_ (mu_ held).
  void PublishTruth() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);

  const Scenario scenario_;
  mutable absl::Mutex mu_;
  std::unique_ptr<CellPhysics> physics_ ABSL_PT_GUARDED_BY(mu_);
  ProbeMotion probe_motion_ ABSL_GUARDED_BY(mu_);
  double real_time_factor_ ABSL_GUARDED_BY(mu_) = 0;
  wire::SnapshotTruthSource truth_;
  std::optional<devices::RobotController> robot_model_;
  std::optional<devices::FtSensor> ft_model_;
  std::optional<devices::Tracker> tracker_model_;
  std::unique_ptr<wire::KukaRsiEmulator> rsi_;
  std::unique_ptr<wire::NetFtEmulator> netft_;
  std::unique_ptr<wire::MotiveEmulator> motive_;
  std::string rsi_target_, netft_address_, natnet_address_;
  std::atomic<bool> stop_{false};
  std::thread thread_;
};

}  // namespace visforce::sim

#endif  // VISFORCE_SIM_REALTIME_CELL_H_
