// visforce-sensor: options, their checks, and the gRPC service.
#ifndef VISFORCE_SERVICES_SENSOR_SENSOR_SERVICE_H_
#define VISFORCE_SERVICES_SENSOR_SENSOR_SERVICE_H_

#include <atomic>
#include <memory>
#include <optional>
#include <thread>

#include "absl/base/thread_annotations.h"
#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "libs/drivers/netft/rdt_client.h"
#include "libs/force/payload.h"
#include "libs/force/wrench_window.h"
#include "libs/service_kit/metrics.h"
#include "libs/service_kit/service_host.h"
#include "libs/service_kit/service_main.h"
#include "services/sensor/sensor_options.pb.h"
#include "visforce/v1/sensor.grpc.pb.h"

namespace visforce::sensor {

// Built-in defaults: loopback addresses and the default ports of README.md.
SensorOptions DefaultOptions();

// Checked once at start-up; the message names the offending field.
absl::Status ValidateOptions(const SensorOptions& options);

// The SensorService handlers over an RDT stream from an ATI Net F/T (or the
// twin). The stream starts at construction and the client re-requests it
// whenever it stalls, so the service starts while the sensor is down.
class SensorServiceImpl final : public visforce::v1::SensorService::Service {
 public:
  SensorServiceImpl(const SensorOptions& options,
                    std::unique_ptr<drivers::netft::RdtClient> client,
                    service_kit::Metrics& metrics);
  ~SensorServiceImpl() override;
  void Shutdown();
  // Fed by the RDT client's receive thread.
  void OnSample(const drivers::netft::WrenchSample& sample);

  grpc::Status StreamWrench(
      grpc::ServerContext* context, const v1::StreamWrenchRequest* request,
      grpc::ServerWriter<v1::WrenchSample>* writer) override;
  grpc::Status GetWrench(grpc::ServerContext* context,
                         const v1::GetWrenchRequest* request,
                         v1::GetWrenchResponse* response) override;
  grpc::Status Tare(grpc::ServerContext* context,
                    const v1::TareRequest* request,
                    v1::TareResponse* response) override;
  grpc::Status IdentifyPayload(grpc::ServerContext* context,
                               const v1::IdentifyPayloadRequest* request,
                               v1::IdentifyPayloadResponse* response) override;
  grpc::Status SetPayload(grpc::ServerContext* context,
                          const v1::SetPayloadRequest* request,
                          v1::PayloadModel* response) override;
  grpc::Status GetPayload(grpc::ServerContext* context,
                          const v1::GetPayloadRequest* request,
                          v1::PayloadModel* response) override;
  grpc::Status GetStatus(grpc::ServerContext* context,
                         const v1::GetSensorStatusRequest* request,
                         v1::SensorStatus* response) override;

 private:
  // Raw readings (host bias not removed) over the coming `window_s`.
  absl::StatusOr<force::WrenchStats> Collect(grpc::ServerContext* context,
                                             double window_s);
  // Waits for a sample newer than `*seen`; false on shutdown, cancel or
  // when the monotonic clock passes `until_s`.
  bool WaitForSample(grpc::ServerContext* context, uint64_t* seen,
                     double until_s = 1e300);
  v1::WrenchSample ToProto(const force::TimedWrench& s) const
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // The sensor counts as connected while its newest sample is younger than
  // this (GetStatus, the gauge, the loss/recovery log).
  bool Connected(double now) const ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // Every 100 ms: the device_connected gauge, and one line on loss and one
  // on recovery (samples arrive on the RDT thread only while they flow).
  void WatchLink();

  const SensorOptions options_;
  std::unique_ptr<drivers::netft::RdtClient> client_;
  std::atomic<bool> stop_{false};
  std::thread watch_thread_;

  mutable absl::Mutex mu_;
  force::WrenchWindow samples_ ABSL_GUARDED_BY(mu_){2.0};  // last 2 s
  uint64_t generation_ ABSL_GUARDED_BY(mu_) = 0;
  geometry::Wrench host_bias_ ABSL_GUARDED_BY(mu_);
  std::optional<force::Payload> payload_ ABSL_GUARDED_BY(mu_);

  service_kit::Counter samples_total_;
  service_kit::Gauge force_norm_;
  service_kit::Gauge connected_;
};

// Builds the service and registers it with `host`.
absl::StatusOr<std::unique_ptr<service_kit::ServiceInstance>> Create(
    const SensorOptions& options, service_kit::ServiceHost& host);

}  // namespace visforce::sensor

#endif  // VISFORCE_SERVICES_SENSOR_SENSOR_SERVICE_H_
