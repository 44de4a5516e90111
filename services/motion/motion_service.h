// visforce-motion: options, their checks, and the gRPC service.
//
// The service is the PC end of KUKA RSI (libs/drivers/rsi RsiServer): every
// controller telegram goes through libs/motion RsiControl, whose reply
// (the AK axis correction) goes straight back. The handlers read the state
// it keeps and queue commands into it; a watchdog thread fails a running
// move when the telegrams stop and copies the RSI link counters into the
// Prometheus metrics.
#ifndef VISFORCE_SERVICES_MOTION_MOTION_SERVICE_H_
#define VISFORCE_SERVICES_MOTION_MOTION_SERVICE_H_

#include <atomic>
#include <memory>
#include <optional>
#include <string>
#include <thread>

#include "absl/base/thread_annotations.h"
#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/time.h"
#include "libs/drivers/rsi/rsi_server.h"
#include "libs/motion/moves.h"
#include "libs/motion/rsi_control.h"
#include "libs/service_kit/config.h"
#include "libs/service_kit/metrics.h"
#include "libs/service_kit/service_host.h"
#include "libs/service_kit/service_main.h"
#include "services/motion/motion_options.pb.h"
#include "visforce/v1/motion.grpc.pb.h"

namespace visforce::motion {

// Built-in defaults: loopback addresses and the default ports of README.md.
MotionOptions DefaultOptions();

// What start-up parses out of MotionOptions and the service keeps.
struct ParsedOptions {
  service_kit::HostPort rsi_listen;  // rsi.listen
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
  grpc::Status Stop(grpc::ServerContext* context,
                    const v1::StopRequest* request,
                    v1::StopResponse* response) override;

 private:
  MotionServiceImpl(const MotionOptions& options,
                    std::unique_ptr<RsiControl> control,
                    service_kit::Metrics& metrics);
  // MoveJoints' work; its status is the RPC's, through ToGrpcStatus (the
  // response is filled in also when the move ends early).
  absl::Status DoMoveJoints(const v1::MoveJointsRequest& request,
                            grpc::ServerContext* context,
                            v1::MoveResult* response) ABSL_LOCKS_EXCLUDED(mu_);
  absl::StatusOr<drivers::rsi::SensorReply> OnTelegram(
      const drivers::rsi::RobotState& telegram);
  void Watchdog();
  void ExportCounters(const drivers::rsi::RsiServerCounters& c);
  bool ConnectedLocked(double now_s) const ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  v1::RobotState StateLocked(const drivers::rsi::RsiServerCounters& c) const
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // The state with fresh link counters (takes mu_).
  v1::RobotState State() const ABSL_LOCKS_EXCLUDED(mu_);

  const MotionOptions options_;
  const double cycle_s_;
  const double link_timeout_s_;
  std::unique_ptr<drivers::rsi::RsiServer> server_;
  std::string rsi_listen_address_;  // set once in Start
  std::atomic<bool> stop_{false};
  std::thread watchdog_;

  mutable absl::Mutex mu_;
  std::unique_ptr<RsiControl> control_ ABSL_GUARDED_BY(mu_);
  // Why the last Stop() was asked for (StopReason carries no text).
  std::string stop_note_ ABSL_GUARDED_BY(mu_);
  // The message of a move that ended.
  std::string MoveMessageLocked(const MoveSnapshot& move) const
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  void StopLocked(std::string note) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  uint64_t generation_ ABSL_GUARDED_BY(mu_) = 0;  // telegrams handled
  double last_receive_s_ ABSL_GUARDED_BY(mu_) = -1e9;  // monotonic
  // The two last RIst poses and their IPOCs, for V_tool.
  std::optional<drivers::rsi::CartesianPose> pose_, previous_pose_
      ABSL_GUARDED_BY(mu_);
  uint64_t pose_ipoc_ ABSL_GUARDED_BY(mu_) = 0;
  uint64_t previous_pose_ipoc_ ABSL_GUARDED_BY(mu_) = 0;
  std::string last_telegram_error_ ABSL_GUARDED_BY(mu_);

  // Metrics (thread-safe on their own).
  service_kit::CounterFamily moves_total_;
  service_kit::Counter telegrams_total_, late_replies_total_,
      off_cycle_total_, missed_cycles_total_, parse_errors_total_,
      stop_replies_total_, moves_done_total_, moves_failed_total_;
  service_kit::Gauge connected_gauge_, controller_late_gauge_;
  service_kit::Histogram turnaround_seconds_;
  drivers::rsi::RsiServerCounters exported_;  // watchdog thread only
};

// Builds the service, starts RSI and registers it with `host`; `parsed` is
// what ValidateOptions returned for `options`.
absl::StatusOr<std::unique_ptr<service_kit::ServiceInstance>> Create(
    const MotionOptions& options, const ParsedOptions& parsed,
    service_kit::ServiceHost& host);

}  // namespace visforce::motion

#endif  // VISFORCE_SERVICES_MOTION_MOTION_SERVICE_H_
