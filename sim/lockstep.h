// The cell twin in lockstep: physics and the three device models (robot
// controller, F/T sensor, tracker) stepped together on the caller's thread,
// with no sockets, no threads and no clock. Same scenario, seed and calls,
// same outputs (the devices draw from their own seeded streams, the physics
// is deterministic).
//
// Step() is one physics step. Before it, when an RSI cycle is due (every
// robot.rsi_cycle_s of simulated time, from t = 0) the controller's <Rob>
// telegram is produced and handed to the caller's RSI controller, whose
// answer (std::nullopt = no reply in time) ends the cycle; the physics servo
// then ramps to the robot's new actual joints over the cycle. After the
// step, an F/T record is sampled when one is due (every 1/sensor.rate_hz)
// and a tracker frame when one is due (every 1/tracker.frame_rate_hz).
// Outputs accumulate until taken.
#ifndef VISFORCE_SIM_LOCKSTEP_H_
#define VISFORCE_SIM_LOCKSTEP_H_

#include <functional>
#include <memory>
#include <optional>
#include <vector>

#include "absl/status/statusor.h"
#include "libs/drivers/netft/rdt_codec.h"
#include "libs/drivers/rsi/rsi_codec.h"
#include "sim/devices/ft_sensor.h"
#include "sim/devices/robot_controller.h"
#include "sim/devices/tracker.h"
#include "sim/physics/cell_physics.h"
#include "sim/scenario.pb.h"

namespace visforce::sim {

class LockstepCell {
 public:
  // The PC side of RSI: the reply to one telegram, or nullopt for none.
  using RsiController = std::function<std::optional<drivers::rsi::SensorReply>(
      const drivers::rsi::RobotState& telegram)>;

  // InvalidArgument naming the field for a bad scenario.
  static absl::StatusOr<std::unique_ptr<LockstepCell>> Create(
      const Scenario& scenario);

  // Unset: every cycle goes without reply (RSI stops after
  // max_late_replies cycles).
  void SetRsiController(RsiController controller) {
    controller_ = std::move(controller);
  }

  void Step();
  // Whole physics steps covering `seconds`.
  void StepFor(double seconds);

  double time_s() const { return physics_->time_s(); }
  CellPhysics& physics() { return *physics_; }
  const CellPhysics& physics() const { return *physics_; }
  const devices::RobotController& robot() const { return robot_; }
  devices::Tracker& tracker() { return tracker_; }
  devices::FtSensor& ft_sensor() { return ft_; }
  // The twin's errors (sim/twin_errors.h: the true robot, the true grasp,
  // the tracker's bias field), for tests that judge an estimate against
  // them or must start from a known true pose. A controller under test
  // must not read them.
  const TwinErrors& errors() const { return physics_->errors(); }

  std::vector<drivers::rsi::RobotState> TakeTelegrams() {
    return std::exchange(telegrams_, {});
  }
  std::vector<drivers::netft::RdtRecord> TakeFtRecords() {
    return std::exchange(ft_records_, {});
  }
  std::vector<devices::TrackerFrame> TakeTrackerFrames() {
    return std::exchange(frames_, {});
  }

 private:
  LockstepCell(std::unique_ptr<CellPhysics> physics,
               devices::RobotController robot, devices::FtSensor ft,
               devices::Tracker tracker, double tracker_period_s);

  std::unique_ptr<CellPhysics> physics_;
  devices::RobotController robot_;
  devices::FtSensor ft_;
  devices::Tracker tracker_;
  const double tracker_period_s_;
  RsiController controller_;
  long rsi_cycles_ = 0;
  long ft_samples_ = 0;
  long tracker_frames_ = 0;
  std::vector<drivers::rsi::RobotState> telegrams_;
  std::vector<drivers::netft::RdtRecord> ft_records_;
  std::vector<devices::TrackerFrame> frames_;
};

}  // namespace visforce::sim

#endif  // VISFORCE_SIM_LOCKSTEP_H_
