// The KUKA KR C4 side of RSI, as a pure model: one call per 4 ms
// interpolation cycle, no sockets, no threads, no clock.
//
// A cycle is two calls:
//   1. Telegram()  — the <Rob> telegram the controller sends at the start of
//      the cycle: RIst = FK(actual) and RSol = FK(commanded) as X_base_tool
//      (X_flange_tool from the scenario), AIPos = actual + seeded joint
//      noise, ASPos = commanded, Delay = late replies in this session, IPOC.
//   2. EndCycle(reply) — the <Sen> answer that arrived within the cycle
//      (nullptr when none did), then one servo step of rsi_cycle_s. IPOC then
//      advances by the cycle in milliseconds (KUKA's IPOC is a millisecond
//      timestamp).
//
// Correction semantics (the "absolute" AXISCORR mode of an RSI object setup,
// the same as libs/drivers/rsi/rsi_codec.h documents for the PC side):
//   commanded = start + AK
// where `start` is the actual axis position when RSI was switched on (at
// Create, or at Restart) and AK is the reply's axis correction (radians here,
// degrees on the wire). A reply without AK keeps the previous correction;
// a late or missing reply also keeps it (the controller holds the last
// setpoint). A Cartesian correction (RKorr) is not modelled: it is ignored
// and counted.
//
// Joint limits: a commanded position outside a joint's limits is clamped to
// the limit and counted as a joint-limit fault; with
// options.stop_on_joint_limit (default, as a KR C4's software limit switch
// does) RSI also stops.
//
// Servo: per joint, a first-order lag towards the commanded position with
// time constant servo_time_constant_s (0 = no lag), the step limited by the
// joint's max speed (libs/kinematics Kr210Parameters) times the cycle:
//   step = clamp((commanded - actual) * (1 - exp(-dt / tau)), ±v_max dt).
//
// Stopping: RSI stops (state kStopped, with a reason) after
// max_late_replies consecutive cycles without an on-time reply (a reply whose
// IPOC is not this cycle's counts as late), when a reply sets the Stop flag,
// on a joint-limit fault (see above) or on RequestStop(). On stopping the
// commanded position is set to the actual one, so the robot holds still;
// corrections are no longer applied. Restart() begins a new RSI session.
#ifndef VISFORCE_SIM_DEVICES_ROBOT_CONTROLLER_H_
#define VISFORCE_SIM_DEVICES_ROBOT_CONTROLLER_H_

#include <Eigen/Geometry>
#include <cstdint>
#include <random>
#include <string>

#include "absl/status/statusor.h"
#include "libs/drivers/rsi/rsi_codec.h"
#include "libs/kinematics/kr210.h"
#include "sim/cell_truth.h"
#include "sim/scenario.pb.h"

namespace visforce::sim::devices {

enum class RsiState { kRunning, kStopped };

enum class StopReason {
  kNone,
  kStopFlag,            // a reply set <Stop>1</Stop>
  kTooManyLateReplies,  // max_late_replies consecutive late replies
  kJointLimit,          // a correction beyond a joint limit
  kRequested,           // RequestStop() (operator, E-stop in the twin)
};
const char* StopReasonName(StopReason reason);

struct RobotControllerOptions {
  // IPOC of the first telegram (any value; a real controller's is a
  // millisecond timestamp).
  uint64_t initial_ipoc = 1000000;
  bool stop_on_joint_limit = true;
  kinematics::Kr210Parameters kinematics;
};

struct RobotControllerStatus {
  RsiState state = RsiState::kRunning;
  StopReason stop_reason = StopReason::kNone;
  std::string stop_message;   // for a person: why and which cycle / joint
  double time_s = 0;          // cycles * rsi_cycle_s since Create
  uint64_t ipoc = 0;          // of the current (next) telegram
  uint64_t cycles = 0;        // EndCycle calls
  uint64_t replies = 0;       // on-time replies
  uint64_t late_replies = 0;  // cycles without an on-time reply (total)
  uint32_t consecutive_late_replies = 0;
  // Late replies in this RSI session (the telegrams' <Delay>; a restart
  // clears it, as a new RSI session on a KR C4 does).
  uint64_t session_late_replies = 0;
  uint64_t wrong_ipoc_replies = 0;  // included in late_replies
  uint64_t joint_limit_faults = 0;
  uint64_t ignored_cartesian_corrections = 0;
  std::string last_fault;
  geometry::Joints start{};       // axis positions at RSI start, rad
  geometry::Joints correction{};  // last applied AK, rad
  geometry::Joints commanded{};   // rad
  geometry::Joints actual{};      // rad (true, without the reported noise)
};

class RobotController {
 public:
  // Checks the model: rsi_cycle_s > 0, servo_time_constant_s >= 0,
  // joint_stddev_rad >= 0 (all finite), max_late_replies >= 1, initial
  // joints (6, finite, within the limits), X_flange_tool rigid (unset =
  // identity). `seed` is the scenario seed.
  static absl::StatusOr<RobotController> Create(
      const RobotModel& model, uint64_t seed,
      const RobotControllerOptions& options = {});

  // The telegram of the current cycle. Draws the AIPos noise, so two calls
  // in one cycle differ in AIPos only.
  drivers::rsi::RobotState Telegram();

  // Ends the current cycle; `reply` is the answer received within it or
  // nullptr. Returns the state after the cycle.
  RsiState EndCycle(const drivers::rsi::SensorReply* reply);

  void RequestStop(const std::string& why);
  // A new RSI session after a stop: start = actual, correction = 0, late
  // count reset. No-op while RSI runs (re-basing a running session would
  // make the robot jump by the correction).
  void Restart();

  const RobotControllerStatus& status() const { return status_; }
  const geometry::Joints& actual() const { return status_.actual; }
  const geometry::Joints& commanded() const { return status_.commanded; }
  bool running() const { return status_.state == RsiState::kRunning; }
  double cycle_s() const { return cycle_s_; }
  const Eigen::Isometry3d& X_flange_tool() const { return X_flange_tool_; }
  const kinematics::Kr210Kinematics& kinematics() const { return kin_; }

  // X_base_tool at `q` (FK with the scenario's tool).
  Eigen::Isometry3d X_base_tool(const geometry::Joints& q) const;

 private:
  RobotController(const RobotModel& model, uint64_t seed,
                  const RobotControllerOptions& options,
                  kinematics::Kr210Kinematics kin,
                  const Eigen::Isometry3d& X_flange_tool,
                  const geometry::Joints& initial);
  void Stop(StopReason reason, const std::string& message);
  void ApplyCorrection(const drivers::rsi::AxisVector& ak);
  void ServoStep();

  RobotControllerOptions options_;
  kinematics::Kr210Kinematics kin_;
  Eigen::Isometry3d X_flange_tool_;
  double cycle_s_;
  uint64_t cycle_ms_;
  double tau_s_;
  double joint_stddev_rad_;
  uint32_t max_late_replies_;
  std::mt19937 rng_;
  RobotControllerStatus status_;
};

}  // namespace visforce::sim::devices

#endif  // VISFORCE_SIM_DEVICES_ROBOT_CONTROLLER_H_
