#include "services/motion/device_streams.h"

#include <algorithm>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/time/time.h"
#include "libs/geometry/proto_conversions.h"
#include "libs/service_kit/clock.h"
#include "libs/service_kit/grpc_client_env.h"
#include "spdlog/spdlog.h"
#include "visforce/v1/sensor.grpc.pb.h"
#include "visforce/v1/tracking.grpc.pb.h"

namespace visforce::motion {
namespace {

constexpr double kFirstBackoffS = 0.1;
constexpr double kMaxBackoffS = 2.0;

// Logs a stream's state changes once each (not every retry).
class StreamLog {
 public:
  StreamLog(std::string what, std::string address)
      : what_(std::move(what)), address_(std::move(address)) {}
  void Up() {
    if (up_) return;
    up_ = true;
    spdlog::info("{} from {}: streaming", what_, address_);
  }
  void Down(const grpc::Status& status) {
    if (!up_ && warned_) return;
    spdlog::warn(
        "{} from {}: {} ({}); retrying with backoff, motions that "
        "need it stop meanwhile",
        what_, address_, up_ ? "stream ended" : "cannot subscribe",
        status.error_message().empty() ? "no message" : status.error_message());
    up_ = false;
    warned_ = true;
  }

 private:
  std::string what_, address_;
  bool up_ = false, warned_ = false;
};

}  // namespace

DeviceStreams::DeviceStreams(const DeviceStreamsOptions& options,
                             service_kit::Metrics& metrics)
    : options_(options),
      reconnects_(metrics.AddCounter(
          "stream_reconnects_total",
          "Device stream (re)subscriptions after a drop or a failed "
          "attempt.")),
      wrench_reconnects_(reconnects_.With({{"stream", "wrench"}})),
      pose_reconnects_(reconnects_.With({{"stream", "pose"}})) {}

void DeviceStreams::Start() {
  if (wrench_thread_.joinable() || stop_.HasBeenNotified()) return;
  wrench_thread_ = std::thread([this] { RunWrench(); });
  pose_thread_ = std::thread([this] { RunPose(); });
}

DeviceStreams::~DeviceStreams() { Shutdown(); }

void DeviceStreams::Shutdown() {
  if (!stop_.HasBeenNotified()) stop_.Notify();
  {
    absl::MutexLock lock(&mu_);
    for (grpc::ClientContext* c : open_) c->TryCancel();
  }
  if (wrench_thread_.joinable()) wrench_thread_.join();
  if (pose_thread_.joinable()) pose_thread_.join();
}

void DeviceStreams::Open(grpc::ClientContext* context) {
  absl::MutexLock lock(&mu_);
  open_.push_back(context);
  if (stop_.HasBeenNotified()) context->TryCancel();
}

bool DeviceStreams::Backoff(double* delay_s) {
  if (stop_.WaitForNotificationWithTimeout(absl::Seconds(*delay_s))) {
    return false;
  }
  *delay_s = std::min(2 * *delay_s, kMaxBackoffS);
  return true;
}

template <typename Sample>
void DeviceStreams::Run(
    const std::string& what, const std::string& address,
    std::atomic<bool>& connected, service_kit::Counter& reconnects,
    absl::FunctionRef<std::unique_ptr<grpc::ClientReaderInterface<Sample>>(
        grpc::ClientContext*)>
        open,
    absl::FunctionRef<void(const Sample&, double arrival_s)> on_sample) {
  StreamLog log(what, address);
  double delay_s = kFirstBackoffS;
  do {
    if (stop_.HasBeenNotified()) return;
    grpc::ClientContext context;
    Open(&context);
    std::unique_ptr<grpc::ClientReaderInterface<Sample>> reader =
        open(&context);
    Sample sample;
    while (reader->Read(&sample)) {
      on_sample(sample, service_kit::MonotonicSeconds());
      connected = true;
      delay_s = kFirstBackoffS;
      log.Up();
    }
    const grpc::Status status = reader->Finish();
    connected = false;
    {
      absl::MutexLock lock(&mu_);
      open_.erase(std::find(open_.begin(), open_.end(), &context));
    }
    if (stop_.HasBeenNotified()) return;
    log.Down(status);
    reconnects.Increment();
  } while (Backoff(&delay_s));
}

void DeviceStreams::RunWrench() {
  auto stub = v1::SensorService::NewStub(
      service_kit::CreateClientChannel(options_.sensor_address));
  Run<v1::WrenchSample>(
      "F/T samples", options_.sensor_address, wrench_connected_,
      wrench_reconnects_,
      [&](grpc::ClientContext* context) {
        v1::StreamWrenchRequest request;  // live, every sample
        return stub->StreamWrench(context, request);
      },
      [&](const v1::WrenchSample& sample, double arrival_s) {
        absl::StatusOr<geometry::Wrench> w =
            geometry::FromProto(sample.f_sensor(), "F_sensor", "sensor");
        if (!w.ok()) return;  // a sample that does not convert is no sample
        WrenchSlot slot;
        slot.has = true;
        slot.force_n = ToVec3(w->force);
        slot.torque_nm = ToVec3(w->torque);
        slot.arrival_s = arrival_s;
        slot.sequence = sample.time().source_sequence();
        slot.status_word = sample.status_word();
        wrench_.Write(slot);
      });
}

void DeviceStreams::RunPose() {
  auto stub = v1::TrackingService::NewStub(
      service_kit::CreateClientChannel(options_.tracking_address));
  Run<v1::PoseSample>(
      absl::StrCat("poses of ", options_.guidance_body),
      options_.tracking_address, pose_connected_, pose_reconnects_,
      [&](grpc::ClientContext* context) {
        v1::StreamPosesRequest request;  // live, every frame
        request.add_bodies(options_.guidance_body);
        return stub->StreamPoses(context, request);
      },
      [&](const v1::PoseSample& sample, double arrival_s) {
        PoseSlot slot;
        slot.has = true;
        slot.arrival_s = arrival_s;
        slot.frame = sample.time().source_sequence();
        if (sample.tracking_valid() && sample.has_x_world_body()) {
          absl::StatusOr<Eigen::Isometry3d> X =
              geometry::FromProto(sample.x_world_body(), "X_world_body",
                                  "world", options_.guidance_body);
          if (X.ok()) {
            slot.valid = true;
            slot.X_world_body = ToPoseValue(*X);
          }
        }
        pose_.Write(slot);
      });
}

}  // namespace visforce::motion
