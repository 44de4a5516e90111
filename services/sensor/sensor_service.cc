#include "services/sensor/sensor_service.h"

#include <algorithm>
#include <chrono>
#include <optional>
#include <string>

#include "absl/strings/str_cat.h"
#include "libs/geometry/proto_conversions.h"
#include "libs/service_kit/clock.h"
#include "libs/service_kit/config.h"
#include "libs/service_kit/request_limits.h"
#include "libs/service_kit/sample_time.h"
#include "libs/service_kit/status.h"
#include "libs/service_kit/wait_for_update.h"
#include "spdlog/spdlog.h"

namespace visforce::sensor {

SensorOptions DefaultOptions() {
  SensorOptions options;
  auto& server = *options.mutable_server();
  server.set_listen("127.0.0.1:50052");
  server.set_metrics_listen("127.0.0.1:9152");
  auto& netft = *options.mutable_netft();
  // The cell twin's Net F/T; a real box answers on <its IP>:49152.
  netft.set_address("127.0.0.1:49153");
  netft.set_counts_per_force(1e6);
  netft.set_counts_per_torque(1e6);
  netft.set_sample_timeout_s(0.01);
  return options;
}

absl::Status ValidateOptions(const SensorOptions& options) {
  const NetFtOptions& netft = options.netft();
  if (auto s = service_kit::CheckAddress(netft.address(), "netft.address");
      !s.ok()) {
    return s;
  }
  if (!(netft.counts_per_force() > 0) || !(netft.counts_per_torque() > 0)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "netft.counts_per_force/counts_per_torque must be positive (got ",
        netft.counts_per_force(), ", ", netft.counts_per_torque(),
        "); read them off the Net F/T configuration page"));
  }
  if (!(netft.sample_timeout_s() > 0 && netft.sample_timeout_s() <= 1)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "netft.sample_timeout_s: ", netft.sample_timeout_s(),
        " is outside (0, 1] seconds"));
  }
  return absl::OkStatus();
}

namespace {

// Averaging windows of GetWrench and Tare: a few samples at least, and not
// so long that a call holds a stream for ever.
constexpr double kMinWindowS = 0.01, kMaxWindowS = 2.0;

v1::PayloadModel PayloadToProto(const force::Payload& p, double force_rms,
                                double torque_rms) {
  v1::PayloadModel out;
  out.set_mass_kg(p.mass_kg);
  *out.mutable_p_sensor_com() = geometry::ToProto(p.p_sensor_com);
  *out.mutable_bias() = geometry::ToProto(p.bias, "sensor");
  out.set_force_rms_n(force_rms);
  out.set_torque_rms_nm(torque_rms);
  return out;
}

}  // namespace

SensorServiceImpl::SensorServiceImpl(
    const SensorOptions& options,
    std::unique_ptr<drivers::netft::RdtClient> client,
    service_kit::Metrics& metrics)
    : options_(options),
      client_(std::move(client)),
      samples_total_(
          metrics.AddCounter("samples_total", "F/T samples received over RDT.")
              .With({})),
      force_norm_(metrics
                      .AddGauge("force_newtons",
                                "|F| of the latest bias-removed reading, in "
                                "the sensor frame.")
                      .With({})),
      connected_(metrics
                     .AddGauge("device_connected",
                               "1 while F/T samples arrive from the Net F/T "
                               "(netft.address).")
                     .With({})) {
  watch_thread_ = std::thread([this] { WatchLink(); });
}

SensorServiceImpl::~SensorServiceImpl() { Shutdown(); }

void SensorServiceImpl::Shutdown() {
  if (stop_.exchange(true)) return;
  {
    absl::MutexLock lock(&mu_);
    ++generation_;
  }
  if (watch_thread_.joinable()) watch_thread_.join();
  if (client_ != nullptr) client_->Stop();
}

bool SensorServiceImpl::Connected(double now) const {
  const std::optional<double> age = samples_.LatestAge(now);
  return age.has_value() && *age < options_.netft().sample_timeout_s() * 10;
}

void SensorServiceImpl::WatchLink() {
  bool was_connected = false;
  double lost_since = -1;
  while (!stop_) {
    const double now = service_kit::MonotonicSeconds();
    bool connected;
    std::optional<double> age;
    {
      absl::MutexLock lock(&mu_);
      connected = Connected(now);
      age = samples_.LatestAge(now);
    }
    connected_.Set(connected ? 1 : 0);
    if (was_connected && !connected) {
      lost_since = now;
      const std::string error = client_->counters().last_error;
      spdlog::warn(
          "F/T sensor: link lost: no sample for {:.2f} s from "
          "netft.address {}{}{}",
          age.value_or(0), options_.netft().address(),
          error.empty() ? "" : "; last error: ", error);
    } else if (!was_connected && connected && lost_since >= 0) {
      spdlog::info("F/T sensor: link back: samples again after {:.1f} s",
                   now - lost_since);
    }
    was_connected = connected;
    for (int i = 0; i < 10 && !stop_; ++i) {
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
  }
}

void SensorServiceImpl::OnSample(const drivers::netft::WrenchSample& sample) {
  const double now = service_kit::MonotonicSeconds();
  absl::MutexLock lock(&mu_);
  samples_.Add(now,
               geometry::Wrench{sample.wrench.F_sensor, sample.wrench.T_sensor},
               sample.rdt_sequence, sample.status);
  ++generation_;
  samples_total_.Increment();
  force_norm_.Set((sample.wrench.F_sensor - host_bias_.force).norm());
}

bool SensorServiceImpl::WaitForSample(grpc::ServerContext* context,
                                      uint64_t* seen, double until_s) {
  return service_kit::WaitForUpdate(mu_, generation_, stop_, context, seen,
                                    until_s);
}

absl::StatusOr<force::WrenchStats> SensorServiceImpl::Collect(
    grpc::ServerContext* context, double window_s) {
  const double start = service_kit::MonotonicSeconds();
  uint64_t seen = 0;
  while (service_kit::MonotonicSeconds() - start < window_s) {
    if (!WaitForSample(context, &seen, start + window_s) &&
        (stop_ || context->IsCancelled())) {
      return absl::CancelledError("cancelled");
    }
  }
  absl::MutexLock lock(&mu_);
  std::optional<force::WrenchStats> stats = samples_.Stats(start);
  if (!stats.has_value()) {
    return absl::UnavailableError(absl::StrCat(
        "no F/T sample in the last ", window_s, " s from netft.address ",
        options_.netft().address(), "; is the sensor on and streaming?"));
  }
  return *stats;
}

v1::WrenchSample SensorServiceImpl::ToProto(const force::TimedWrench& s) const {
  v1::WrenchSample out;
  geometry::Wrench w = s.raw;
  w.force -= host_bias_.force;
  w.torque -= host_bias_.torque;
  *out.mutable_f_sensor() = geometry::ToProto(w, "sensor");
  out.set_status_word(s.status);
  *out.mutable_time() = service_kit::ToSampleTime(s.receive_time_s, s.sequence);
  return out;
}

grpc::Status SensorServiceImpl::StreamWrench(
    grpc::ServerContext* context, const v1::StreamWrenchRequest* request,
    grpc::ServerWriter<v1::WrenchSample>* writer) {
  const uint32_t every = std::max<uint32_t>(1, request->decimation());
  uint64_t seen = 0;
  uint64_t last_sent = 0;  // ForEachAfter index: 0 = from the oldest kept
  uint64_t count = 0;
  if (!request->include_history()) {
    // Live: from the next sample on (the kept ones are up to 2 s old).
    absl::MutexLock lock(&mu_);
    if (const force::TimedWrench* latest = samples_.Latest()) {
      last_sent = latest->index;
    }
  }
  while (WaitForSample(context, &seen)) {
    std::vector<v1::WrenchSample> out;
    {
      absl::MutexLock lock(&mu_);
      // Under mu_ (ForEachAfter calls it before returning).
      auto take = [&](const force::TimedWrench& s)
                      ABSL_NO_THREAD_SAFETY_ANALYSIS {
                        last_sent = s.index;
                        if (count++ % every == 0) out.push_back(ToProto(s));
                      };
      samples_.ForEachAfter(last_sent, take);
    }
    for (const auto& sample : out) {
      if (!writer->Write(sample)) return grpc::Status::OK;
    }
  }
  return grpc::Status::OK;
}

grpc::Status SensorServiceImpl::GetWrench(grpc::ServerContext* context,
                                          const v1::GetWrenchRequest* request,
                                          v1::GetWrenchResponse* response) {
  const absl::StatusOr<double> window_s = service_kit::RequestSeconds(
      request->window(), "window", 0.1, kMinWindowS, kMaxWindowS);
  if (!window_s.ok()) return service_kit::ToGrpcStatus(window_s.status());
  const double window = *window_s;
  auto stats = Collect(context, window);
  if (!stats.ok()) return service_kit::ToGrpcStatus(stats.status());
  absl::MutexLock lock(&mu_);
  force::TimedWrench mean = stats->last;
  mean.raw = stats->mean;
  *response->mutable_mean() = ToProto(mean);
  *response->mutable_force_stddev_n() =
      geometry::ToProto(stats->force_stddev_n);
  *response->mutable_torque_stddev_nm() =
      geometry::ToProto(stats->torque_stddev_nm);
  response->set_samples(stats->samples);
  return grpc::Status::OK;
}

grpc::Status SensorServiceImpl::Tare(grpc::ServerContext* context,
                                     const v1::TareRequest* request,
                                     v1::TareResponse* response) {
  const absl::StatusOr<double> window_s = service_kit::RequestSeconds(
      request->window(), "window", 0.5, kMinWindowS, kMaxWindowS);
  if (!window_s.ok()) return service_kit::ToGrpcStatus(window_s.status());
  const double window = *window_s;
  {
    absl::MutexLock lock(&mu_);
    if (payload_.has_value()) {
      return service_kit::ToGrpcStatus(absl::FailedPreconditionError(
          "a payload model is set: taring now would fold the payload's "
          "gravity into the bias; clear it or use IdentifyPayload, which "
          "fits the bias with the payload"));
    }
  }
  if (request->device_bias()) {
    if (auto s = client_->SetBias(); !s.ok()) {
      return service_kit::ToGrpcStatus(s);
    }
    absl::MutexLock lock(&mu_);
    host_bias_ = geometry::Wrench{};
    *response->mutable_bias() = geometry::ToProto(host_bias_, "sensor");
    return grpc::Status::OK;
  }
  auto stats = Collect(context, window);
  if (!stats.ok()) return service_kit::ToGrpcStatus(stats.status());
  if (auto s = force::CheckStill(*stats, window); !s.ok()) {
    return service_kit::ToGrpcStatus(s);
  }
  absl::MutexLock lock(&mu_);
  host_bias_ = stats->mean;
  *response->mutable_bias() = geometry::ToProto(host_bias_, "sensor");
  response->set_samples(stats->samples);
  return grpc::Status::OK;
}

grpc::Status SensorServiceImpl::IdentifyPayload(
    grpc::ServerContext*, const v1::IdentifyPayloadRequest* request,
    v1::IdentifyPayloadResponse* response) {
  if (auto s = service_kit::CheckCount("samples", request->samples_size(),
                                       force::kMaxPayloadSamples);
      !s.ok()) {
    return service_kit::ToGrpcStatus(s);
  }
  std::vector<force::StaticSample> samples;
  for (int i = 0; i < request->samples_size(); ++i) {
    const auto& in = request->samples(i);
    auto q = geometry::FromProto(in.r_gravity_sensor(),
                                 absl::StrCat("samples[", i, "].R_gravity_sensor"));
    if (!q.ok()) return service_kit::ToGrpcStatus(q.status());
    auto w = geometry::FromProto(in.f_sensor(),
                                 absl::StrCat("samples[", i, "].F_sensor"),
                                 "sensor");
    if (!w.ok()) return service_kit::ToGrpcStatus(w.status());
    samples.push_back(force::StaticSample{*q, *w});
  }
  const double g = request->gravity_mps2() > 0 ? request->gravity_mps2() : 9.80665;
  if (request->gravity_mps2() < 0) {
    return service_kit::ToGrpcStatus(absl::InvalidArgumentError(
        "gravity_mps2: must be positive (0 = 9.80665)"));
  }
  auto fit = force::IdentifyPayload(samples, g);
  if (!fit.ok()) return service_kit::ToGrpcStatus(fit.status());
  *response->mutable_payload() =
      PayloadToProto(fit->payload, fit->force_rms_n, fit->torque_rms_nm);
  for (double r : fit->force_residual_n) response->add_force_residual_n(r);
  for (double r : fit->torque_residual_nm) response->add_torque_residual_nm(r);
  if (request->apply()) {
    absl::MutexLock lock(&mu_);
    payload_ = fit->payload;
  }
  return grpc::Status::OK;
}

grpc::Status SensorServiceImpl::SetPayload(grpc::ServerContext*,
                                           const v1::SetPayloadRequest* request,
                                           v1::PayloadModel* response) {
  const auto& p = request->payload();
  auto com = geometry::FromProto(p.p_sensor_com(), "payload.p_sensor_com");
  if (!com.ok()) return service_kit::ToGrpcStatus(com.status());
  auto bias = geometry::FromProto(p.bias(), "payload.bias", "sensor");
  if (!bias.ok()) return service_kit::ToGrpcStatus(bias.status());
  const force::Payload payload{p.mass_kg(), *com, *bias};
  if (auto s = force::CheckPayload(payload, "payload"); !s.ok()) {
    return service_kit::ToGrpcStatus(s);
  }
  absl::MutexLock lock(&mu_);
  payload_ = payload;
  *response = PayloadToProto(*payload_, p.force_rms_n(), p.torque_rms_nm());
  return grpc::Status::OK;
}

grpc::Status SensorServiceImpl::GetPayload(grpc::ServerContext*,
                                           const v1::GetPayloadRequest*,
                                           v1::PayloadModel* response) {
  absl::MutexLock lock(&mu_);
  if (!payload_.has_value()) {
    return service_kit::ToGrpcStatus(
        absl::NotFoundError("no payload model set; IdentifyPayload with apply "
                            "or SetPayload"));
  }
  *response = PayloadToProto(*payload_, 0, 0);
  return grpc::Status::OK;
}

grpc::Status SensorServiceImpl::GetStatus(grpc::ServerContext*,
                                          const v1::GetSensorStatusRequest*,
                                          v1::SensorStatus* response) {
  const double now = service_kit::MonotonicSeconds();
  const auto counters = client_->counters();
  absl::MutexLock lock(&mu_);
  response->set_connected(Connected(now));
  response->set_sample_rate_hz(
      static_cast<double>(samples_.CountSince(now - 1.0)));
  response->set_samples_received(counters.stream.received);
  response->set_samples_lost(counters.stream.lost);
  response->set_latched_status_word(counters.stream.latched_status);
  response->set_last_sample_age_s(samples_.LatestAge(now).value_or(-1));
  response->set_counts_per_force(options_.netft().counts_per_force());
  response->set_counts_per_torque(options_.netft().counts_per_torque());
  response->set_payload_set(payload_.has_value());
  return grpc::Status::OK;
}

absl::StatusOr<std::unique_ptr<service_kit::ServiceInstance>> Create(
    const SensorOptions& options, service_kit::ServiceHost& host) {
  // The stream's samples go to the service, which exists only after the
  // client: route them through a pointer set once both are built.
  auto sink = std::make_shared<std::atomic<SensorServiceImpl*>>(nullptr);
  auto address = service_kit::ParseHostPort(options.netft().address(),
                                            "netft.address");
  if (!address.ok()) return address.status();
  drivers::netft::RdtClientOptions o;
  auto sensor = drivers::udp::Endpoint::Parse(address->host, address->port);
  if (!sensor.ok()) {
    return absl::InvalidArgumentError(
        absl::StrCat("netft.address: ", sensor.status().message()));
  }
  o.sensor = *sensor;
  o.bind_host = "0.0.0.0";
  o.conversion.counts_per_force = options.netft().counts_per_force();
  o.conversion.counts_per_torque = options.netft().counts_per_torque();
  o.on_sample = [sink](const drivers::netft::WrenchSample& s) {
    if (SensorServiceImpl* service = sink->load()) service->OnSample(s);
  };
  auto client = drivers::netft::RdtClient::Start(o);
  if (!client.ok()) return client.status();
  auto instance =
      std::make_unique<service_kit::OwningInstance<SensorServiceImpl>>(
          options, std::move(*client), host.metrics());
  sink->store(&instance->service);
  host.AddService(&instance->service,
                  visforce::v1::SensorService::service_full_name());
  host.OnShutdown([service = &instance->service] { service->Shutdown(); });
  return instance;
}

}  // namespace visforce::sensor
