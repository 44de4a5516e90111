// visforce-motion: options, their checks, and the gRPC service.
//
// The service is the PC end of KUKA RSI (libs/drivers/rsi RsiServer). Real
// time is kept by ownership, not by locks:
//  - the RSI thread owns libs/motion RsiControl: every telegram takes the
//    latest wrench and guidance samples from DeviceStreams' slots (SeqLock)
//    with their ages, takes a prepared command from a Mailbox (or a stop
//    request from an atomic), steps the control and answers; it publishes
//    the ControlSnapshot through a SeqLock and wakes the publisher thread
//    (Wakeup). It takes no lock a non-RT thread holds, does not allocate
//    and does not log in a steady cycle;
//  - gRPC handlers validate and Prepare* laws off that thread (they may
//    allocate), post them, and wait on the state the publisher copies;
//  - the publisher thread copies each published snapshot for the handlers
//    (StreamState, GetState, move waiters), drains the motion records and
//    the per-cycle numbers (ages, turnaround) into the Approach/Insert
//    streams and the metrics, frees laws the RSI thread retired, and plays
//    the watchdog: with no telegram for rsi.link_timeout_s it fails a
//    running motion (it may step in only while the RSI thread is not
//    inside the control; a telegram arriving meanwhile is answered with
//    the previous reply, the same AK).
#ifndef VISFORCE_SERVICES_MOTION_MOTION_SERVICE_H_
#define VISFORCE_SERVICES_MOTION_MOTION_SERVICE_H_

#include <array>
#include <atomic>
#include <deque>
#include <memory>
#include <optional>
#include <string>
#include <thread>

#include "absl/base/thread_annotations.h"
#include "absl/functional/function_ref.h"
#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/time.h"
#include "libs/drivers/rsi/rsi_server.h"
#include "libs/motion/approach.h"
#include "libs/motion/insert.h"
#include "libs/motion/moves.h"
#include "libs/motion/rsi_control.h"
#include "libs/realtime/mailbox.h"
#include "libs/realtime/seqlock.h"
#include "libs/realtime/spsc_ring.h"
#include "libs/realtime/wakeup.h"
#include "libs/service_kit/config.h"
#include "libs/service_kit/metrics.h"
#include "libs/service_kit/service_host.h"
#include "libs/service_kit/service_main.h"
#include "services/motion/device_streams.h"
#include "services/motion/motion_options.pb.h"
#include "visforce/v1/calibration.grpc.pb.h"
#include "visforce/v1/motion.grpc.pb.h"
#include "visforce/v1/sensor.grpc.pb.h"

namespace visforce::motion {

// Built-in defaults: loopback addresses and the default ports of README.md.
MotionOptions DefaultOptions();

// What start-up parses out of MotionOptions and the service keeps.
struct ParsedOptions {
  service_kit::HostPort rsi_listen;  // rsi.listen
  Eigen::Isometry3d X_flange_tool = Eigen::Isometry3d::Identity();
  Eigen::Isometry3d X_flange_sensor = Eigen::Isometry3d::Identity();
};

// What the RSI thread publishes after every telegram (trivially copyable).
struct RtPublished {
  ControlSnapshot control;
  uint64_t generation = 0;       // telegrams handled
  double receive_s = -1e9;       // monotonic arrival of the last telegram
  uint64_t command_seq = 0;      // the last command the RSI thread took
  uint64_t command_move_id = 0;  // Start's answer to it (0 = refused)
  // The two last RIst poses and their IPOCs, for V_tool.
  bool has_pose = false, has_previous_pose = false;
  drivers::rsi::CartesianPose pose, previous_pose;
  uint64_t pose_ipoc = 0, previous_pose_ipoc = 0;
};

// A prepared law for the RSI thread; comes back (holding the law Start
// retired) through a ring to be freed off it.
struct RtCommand {
  uint64_t seq = 0;
  std::unique_ptr<MotionLaw> law;
};

// Numbers of one cycle for the metrics (RSI thread -> publisher).
struct CycleStat {
  double wrench_age_s = -1;  // < 0: no sample
  double pose_age_s = -1;
  double turnaround_s = -1;  // < 0: not a reply record
};

// Checked once at start-up (the message names the offending field); returns
// what it parsed, for Create, so nothing is parsed twice.
absl::StatusOr<ParsedOptions> ValidateOptions(const MotionOptions& options);

class MotionServiceImpl final : public visforce::v1::MotionService::Service {
 public:
  // Binds rsi.listen (`parsed`, from ValidateOptions(options)) and starts
  // answering the controller. UNAVAILABLE if the port cannot be bound.
  static absl::StatusOr<std::unique_ptr<MotionServiceImpl>> Start(
      const MotionOptions& options, const ParsedOptions& parsed,
      service_kit::Metrics& metrics);
  ~MotionServiceImpl() override;

  // Subscribes to sensor's wrench and tracking's poses (they connect and
  // reconnect in the background); until then the cycle sees no samples.
  void StartStreams() { streams_->Start(); }

  // Stops a running move, then the watchdog and the RSI server; idempotent.
  void Shutdown();
  // rsi.listen's host with the port bound (useful with port 0).
  const std::string& rsi_listen_address() const { return rsi_listen_address_; }

  grpc::Status GetState(grpc::ServerContext* context,
                        const v1::GetStateRequest* request,
                        v1::RobotState* response) override;
  grpc::Status StreamState(grpc::ServerContext* context,
                           const v1::StreamStateRequest* request,
                           grpc::ServerWriter<v1::RobotState>* writer) override;
  grpc::Status MoveJoints(grpc::ServerContext* context,
                          const v1::MoveJointsRequest* request,
                          v1::MoveResult* response) override;
  grpc::Status MoveLinear(grpc::ServerContext* context,
                          const v1::MoveLinearRequest* request,
                          v1::MoveResult* response) override;
  grpc::Status ExecuteTrajectory(grpc::ServerContext* context,
                                 const v1::ExecuteTrajectoryRequest* request,
                                 v1::MoveResult* response) override;
  grpc::Status Approach(grpc::ServerContext* context,
                        const v1::ApproachRequest* request,
                        grpc::ServerWriter<v1::ApproachEvent>* writer) override;
  grpc::Status Insert(grpc::ServerContext* context,
                      const v1::InsertRequest* request,
                      grpc::ServerWriter<v1::InsertEvent>* writer) override;
  grpc::Status Stop(grpc::ServerContext* context,
                    const v1::StopRequest* request,
                    v1::StopResponse* response) override;

 private:
  MotionServiceImpl(const MotionOptions& options,
                    std::unique_ptr<RsiControl> control,
                    service_kit::Metrics& metrics);
  // MoveJoints' / MoveLinear's / ExecuteTrajectory's work; the status is
  // the RPC's, through ToGrpcStatus (the response is filled in also when
  // the move ends early).
  absl::Status DoMoveJoints(const v1::MoveJointsRequest& request,
                            grpc::ServerContext* context,
                            v1::MoveResult* response);
  absl::Status DoMoveLinear(const v1::MoveLinearRequest& request,
                            grpc::ServerContext* context,
                            v1::MoveResult* response);
  absl::Status DoExecuteTrajectory(const v1::ExecuteTrajectoryRequest& request,
                                   grpc::ServerContext* context,
                                   v1::MoveResult* response);
  absl::Status DoApproach(const v1::ApproachRequest& request,
                          grpc::ServerContext* context,
                          grpc::ServerWriter<v1::ApproachEvent>* writer);
  absl::Status DoInsert(const v1::InsertRequest& request,
                        grpc::ServerContext* context,
                        grpc::ServerWriter<v1::InsertEvent>* writer);
  // The payload model from sensor's GetPayload (at command time).
  absl::StatusOr<force::Payload> GetPayload();
  // The hand-eye (X_world_base, X_tool_eebody) of calibration record `id`,
  // or the active one when `id` is empty (at command time).
  struct HandEye {
    Eigen::Isometry3d X_world_base;
    Eigen::Isometry3d X_tool_eebody;
  };
  absl::StatusOr<HandEye> GetHandEye(const std::string& id);
  // StartLaw for a Cartesian law: the tool check first.
  absl::StatusOr<uint64_t> StartCartesianLaw(
      absl::FunctionRef<
          absl::StatusOr<std::unique_ptr<MotionLaw>>(const ControlSnapshot&)>
          prepare) ABSL_LOCKS_EXCLUDED(mu_, command_mu_);
  // The index the next record will have (take it before starting a law
  // whose records are to be streamed).
  uint64_t RecordCursor() ABSL_LOCKS_EXCLUDED(mu_);
  // Hands move `id`'s records from `cursor` on to `emit` until the move
  // ends, stopping it if the caller goes away (nothing more is emitted
  // then; `what` names the RPC in the stop note); returns how it ended.
  MoveSnapshot StreamRecords(uint64_t id, uint64_t cursor,
                             absl::string_view what,
                             grpc::ServerContext* context,
                             absl::FunctionRef<void(const MotionRecord&)> emit)
      ABSL_LOCKS_EXCLUDED(mu_);
  // Prepares a law from the published state (`prepare` gets it), starts it
  // on the RSI thread and returns its move id; FailedPrecondition when RSI
  // is not connected or the RSI thread refused it (naming why).
  absl::StatusOr<uint64_t> StartLaw(
      absl::FunctionRef<
          absl::StatusOr<std::unique_ptr<MotionLaw>>(const ControlSnapshot&)>
          prepare) ABSL_LOCKS_EXCLUDED(mu_, command_mu_);
  // Waits for move `id` to end (stopping it if the caller goes away), then
  // fills `response`; OK when done, ABORTED saying why otherwise.
  // `what` is the RPC, `detail` follows the id in the message.
  absl::Status WaitForMove(absl::string_view what, absl::string_view detail,
                           uint64_t id, grpc::ServerContext* context,
                           v1::MoveResult* response) ABSL_LOCKS_EXCLUDED(mu_);
  // Asks the RSI thread for a decelerating stop of the running motion.
  void RequestStop(std::string note) ABSL_LOCKS_EXCLUDED(mu_);

  // RSI thread.
  absl::StatusOr<drivers::rsi::SensorReply> OnTelegram(
      const drivers::rsi::RobotState& telegram);
  void OnReply(absl::Duration turnaround);
  // RSI thread or the publisher while it owns the control.
  void PublishRt();

  // Publisher thread.
  void Publisher();
  void Drain();
  void ExportCounters(const drivers::rsi::RsiServerCounters& c);

  bool ConnectedLocked(double now_s) const ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  v1::RobotState StateLocked(const drivers::rsi::RsiServerCounters& c) const
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // The state with fresh link counters (takes mu_).
  v1::RobotState State() const ABSL_LOCKS_EXCLUDED(mu_);
  // The running motion or one of the last that ended.
  std::optional<MoveSnapshot> FindMoveLocked(uint64_t id) const
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // The message of a move that ended.
  std::string MoveMessageLocked(const MoveSnapshot& move) const
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  absl::Status NotConnectedLocked(double now_s) const
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);

  const MotionOptions options_;
  const double cycle_s_;
  const double link_timeout_s_;
  std::unique_ptr<drivers::rsi::RsiServer> server_;
  std::string rsi_listen_address_;  // set once in Start
  std::unique_ptr<DeviceStreams> streams_;
  std::unique_ptr<v1::SensorService::Stub> sensor_stub_;
  std::unique_ptr<v1::CalibrationService::Stub> calibration_stub_;
  std::atomic<bool> stop_{false};
  std::thread publisher_;

  // --- Owned by the RSI thread (or the publisher while owner_ says so).
  enum Owner : int { kFree = 0, kRsi = 1, kWatchdog = 2 };
  std::atomic<int> owner_{kFree};
  const std::unique_ptr<RsiControl> control_;
  RtPublished rt_;  // what the owner last published
  drivers::rsi::SensorReply last_reply_;
  CycleStat cycle_stat_;  // of the telegram being answered
  // --- Hand-offs.
  realtime::Mailbox<RtCommand> commands_;
  std::atomic<int> stop_request_{0};  // 1 + StopReason, 0 = none
  realtime::SeqLock<RtPublished> published_rt_;
  realtime::Wakeup wakeup_;
  realtime::SpscRing<std::unique_ptr<RtCommand>> retired_{64};
  realtime::SpscRing<CycleStat> cycle_stats_{4096};

  // Handlers post one command at a time (never held by the RSI thread).
  absl::Mutex command_mu_ ABSL_ACQUIRED_BEFORE(mu_);
  uint64_t next_command_seq_ ABSL_GUARDED_BY(command_mu_) = 1;

  // --- The publisher's copy, for the handlers.
  mutable absl::Mutex mu_;
  RtPublished published_ ABSL_GUARDED_BY(mu_);
  uint64_t generation_ ABSL_GUARDED_BY(mu_) = 0;         // telegrams handled
  std::deque<MoveSnapshot> ended_ ABSL_GUARDED_BY(mu_);  // last kHistory
  // Why the last Stop() was asked for (StopReason carries no text).
  std::string stop_note_ ABSL_GUARDED_BY(mu_);
  // Motion records drained from the control (Approach/Insert events):
  // records_[i] has index records_base_ + i.
  std::deque<MotionRecord> records_ ABSL_GUARDED_BY(mu_);
  uint64_t records_base_ ABSL_GUARDED_BY(mu_) = 0;

  // Metrics (thread-safe on their own; observed by the publisher).
  service_kit::CounterFamily moves_total_, stops_total_;
  service_kit::Counter telegrams_total_, late_replies_total_, off_cycle_total_,
      missed_cycles_total_, parse_errors_total_, stop_replies_total_,
      moves_done_total_, moves_failed_total_;
  service_kit::Gauge connected_gauge_, device_connected_gauge_,
      controller_late_gauge_;
  // The link as the publisher last saw it (one line on loss and recovery).
  bool was_connected_ = false;  // publisher thread only
  double lost_since_s_ = -1;    // publisher thread only
  // StreamState sends a state at least this often while RSI is down.
  static constexpr double kIdleStateInterval_s = 0.5;
  service_kit::Histogram turnaround_seconds_, wrench_age_seconds_,
      pose_age_seconds_;
  // Publisher thread only.
  drivers::rsi::RsiServerCounters exported_;
  std::array<uint64_t, kStopReasonCount> exported_stops_{};
};

// Builds the service, starts RSI and registers it with `host`; `parsed` is
// what ValidateOptions returned for `options`.
absl::StatusOr<std::unique_ptr<service_kit::ServiceInstance>> Create(
    const MotionOptions& options, const ParsedOptions& parsed,
    service_kit::ServiceHost& host);

}  // namespace visforce::motion

#endif  // VISFORCE_SERVICES_MOTION_MOTION_SERVICE_H_
