#include "services/tracking/tracking_service.h"

#include <arpa/inet.h>

#include <algorithm>
#include <chrono>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "libs/geometry/proto_conversions.h"
#include "libs/geometry/transform.h"
#include "libs/service_kit/clock.h"
#include "libs/service_kit/config.h"
#include "libs/service_kit/request_limits.h"
#include "libs/service_kit/sample_time.h"
#include "libs/service_kit/status.h"
#include "libs/service_kit/wait_for_update.h"
#include "spdlog/spdlog.h"

namespace visforce::tracking {

namespace {

absl::Status CheckIpv4(const std::string& value, const char* field) {
  in_addr parsed{};
  if (inet_pton(AF_INET, value.c_str(), &parsed) != 1) {
    return absl::InvalidArgumentError(
        absl::StrCat(field, ": \"", value, "\" is not an IPv4 address"));
  }
  return absl::OkStatus();
}

absl::Status CheckPort(uint32_t port, const char* field) {
  if (port == 0 || port > 65535) {
    return absl::InvalidArgumentError(
        absl::StrCat(field, ": ", port, " is not a port (1-65535)"));
  }
  return absl::OkStatus();
}


// Inter-marker distances closer than this are ambiguous for labelling.
constexpr double kMinDistanceDifference_m = 0.005;
// A rigid body's markers: enough to fix a pose, few enough that checking
// the layout (all pairwise distances) stays well under a millisecond.
constexpr size_t kMinMarkers = 3, kMaxMarkers = 64;
// Markers sit within this distance of the body's origin (a hand-held probe
// or an end-effector body is a few decimetres across).
constexpr double kMaxMarkerRadius_m = 0.5;
// Above this mean marker error no tracker frame is worth using.
constexpr double kMaxMeanMarkerError_m = 0.01;
// Rigid bodies defined at once (a cell has a handful).
constexpr size_t kMaxBodies = 64;
// GetPose's averaging window: a few frames at least, at most 10 s.
constexpr double kMinWindowS = 0.02, kMaxWindowS = 10;

// A definition the tracker can use: name, streaming id, marker error limit,
// layout. Pure: called before any shared state is touched.
absl::Status CheckRigidBody(const v1::RigidBodyDefinition& definition) {
  const std::string& name = definition.name();
  if (name.empty() || name.size() > 64 ||
      name.find_first_not_of("abcdefghijklmnopqrstuvwxyz0123456789_") !=
          std::string::npos) {
    return absl::InvalidArgumentError(
        absl::StrCat("body.name: \"", service_kit::Echo(name),
                     "\" must be 1-64 of [a-z0-9_]"));
  }
  if (definition.streaming_id() < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("body.streaming_id: ", definition.streaming_id(),
                     " is not a Motive streaming id (>= 1)"));
  }
  if (definition.max_mean_marker_error_m() != 0) {
    if (auto s = service_kit::CheckRange("body.max_mean_marker_error_m",
                                         definition.max_mean_marker_error_m(),
                                         0, kMaxMeanMarkerError_m, "m");
        !s.ok()) {
      return s;
    }
  }
  if (auto s = service_kit::CheckCount(
          "body.markers", definition.markers_size(), kMaxMarkers, kMinMarkers);
      !s.ok()) {
    return s;
  }
  std::vector<Eigen::Vector3d> markers;
  for (int i = 0; i < definition.markers_size(); ++i) {
    const std::string field = absl::StrCat("body.markers[", i, "]");
    auto m = geometry::FromProto(definition.markers(i), field);
    if (!m.ok()) return m.status();
    if (m->norm() > kMaxMarkerRadius_m) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "%s: %.4g m from the body origin; markers are within %g m", field,
          m->norm(), kMaxMarkerRadius_m));
    }
    markers.push_back(*m);
  }
  if (auto s = CheckMarkerLayout(markers, kMinDistanceDifference_m); !s.ok()) {
    return absl::Status(s.code(),
                        absl::StrCat("body ", name, ": ", s.message()));
  }
  return absl::OkStatus();
}

}  // namespace

TrackingOptions DefaultOptions() {
  TrackingOptions options;
  auto& server = *options.mutable_server();
  server.set_listen("127.0.0.1:50051");
  server.set_metrics_listen("127.0.0.1:9151");
  auto& natnet = *options.mutable_natnet();
  natnet.set_server_address("127.0.0.1");
  natnet.set_command_port(1510);
  natnet.set_data_port(1511);
  natnet.set_local_address("127.0.0.1");
  // Motive streams Y up unless told otherwise.
  natnet.set_up_axis(NatNetOptions::Y_UP);
  options.set_frame_timeout_s(0.1);
  return options;
}

absl::Status ValidateOptions(const TrackingOptions& options) {
  const NatNetOptions& natnet = options.natnet();
  if (auto s = CheckIpv4(natnet.server_address(), "natnet.server_address");
      !s.ok()) {
    return s;
  }
  if (auto s = CheckIpv4(natnet.local_address(), "natnet.local_address");
      !s.ok()) {
    return s;
  }
  if (!natnet.multicast_group().empty()) {
    if (auto s = CheckIpv4(natnet.multicast_group(), "natnet.multicast_group");
        !s.ok()) {
      return s;
    }
  }
  if (auto s = CheckPort(natnet.command_port(), "natnet.command_port");
      !s.ok()) {
    return s;
  }
  // Data port 0: any free port (the frames then come to wherever the
  // client's sockets are; fine for unicast, tests use it).
  if (natnet.data_port() != 0) {
    if (auto s = CheckPort(natnet.data_port(), "natnet.data_port"); !s.ok()) {
      return s;
    }
  }
  if (!(options.frame_timeout_s() > 0 && options.frame_timeout_s() <= 10)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "frame_timeout_s: ", options.frame_timeout_s(),
        " is outside (0, 10] seconds"));
  }
  if (auto s = service_kit::CheckCount("rigid_bodies",
                                       options.rigid_bodies_size(), kMaxBodies);
      !s.ok()) {
    return s;
  }
  std::set<std::string> names;
  for (int i = 0; i < options.rigid_bodies_size(); ++i) {
    const auto& body = options.rigid_bodies(i);
    const std::string field = absl::StrCat("rigid_bodies[", i, "]");
    if (auto s = CheckRigidBody(body); !s.ok()) {
      return absl::InvalidArgumentError(absl::StrCat(field, ": ", s.message()));
    }
    if (!names.insert(body.name()).second) {
      return absl::InvalidArgumentError(absl::StrCat(
          field, ".name: \"", body.name(), "\" is used twice"));
    }
  }
  std::set<int> ids;
  for (const auto& body : options.rigid_bodies()) {
    if (!ids.insert(body.streaming_id()).second) {
      return absl::InvalidArgumentError(absl::StrCat(
          "rigid_bodies: streaming_id ", body.streaming_id(), " is used twice"));
    }
  }
  return absl::OkStatus();
}

namespace {

using drivers::natnet::FrameOfData;

// Frames stop for this long: drop the link and connect again.
constexpr double kReconnectAfter_s = 2.0;

v1::SampleTime Stamp(double receive_s, int64_t frame_number) {
  return service_kit::ToSampleTime(receive_s,
                                   static_cast<uint64_t>(frame_number));
}

}  // namespace

TrackingServiceImpl::TrackingServiceImpl(const TrackingOptions& options,
                                         service_kit::Metrics& metrics)
    : options_(options),
      link_(LinkMonitorOptions{options.frame_timeout_s(), kReconnectAfter_s}),
      frames_total_(metrics
                        .AddCounter("frames_total",
                                    "NatNet frames received from the tracker.")
                        .With({})),
      frames_missing_total_(
          metrics
              .AddCounter("frames_missing_total",
                          "Gaps in the tracker's frame numbers.")
              .With({})),
      connected_(metrics
                     .AddGauge("device_connected",
                               "1 while the NatNet link delivers frames "
                               "(the tracker is connected).")
                     .With({})),
      latency_(metrics
                   .AddHistogram("latency_seconds",
                                 "Camera mid-exposure to transmit, as Motive "
                                 "reports it.",
                                 service_kit::Metrics::LatencyBuckets())
                   .With({})) {
  absl::MutexLock lock(&mu_);
  for (const auto& body : options_.rigid_bodies()) {
    // ValidateOptions checked these at start-up.
    if (auto s = AddBody(body); !s.ok()) spdlog::error("{}", std::string(s.message()));
  }
  link_thread_ = std::thread([this] { LinkLoop(); });
}

TrackingServiceImpl::~TrackingServiceImpl() { Shutdown(); }

void TrackingServiceImpl::Shutdown() {
  if (stop_.exchange(true)) return;
  {
    absl::MutexLock lock(&mu_);
    ++frame_generation_;  // wake streams
  }
  if (link_thread_.joinable()) link_thread_.join();
  // Stop the client outside the lock: its data thread may be waiting for
  // the lock in OnFrame, and Stop() joins that thread.
  std::unique_ptr<drivers::natnet::NatNetClient> client;
  {
    absl::MutexLock lock(&mu_);
    client = std::move(client_);
  }
  if (client != nullptr) client->Stop();
}

void TrackingServiceImpl::LinkLoop() {
  const NatNetOptions& n = options_.natnet();
  while (!stop_) {
    bool connected;
    std::string link_line;
    bool link_lost = false;
    std::unique_ptr<drivers::natnet::NatNetClient> stale;
    {
      const double now = service_kit::MonotonicSeconds();
      absl::MutexLock lock(&mu_);
      connected = client_ != nullptr;
      if (connected && link_.ShouldReconnect(now)) {
        spdlog::warn("tracker: no frame for {:.1f} s, reconnecting",
                     link_.last_frame_age_s(now));
        stale = std::move(client_);
        connected = false;
      }
      const bool live = connected && link_.Live(now);
      connected_.Set(live ? 1 : 0);
      // Once on loss and once on recovery, with the reason (written after
      // the lock: OnFrame waits for it).
      if (was_live_ && !live) {
        lost_since_s_ = now;
        link_lost = true;
        link_line = absl::StrFormat(
            "tracker: link lost: %s from natnet.server_address %s:%d",
            connected ? absl::StrFormat("no frame for %.2f s",
                                        link_.last_frame_age_s(now))
                      : std::string("disconnected"),
            n.server_address(), n.command_port());
      } else if (!was_live_ && live && lost_since_s_ >= 0) {
        link_line =
            absl::StrFormat("tracker: link back: frames again after %.1f s",
                            now - lost_since_s_);
      }
      was_live_ = live;
    }
    if (!link_line.empty()) {
      if (link_lost) {
        spdlog::warn("{}", link_line);
      } else {
        spdlog::info("{}", link_line);
      }
    }
    // Outside the lock (see Shutdown).
    if (stale != nullptr) stale->Stop();
    if (!connected) {
      drivers::natnet::NatNetClientOptions o;
      auto server = drivers::udp::Endpoint::Parse(
          n.server_address(), static_cast<uint16_t>(n.command_port()));
      if (!server.ok()) {
        spdlog::error("tracker: {}", std::string(server.status().message()));
        return;
      }
      o.server = *server;
      o.bind_host = n.local_address();
      o.data_port = static_cast<uint16_t>(n.data_port());
      if (!n.multicast_group().empty()) o.multicast_group = n.multicast_group();
      o.up_axis = n.up_axis() == NatNetOptions::Y_UP
                      ? drivers::natnet::UpAxis::kYUp
                      : drivers::natnet::UpAxis::kZUp;
      o.connect_timeout = absl::Milliseconds(500);
      o.on_frame = [this](const FrameOfData& f) { OnFrame(f); };
      auto client = drivers::natnet::NatNetClient::Connect(o);
      if (client.ok()) {
        spdlog::info("tracker: connected to {} ({} NatNet {}.{})",
                     server->ToString(), (*client)->server_info().sender.app_name,
                     (*client)->codec_options().version.major,
                     (*client)->codec_options().version.minor);
        absl::MutexLock lock(&mu_);
        client_ = std::move(*client);
        link_.OnConnected(service_kit::MonotonicSeconds());
      } else {
        spdlog::debug("tracker: {}", std::string(client.status().message()));
      }
    }
    for (int i = 0; i < 10 && !stop_; ++i) {
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
  }
}

void TrackingServiceImpl::OnFrame(const FrameOfData& frame) {
  const double now = service_kit::MonotonicSeconds();
  auto copy = std::make_shared<const FrameOfData>(frame);
  absl::MutexLock lock(&mu_);
  frames_total_.Increment();
  const std::optional<double> latency =
      client_ == nullptr
          ? std::nullopt
          : FrameLatencySeconds(
                frame.camera_mid_exposure_ticks, frame.transmit_ticks,
                client_->server_info().high_res_clock_frequency);
  if (const uint64_t gap = link_.OnFrame(frame.frame_number, now, latency);
      gap > 0) {
    frames_missing_total_.Increment(static_cast<double>(gap));
  }
  if (latency.has_value()) latency_.Observe(*latency);
  for (const auto& rb : frame.rigid_bodies) {
    const auto it = by_streaming_id_.find(rb.id);
    if (it == by_streaming_id_.end()) continue;
    Body& body = bodies_[it->second];
    PoseSample s;
    s.receive_time_s = now;
    s.frame_number = frame.frame_number;
    s.valid = SampleValid(rb.tracking_valid, rb.mean_marker_error,
                          body.definition.max_mean_marker_error_m());
    s.X_world_body = geometry::MakeTransform(rb.q_world_body, rb.p_world);
    s.mean_marker_error_m = rb.mean_marker_error;
    if (s.valid) body.last_valid_time_s = now;
    body.window.Add(s);
  }
  last_frame_ = std::move(copy);
  ++frame_generation_;
}

absl::Status TrackingServiceImpl::AddBody(
    const v1::RigidBodyDefinition& definition) {
  const std::string& name = definition.name();
  const auto other = by_streaming_id_.find(definition.streaming_id());
  if (other != by_streaming_id_.end() && other->second != name) {
    return absl::FailedPreconditionError(absl::StrCat(
        "body.streaming_id: ", definition.streaming_id(), " is already \"",
        other->second, "\""));
  }
  const auto old = bodies_.find(name);
  if (old == bodies_.end() && bodies_.size() >= kMaxBodies) {
    return absl::ResourceExhaustedError(absl::StrCat(
        "body: ", kMaxBodies,
        " rigid bodies are defined, the most the "
        "service keeps; redefine one of them (ListRigidBodies) instead"));
  }
  if (old != bodies_.end()) {
    by_streaming_id_.erase(old->second.definition.streaming_id());
  }
  bodies_[name].definition = definition;
  by_streaming_id_[definition.streaming_id()] = name;
  return absl::OkStatus();
}

grpc::Status TrackingServiceImpl::DefineRigidBody(
    grpc::ServerContext*, const v1::DefineRigidBodyRequest* request,
    v1::RigidBodyDefinition* response) {
  // Checked before the lock: OnFrame (the NatNet data thread) needs it.
  if (auto s = CheckRigidBody(request->body()); !s.ok()) {
    return service_kit::ToGrpcStatus(s);
  }
  absl::MutexLock lock(&mu_);
  if (auto s = AddBody(request->body()); !s.ok()) {
    return service_kit::ToGrpcStatus(s);
  }
  *response = request->body();
  return grpc::Status::OK;
}

grpc::Status TrackingServiceImpl::ListRigidBodies(
    grpc::ServerContext*, const v1::ListRigidBodiesRequest*,
    v1::ListRigidBodiesResponse* response) {
  const double now = service_kit::MonotonicSeconds();
  absl::MutexLock lock(&mu_);
  for (const auto& [name, body] : bodies_) {
    auto* state = response->add_bodies();
    *state->mutable_definition() = body.definition;
    const PoseSample* last = body.window.Latest();
    state->set_tracked(last != nullptr && last->valid &&
                       now - last->receive_time_s < options_.frame_timeout_s());
    state->set_last_valid_age_s(
        body.last_valid_time_s < 0 ? -1 : now - body.last_valid_time_s);
  }
  return grpc::Status::OK;
}

grpc::Status TrackingServiceImpl::GetPose(grpc::ServerContext* context,
                                          const v1::GetPoseRequest* request,
                                          v1::GetPoseResponse* response) {
  AverageCriteria criteria;
  // A negative window was taken as the default (issue 13).
  const absl::StatusOr<double> window_s = service_kit::RequestSeconds(
      request->window(), "window", 1.0, kMinWindowS, kMaxWindowS);
  if (!window_s.ok()) return service_kit::ToGrpcStatus(window_s.status());
  criteria.window_s = *window_s;
  criteria.min_samples = request->min_samples() > 0 ? request->min_samples() : 30;
  if (request->max_position_stddev_m() < 0 ||
      request->max_rotation_stddev_rad() < 0) {
    return service_kit::ToGrpcStatus(absl::InvalidArgumentError(
        "max_position_stddev_m / max_rotation_stddev_rad: "
        "must be >= 0 (0 = default)"));
  }
  if (request->max_position_stddev_m() > 0) {
    criteria.max_position_stddev_m = request->max_position_stddev_m();
  }
  if (request->max_rotation_stddev_rad() > 0) {
    criteria.max_rotation_stddev_rad = request->max_rotation_stddev_rad();
  }
  const double start = service_kit::MonotonicSeconds();
  {
    absl::MutexLock lock(&mu_);
    if (bodies_.count(request->body()) == 0) {
      return service_kit::ToGrpcStatus(absl::NotFoundError(absl::StrCat(
          "body: no rigid body named \"", service_kit::Echo(request->body()),
          "\"; see ListRigidBodies")));
    }
    if (client_ == nullptr) {
      return service_kit::ToGrpcStatus(absl::UnavailableError(
          absl::StrCat("tracker not connected (natnet.server_address ",
                       options_.natnet().server_address(), ":",
                       options_.natnet().command_port(), ")")));
    }
  }
  // Measure over the coming window: the caller asks for the pose now.
  uint64_t seen = 0;
  while (service_kit::MonotonicSeconds() - start < criteria.window_s) {
    if (!WaitForFrame(context, &seen, start + criteria.window_s) &&
        (stop_ || context->IsCancelled())) {
      return service_kit::ToGrpcStatus(absl::CancelledError("cancelled"));
    }
  }
  absl::MutexLock lock(&mu_);
  const Body& body = bodies_.at(request->body());
  auto avg = body.window.Average(request->body(), service_kit::MonotonicSeconds(), criteria);
  if (!avg.ok()) return service_kit::ToGrpcStatus(avg.status());
  *response->mutable_x_world_body() =
      geometry::ToProto(avg->X_world_body, "world", request->body());
  auto* st = response->mutable_stability();
  st->set_samples(avg->samples);
  st->set_invalid_frames(avg->invalid_frames);
  *st->mutable_position_stddev_m() = geometry::ToProto(avg->position_stddev_m);
  st->set_rotation_stddev_rad(avg->rotation_stddev_rad);
  st->set_mean_marker_error_m(avg->mean_marker_error_m);
  if (avg->last != nullptr) {
    *response->mutable_time() =
        Stamp(avg->last->receive_time_s, avg->last->frame_number);
  }
  return grpc::Status::OK;
}

bool TrackingServiceImpl::WaitForFrame(grpc::ServerContext* context,
                                       uint64_t* seen, double until_s) {
  return service_kit::WaitForUpdate(mu_, frame_generation_, stop_, context, seen,
                                    until_s);
}

v1::PoseSample TrackingServiceImpl::ToSample(const Body& body,
                                             const PoseSample& s) const {
  v1::PoseSample out;
  out.set_body(body.definition.name());
  if (s.valid) {
    *out.mutable_x_world_body() =
        geometry::ToProto(s.X_world_body, "world", body.definition.name());
  }
  out.set_tracking_valid(s.valid);
  out.set_mean_marker_error_m(s.mean_marker_error_m);
  *out.mutable_time() = Stamp(s.receive_time_s, s.frame_number);
  return out;
}

namespace {

// A body StreamPoses was asked for (no names = every body).
bool Requested(const v1::StreamPosesRequest& request, const std::string& name) {
  return request.bodies_size() == 0 ||
         std::find(request.bodies().begin(), request.bodies().end(), name) !=
             request.bodies().end();
}

}  // namespace

grpc::Status TrackingServiceImpl::StreamPoses(
    grpc::ServerContext* context, const v1::StreamPosesRequest* request,
    grpc::ServerWriter<v1::PoseSample>* writer) {
  if (auto s =
          service_kit::CheckCount("bodies", request->bodies_size(), kMaxBodies);
      !s.ok()) {
    return service_kit::ToGrpcStatus(s);
  }
  {
    absl::MutexLock lock(&mu_);
    for (const std::string& name : request->bodies()) {
      if (bodies_.count(name) == 0) {
        return service_kit::ToGrpcStatus(absl::NotFoundError(absl::StrCat(
            "bodies: no rigid body named \"", service_kit::Echo(name), "\"")));
      }
    }
  }
  const uint32_t every = std::max<uint32_t>(1, request->decimation());
  if (request->include_history()) {
    std::vector<v1::PoseSample> history;
    {
      absl::MutexLock lock(&mu_);
      for (const auto& [name, body] : bodies_) {
        if (!Requested(*request, name)) continue;
        body.window.ForEach([&](const PoseSample& s) {
          history.push_back(ToSample(body, s));
        });
      }
    }
    for (const auto& sample : history) {
      if (!writer->Write(sample)) return grpc::Status::OK;
    }
  }
  // Live: WaitForFrame(seen = 0) waits for the next frame, so the frame
  // current at the call is not sent.
  uint64_t seen = 0, count = 0;
  while (WaitForFrame(context, &seen)) {
    if (count++ % every != 0) continue;
    std::vector<v1::PoseSample> out;
    {
      absl::MutexLock lock(&mu_);
      for (const auto& [name, body] : bodies_) {
        if (!Requested(*request, name)) continue;
        const PoseSample* last = body.window.Latest();
        if (last == nullptr ||
            last->frame_number != link_.last_frame_number()) {
          PoseSample missing;
          missing.receive_time_s = link_.last_frame_time_s();
          missing.frame_number = link_.last_frame_number();
          out.push_back(ToSample(body, missing));
        } else {
          out.push_back(ToSample(body, *last));
          out.back().set_latency_s(link_.latency_s());
        }
      }
    }
    for (const auto& sample : out) {
      if (!writer->Write(sample)) return grpc::Status::OK;
    }
  }
  return grpc::Status::OK;
}

grpc::Status TrackingServiceImpl::StreamMarkers(
    grpc::ServerContext* context, const v1::StreamMarkersRequest*,
    grpc::ServerWriter<v1::MarkerFrame>* writer) {
  uint64_t seen = 0;
  while (WaitForFrame(context, &seen)) {
    v1::MarkerFrame out;
    {
      absl::MutexLock lock(&mu_);
      if (last_frame_ == nullptr) continue;
      *out.mutable_time() =
          Stamp(link_.last_frame_time_s(), last_frame_->frame_number);
      for (const auto& m : last_frame_->labeled_markers) {
        auto* marker = out.add_markers();
        marker->set_id(m.id);
        *marker->mutable_p_world() = geometry::ToProto(m.p_world);
        marker->set_size_m(m.size);
        marker->set_residual_m(m.residual);
        marker->set_occluded((m.params & 0x01) != 0);
      }
    }
    if (!writer->Write(out)) break;
  }
  return grpc::Status::OK;
}

grpc::Status TrackingServiceImpl::GetStatus(
    grpc::ServerContext*, const v1::GetTrackingStatusRequest*,
    v1::TrackingStatus* response) {
  const double now = service_kit::MonotonicSeconds();
  absl::MutexLock lock(&mu_);
  response->set_connected(client_ != nullptr && link_.Live(now));
  if (client_ != nullptr) {
    const auto& info = client_->server_info();
    const auto& a = info.sender.app_version;
    response->set_server_application(absl::StrCat(
        info.sender.app_name, " ", a[0], ".", a[1], ".", a[2], ".", a[3]));
    const auto& v = client_->codec_options().version;
    response->set_natnet_version(absl::StrCat(v.major, ".", v.minor, ".",
                                              v.build, ".", v.revision));
    response->set_packets_rejected(client_->counters().parse_errors);
  }
  response->set_frame_rate_hz(link_.frame_rate_hz());
  response->set_frames_received(link_.frames_received_total());
  response->set_frames_missing(link_.frames_missing());
  response->set_last_frame_age_s(link_.newest_frame_age_s(now).value_or(-1));
  response->set_latency_s(link_.latency_s());
  return grpc::Status::OK;
}

absl::StatusOr<std::unique_ptr<service_kit::ServiceInstance>> Create(
    const TrackingOptions& options, service_kit::ServiceHost& host) {
  auto instance =
      std::make_unique<service_kit::OwningInstance<TrackingServiceImpl>>(
          options, host.metrics());
  host.AddService(&instance->service,
                  visforce::v1::TrackingService::service_full_name());
  host.OnShutdown([service = &instance->service] { service->Shutdown(); });
  return instance;
}

}  // namespace visforce::tracking
