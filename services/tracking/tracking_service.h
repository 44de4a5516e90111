// visforce-tracking: options, their checks, and the gRPC service.
#ifndef VISFORCE_SERVICES_TRACKING_TRACKING_SERVICE_H_
#define VISFORCE_SERVICES_TRACKING_TRACKING_SERVICE_H_

#include <atomic>
#include <map>
#include <memory>
#include <string>
#include <thread>

#include "absl/base/thread_annotations.h"
#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "libs/drivers/natnet/natnet_client.h"
#include "libs/service_kit/metrics.h"
#include "libs/service_kit/service_host.h"
#include "libs/service_kit/service_main.h"
#include "libs/tracking/link_monitor.h"
#include "libs/tracking/pose_window.h"
#include "services/tracking/tracking_options.pb.h"
#include "visforce/v1/tracking.grpc.pb.h"

namespace visforce::tracking {

// Built-in defaults: loopback addresses and the default ports of README.md.
TrackingOptions DefaultOptions();

// Checked once at start-up; the message names the offending field.
absl::Status ValidateOptions(const TrackingOptions& options);

// The TrackingService handlers over a NatNet link to Motive (or the twin).
// The link connects in the background and reconnects if frames stop, so
// the service starts (and answers UNAVAILABLE) while the tracker is down.
class TrackingServiceImpl final : public visforce::v1::TrackingService::Service {
 public:
  TrackingServiceImpl(const TrackingOptions& options,
                      service_kit::Metrics& metrics);
  ~TrackingServiceImpl() override;

  // Ends streams and the link thread (before the server waits for RPCs).
  void Shutdown();

  grpc::Status DefineRigidBody(grpc::ServerContext* context,
                               const v1::DefineRigidBodyRequest* request,
                               v1::RigidBodyDefinition* response) override;
  grpc::Status ListRigidBodies(grpc::ServerContext* context,
                               const v1::ListRigidBodiesRequest* request,
                               v1::ListRigidBodiesResponse* response) override;
  grpc::Status GetPose(grpc::ServerContext* context,
                       const v1::GetPoseRequest* request,
                       v1::GetPoseResponse* response) override;
  grpc::Status StreamPoses(grpc::ServerContext* context,
                           const v1::StreamPosesRequest* request,
                           grpc::ServerWriter<v1::PoseSample>* writer) override;
  grpc::Status StreamMarkers(
      grpc::ServerContext* context, const v1::StreamMarkersRequest* request,
      grpc::ServerWriter<v1::MarkerFrame>* writer) override;
  grpc::Status GetStatus(grpc::ServerContext* context,
                         const v1::GetTrackingStatusRequest* request,
                         v1::TrackingStatus* response) override;

 private:
  struct Body {
    v1::RigidBodyDefinition definition;
    PoseWindow window{10.0};
    // Host time of the newest valid pose; -1 before the first.
    double last_valid_time_s = -1;
  };

  void LinkLoop();
  void OnFrame(const drivers::natnet::FrameOfData& frame);
  // `definition` passed CheckRigidBody already: only the maps change here,
  // under the lock OnFrame needs.
  absl::Status AddBody(const v1::RigidBodyDefinition& definition)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  v1::PoseSample ToSample(const Body& body, const PoseSample& s) const;
  // Waits for a frame newer than `*seen`; false on shutdown, cancel or when
  // the monotonic clock passes `until_s`.
  bool WaitForFrame(grpc::ServerContext* context, uint64_t* seen,
                    double until_s = 1e300);

  const TrackingOptions options_;
  std::atomic<bool> stop_{false};
  std::thread link_thread_;

  mutable absl::Mutex mu_;
  std::map<std::string, Body> bodies_ ABSL_GUARDED_BY(mu_);
  std::map<int32_t, std::string> by_streaming_id_ ABSL_GUARDED_BY(mu_);
  std::unique_ptr<drivers::natnet::NatNetClient> client_ ABSL_GUARDED_BY(mu_);
  std::shared_ptr<const drivers::natnet::FrameOfData> last_frame_
      ABSL_GUARDED_BY(mu_);
  uint64_t frame_generation_ ABSL_GUARDED_BY(mu_) = 0;
  LinkMonitor link_ ABSL_GUARDED_BY(mu_);
  // Whether LinkLoop last saw the link live, and since when it is not
  // (for the one line logged on loss and on recovery).
  bool was_live_ = false;
  double lost_since_s_ = -1;

  service_kit::Counter frames_total_;
  service_kit::Counter frames_missing_total_;
  service_kit::Gauge connected_;
  service_kit::Histogram latency_;
};

// Builds the service and registers it with `host`.
absl::StatusOr<std::unique_ptr<service_kit::ServiceInstance>> Create(
    const TrackingOptions& options, service_kit::ServiceHost& host);

}  // namespace visforce::tracking

#endif  // VISFORCE_SERVICES_TRACKING_TRACKING_SERVICE_H_
