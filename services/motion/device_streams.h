// visforce-motion's subscriptions to the devices its laws read: sensor's
// StreamWrench (every F/T sample) and tracking's StreamPoses (the guidance
// body, every tracker frame). Each stream has one thread that keeps the
// latest sample in a slot (realtime::SeqLock) with its arrival time here;
// the RSI thread reads the slots without blocking or allocating and uses
// each sample's age at the telegram. A stream that drops or cannot be
// opened is retried with backoff (0.1 s doubling to 2 s); meanwhile its
// slot ages, so the laws' monitors (wrench_stale, tracking_stale) stop any
// motion that needs it.
#ifndef VISFORCE_SERVICES_MOTION_DEVICE_STREAMS_H_
#define VISFORCE_SERVICES_MOTION_DEVICE_STREAMS_H_

#include <atomic>
#include <cstdint>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "absl/functional/function_ref.h"
#include "absl/synchronization/mutex.h"
#include "absl/synchronization/notification.h"
#include "grpcpp/client_context.h"
#include "grpcpp/support/sync_stream.h"
#include "libs/motion/motion_types.h"
#include "libs/realtime/seqlock.h"
#include "libs/service_kit/metrics.h"

namespace visforce::motion {

// The latest F/T sample: sensor's F_sensor (its host bias removed, payload
// gravity included), in "sensor".
struct WrenchSlot {
  bool has = false;
  Vec3 force_n{};
  Vec3 torque_nm{};
  double arrival_s = 0;   // service_kit::MonotonicSeconds() at receipt here
  uint64_t sequence = 0;  // RDT sequence
  uint32_t status_word = 0;
};

// The latest tracker frame of the guidance body.
struct PoseSlot {
  bool has = false;
  bool valid = false;  // tracking_valid and a pose
  PoseValue X_world_body;
  double arrival_s = 0;
  uint64_t frame = 0;
};

struct DeviceStreamsOptions {
  std::string sensor_address;
  std::string tracking_address;
  std::string guidance_body = "ee_body";
};

class DeviceStreams {
 public:
  // Empty slots, nothing subscribed until Start().
  DeviceStreams(const DeviceStreamsOptions& options,
                service_kit::Metrics& metrics);
  ~DeviceStreams();

  // Starts both subscriptions (they connect in the background); once.
  void Start();

  // Ends both streams and joins their threads; idempotent.
  void Shutdown();

  // Any thread, real-time safe.
  const realtime::SeqLock<WrenchSlot>& wrench() const { return wrench_; }
  const realtime::SeqLock<PoseSlot>& pose() const { return pose_; }
  bool wrench_connected() const { return wrench_connected_.load(); }
  bool pose_connected() const { return pose_connected_.load(); }
  const DeviceStreamsOptions& options() const { return options_; }

 private:
  void RunWrench();
  void RunPose();
  // Between attempts; false once shut down.
  bool Backoff(double* delay_s);
  // One subscription, resubscribing with backoff until Shutdown.
  template <typename Sample>
  void Run(
      const std::string& what, const std::string& address,
      std::atomic<bool>& connected, service_kit::Counter& reconnects,
      absl::FunctionRef<std::unique_ptr<grpc::ClientReaderInterface<Sample>>(
          grpc::ClientContext*)>
          open,
      absl::FunctionRef<void(const Sample&, double arrival_s)> on_sample);
  // Registers the context of the open call so Shutdown can cancel it.
  void Open(grpc::ClientContext* context);

  const DeviceStreamsOptions options_;
  realtime::SeqLock<WrenchSlot> wrench_;
  realtime::SeqLock<PoseSlot> pose_;
  std::atomic<bool> wrench_connected_{false}, pose_connected_{false};
  absl::Notification stop_;
  absl::Mutex mu_;
  std::vector<grpc::ClientContext*> open_ ABSL_GUARDED_BY(mu_);
  service_kit::CounterFamily reconnects_;
  service_kit::Counter wrench_reconnects_, pose_reconnects_;
  std::thread wrench_thread_, pose_thread_;
};

}  // namespace visforce::motion

#endif  // VISFORCE_SERVICES_MOTION_DEVICE_STREAMS_H_
