// The lockstep twin (sim/lockstep.h) driven by libs/motion's RsiControl the
// way visforce-motion drives the real cell: at every telegram the latest F/T
// record and the latest tracker frame that would have arrived by then go
// into CycleInputs with their ages, so the control laws see the same
// latency as in the service (sensor sampling at its rate, the tracker's
// exposure-to-transmit latency, a transport delay per stream). For tests
// and benches of the control laws against the twin's truth.
//
// Ages: a wrench sampled at t_s reaches the slot at t_s + wrench_transport_s
// and is used by a telegram at t with age t - t_s; a tracker frame exposed
// at t_e is sent at t_e + latency and reaches the slot wrench_transport_s
// later, and its age at use is t - t_e (the measurement's age, the tracker's
// latency included: Motive reports it in every frame).
#ifndef VISFORCE_SIM_LOCKSTEP_MOTION_H_
#define VISFORCE_SIM_LOCKSTEP_MOTION_H_

#include <deque>
#include <functional>
#include <memory>
#include <optional>
#include <vector>

#include "absl/status/statusor.h"
#include "libs/force/payload.h"
#include "libs/motion/cell_model.h"
#include "libs/motion/motion_law.h"
#include "libs/motion/rsi_control.h"
#include "sim/lockstep.h"
#include "sim/scenario.pb.h"

namespace visforce::sim {

struct LockstepMotionOptions {
  // Sensor UDP -> the service's slot (the measured p50 0.23 ms).
  double wrench_transport_s = 0.0002;
  // Tracker NatNet -> the slot.
  double pose_transport_s = 0.0003;
};

class LockstepMotion {
 public:
  // `control` options with their cell model; use CellModelFromScenario for
  // the scenario's own cell.
  static absl::StatusOr<std::unique_ptr<LockstepMotion>> Create(
      const Scenario& scenario, const motion::RsiControlOptions& control,
      const LockstepMotionOptions& options = {});

  // A trial's cell: the scenario reseeded with `seed` (0 keeps its own),
  // motion's cell model from it (CellModelFromScenario), stepped until the
  // first telegrams have started the RSI session. scenario() is the
  // reseeded one.
  static absl::StatusOr<std::unique_ptr<LockstepMotion>> CreateForTrial(
      const Scenario& scenario, uint64_t seed);

  // What a correctly configured motion knows of the scenario's cell: the
  // robot's tool, the sensor's mount and gravity in base.
  static motion::CellModel CellModelFromScenario(const Scenario& scenario);
  // The payload model sensor's IdentifyPayload would store: the workpiece's
  // mass and centre of mass in "sensor", the sensor's bias; the centre of
  // mass at the scenario's nominal grasp, or at `X_tool_workpiece` (the
  // twin's true grasp, what an identification on the twin measures).
  static force::Payload PayloadFromScenario(
      const Scenario& scenario,
      const Eigen::Isometry3d* X_tool_workpiece = nullptr);

  LockstepCell& cell() { return *cell_; }
  CellPhysics& physics() { return cell_->physics(); }
  motion::RsiControl& control() { return *control_; }
  const Scenario& scenario() const { return scenario_; }

  // One RSI cycle of simulated time (the telegram at its start answered).
  void Cycle();
  void StepFor(double seconds);

  // Prepares nothing: starts a prepared law. 0 with the refusal in the
  // snapshot, or the move id.
  uint64_t Start(std::unique_ptr<motion::MotionLaw> law);
  // MoveJoints at `speed_fraction` to the encoder joints that put the
  // twin's TRUE workpiece at X_mount_workpiece (the true robot kinematics
  // and the true grasp): a test's way to start from a known true pose; the
  // services never have it. Waits until it ended (max_s simulated).
  absl::Status MoveTrueWorkpieceTo(const Eigen::Isometry3d& X_mount_workpiece,
                                   double speed_fraction, double max_s = 60);
  // The same pose reached by MoveLinear at `speed_mps` (a straight tool
  // line: a joint move's curve rubs pins that are already in their holes).
  absl::Status MoveTrueWorkpieceLinearTo(
      const Eigen::Isometry3d& X_mount_workpiece, double speed_mps,
      double max_s = 60);

  // The controller's own (nominal-kinematics) tool pose at the encoder
  // joints that put the TRUE workpiece at X_mount_workpiece: what RIst will
  // read once the workpiece is there (the robot's absolute error and the
  // grasp offset folded in). A test's truth; the services never have it.
  absl::StatusOr<Eigen::Isometry3d> ToolPoseReadForTrue(
      const Eigen::Isometry3d& X_mount_workpiece) const;

  // Cycles until the running motion ends or `max_s` of simulated time
  // passed; true if it ended.
  bool RunUntilEnded(double max_s);

  // Called after every cycle (the telegram answered, the physics stepped
  // through the cycle), for measurements against the truth.
  void SetObserver(std::function<void(LockstepMotion&)> observer) {
    observer_ = std::move(observer);
  }

  // Fault injection: no new F/T records reach motion (the stream stalls);
  // no reply goes back to the controller (the RSI link is down).
  void SetWrenchStalled(bool stalled) { wrench_stalled_ = stalled; }
  void SetRsiLinkDown(bool down) { rsi_down_ = down; }

  // The twin's true contact wrench on the workpiece (CellPhysics
  // F_contact_tool: at the tool origin, in "tool") over the last cycle: the
  // mean of its physics steps, and the step with the largest |F|.
  const geometry::Wrench& cycle_contact_mean() const { return contact_mean_; }
  const geometry::Wrench& cycle_contact_max() const { return contact_max_; }
  // Whether a step of the last cycle carried more than 5 N of contact, and
  // then its steps without contact (|F| < 0.5 N; 0 when not loaded): the
  // contact chattering (bouncing on and off within the 4 ms cycle) rather
  // than resting.
  bool cycle_loaded() const { return loaded_; }
  int cycle_contact_free_steps() const { return contact_free_steps_; }

  // Records drained from the control's ring so far.
  const std::vector<motion::MotionRecord>& records() const {
    return records_;
  }
  void ClearRecords() { records_.clear(); }
  // The inputs of the last telegram.
  const motion::CycleInputs& last_inputs() const { return last_inputs_; }
  uint64_t untrusted_telegrams() const { return untrusted_; }

 private:
  LockstepMotion(const Scenario& scenario, std::unique_ptr<LockstepCell> cell,
                 std::unique_ptr<motion::RsiControl> control,
                 const LockstepMotionOptions& options);
  std::optional<drivers::rsi::SensorReply> OnTelegram(
      const drivers::rsi::RobotState& telegram);
  void GatherInputs(double t_s);
  absl::StatusOr<geometry::Joints> EncoderJointsForTrue(
      const Eigen::Isometry3d& X_mount_workpiece) const;
  // Starts `law` and runs it to its end; `what` names it in errors.
  absl::Status RunPrepared(
      absl::StatusOr<std::unique_ptr<motion::MotionLaw>> law, const char* what,
      double max_s);

  Scenario scenario_;
  std::unique_ptr<LockstepCell> cell_;
  std::unique_ptr<motion::RsiControl> control_;
  LockstepMotionOptions options_;
  drivers::netft::CountsConversion conversion_;
  double ft_period_s_ = 0.001;
  double tracker_latency_s_ = 0;
  struct PendingFrame {
    double arrival_s = 0;
    devices::TrackerFrame frame;
  };
  std::deque<PendingFrame> frames_;
  struct PendingWrench {
    double sample_s = 0;
    drivers::netft::RdtRecord record;
  };
  std::deque<PendingWrench> wrenches_;
  motion::CycleInputs inputs_;  // ages hold the sample times
  motion::CycleInputs last_inputs_;
  double last_telegram_s_ = 0;
  std::function<void(LockstepMotion&)> observer_;
  std::vector<motion::MotionRecord> records_;
  std::vector<std::unique_ptr<motion::MotionLaw>> retired_;
  geometry::Wrench contact_mean_;
  geometry::Wrench contact_max_;
  bool loaded_ = false;
  int contact_free_steps_ = 0;
  bool wrench_stalled_ = false;
  bool rsi_down_ = false;
  uint64_t untrusted_ = 0;
};

}  // namespace visforce::sim

#endif  // VISFORCE_SIM_LOCKSTEP_MOTION_H_
