#include "services/motion/motion_service.h"

#include <algorithm>
#include <string>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "libs/drivers/rsi/kuka_frame.h"
#include "libs/geometry/kuka.h"
#include "libs/geometry/proto_conversions.h"
#include "libs/geometry/transform.h"
#include "libs/service_kit/clock.h"
#include "libs/service_kit/config.h"
#include "libs/service_kit/grpc_client_env.h"
#include "libs/service_kit/sample_time.h"
#include "libs/service_kit/status.h"
#include "libs/trajectory/joint_trajectory.h"
#include "libs/service_kit/request_limits.h"
#include "libs/service_kit/wait_for_update.h"
#include "spdlog/spdlog.h"

namespace visforce::motion {

MotionOptions DefaultOptions() {
  MotionOptions options;
  auto& server = *options.mutable_server();
  server.set_listen("127.0.0.1:50056");
  server.set_metrics_listen("127.0.0.1:9156");
  auto& rsi = *options.mutable_rsi();
  rsi.set_listen("127.0.0.1:49152");
  rsi.set_cycle_s(0.004);
  rsi.set_sen_type("ImFree");
  rsi.set_controller_max_late_packets(10);
  rsi.set_link_timeout_s(0.05);
  rsi.set_realtime_priority(80);
  options.set_tracking_address("127.0.0.1:50051");
  options.set_sensor_address("127.0.0.1:50052");
  options.set_calibration_address("127.0.0.1:50053");
  options.set_guidance_body("ee_body");
  return options;
}

absl::StatusOr<ParsedOptions> ValidateOptions(const MotionOptions& options) {
  const auto& rsi = options.rsi();
  ParsedOptions parsed;
  absl::StatusOr<service_kit::HostPort> listen =
      service_kit::ParseHostPort(rsi.listen(), "rsi.listen");
  if (!listen.ok()) return listen.status();
  parsed.rsi_listen = *std::move(listen);
  if (rsi.cycle_s() != 0.004 && rsi.cycle_s() != 0.012) {
    return absl::InvalidArgumentError(
        absl::StrCat("rsi.cycle_s: ", rsi.cycle_s(),
                     " s; a KR C4 runs RSI at 0.004 (IPO_FAST) or 0.012 s"));
  }
  if (rsi.sen_type().empty()) {
    return absl::InvalidArgumentError(
        "rsi.sen_type: empty; use the Sentype of the controller's "
        "RSI_Ethernet.xml");
  }
  if (rsi.controller_max_late_packets() < 1) {
    return absl::InvalidArgumentError(
        "rsi.controller_max_late_packets: must be >= 1, the controller's "
        "limit of consecutive late replies (its RSI ETHERNET object "
        "configuration)");
  }
  if (rsi.reply_budget_s() < 0 || rsi.reply_budget_s() >= rsi.cycle_s()) {
    return absl::InvalidArgumentError(
        absl::StrCat("rsi.reply_budget_s: ", rsi.reply_budget_s(),
                     " s; must be in [0, rsi.cycle_s) (0 = half the cycle)"));
  }
  if (rsi.realtime_priority() > 99) {
    return absl::InvalidArgumentError(
        absl::StrCat("rsi.realtime_priority: ", rsi.realtime_priority(),
                     "; SCHED_FIFO priorities are 1-99 (0 = normal priority)"));
  }
  if (!(rsi.link_timeout_s() >= 2 * rsi.cycle_s() &&
        rsi.link_timeout_s() <= 1.0)) {
    return absl::InvalidArgumentError(
        absl::StrCat("rsi.link_timeout_s: ", rsi.link_timeout_s(),
                     " s; must be between two cycles and 1 s"));
  }
  for (const auto& [value, field] :
       {std::pair{options.tracking_address(), "tracking_address"},
        std::pair{options.sensor_address(), "sensor_address"},
        std::pair{options.calibration_address(), "calibration_address"}}) {
    if (auto s = service_kit::CheckAddress(value, field); !s.ok()) return s;
  }
  if (options.guidance_body().empty()) {
    return absl::InvalidArgumentError(
        "guidance_body: empty; the tracked rigid body on the tool that "
        "Approach closes its loop on (tracking's body name, e.g. ee_body)");
  }
  // Unset = identity; set = a rigid transform with the frame names.
  const auto mount = [](bool has, const v1::Pose& pose, absl::string_view field,
                        absl::string_view child,
                        Eigen::Isometry3d* out) -> absl::Status {
    if (!has) return absl::OkStatus();
    absl::StatusOr<Eigen::Isometry3d> X =
        geometry::FromProto(pose, field, "flange", child);
    if (!X.ok()) return X.status();
    *out = *X;
    return absl::OkStatus();
  };
  if (absl::Status s =
          mount(options.has_x_flange_tool(), options.x_flange_tool(),
                "X_flange_tool", "tool", &parsed.X_flange_tool);
      !s.ok()) {
    return s;
  }
  if (absl::Status s =
          mount(options.has_x_flange_sensor(), options.x_flange_sensor(),
                "X_flange_sensor", "sensor", &parsed.X_flange_sensor);
      !s.ok()) {
    return s;
  }
  return parsed;
}

namespace {

v1::MotionMode ToProto(ControlMode mode, bool connected) {
  if (!connected) return v1::MOTION_MODE_DISCONNECTED;
  switch (mode) {
    case ControlMode::kNoSession:
      return v1::MOTION_MODE_DISCONNECTED;
    case ControlMode::kIdle:
      return v1::MOTION_MODE_IDLE;
    case ControlMode::kMoving:
    case ControlMode::kStopping:
      return v1::MOTION_MODE_MOVING;
    case ControlMode::kFault:
      return v1::MOTION_MODE_FAULT;
  }
  return v1::MOTION_MODE_UNSPECIFIED;
}

}  // namespace

namespace {

// Histogram buckets of a sample's age at an RSI telegram, seconds.
std::vector<double> AgeBuckets() {
  return {250e-6, 500e-6, 1e-3, 2e-3, 4e-3, 8e-3, 16e-3, 50e-3, 0.1, 1.0};
}

}  // namespace

absl::StatusOr<std::unique_ptr<MotionServiceImpl>> MotionServiceImpl::Start(
    const MotionOptions& options, const ParsedOptions& parsed,
    service_kit::Metrics& metrics) {
  RsiControlOptions control_options;
  control_options.cycle_s = options.rsi().cycle_s();
  control_options.controller_max_late_packets =
      static_cast<int>(options.rsi().controller_max_late_packets());
  control_options.cell.X_flange_tool = parsed.X_flange_tool;
  control_options.cell.X_flange_sensor = parsed.X_flange_sensor;
  if (options.collision_force_n() != 0) {
    control_options.collision_force_n =
        std::max(0.0, options.collision_force_n());
  }
  absl::StatusOr<std::unique_ptr<RsiControl>> control =
      RsiControl::Create(control_options);
  if (!control.ok()) return control.status();
  std::unique_ptr<MotionServiceImpl> service(
      new MotionServiceImpl(options, *std::move(control), metrics));
  DeviceStreamsOptions streams;
  streams.sensor_address = options.sensor_address();
  streams.tracking_address = options.tracking_address();
  streams.guidance_body = options.guidance_body();
  service->streams_ = std::make_unique<DeviceStreams>(streams, metrics);
  service->sensor_stub_ = v1::SensorService::NewStub(
      service_kit::CreateClientChannel(options.sensor_address()));
  service->calibration_stub_ = v1::CalibrationService::NewStub(
      service_kit::CreateClientChannel(options.calibration_address()));
  const service_kit::HostPort& listen = parsed.rsi_listen;
  drivers::rsi::RsiServerOptions rsi;
  rsi.bind_host = listen.host;
  rsi.port = listen.port;
  rsi.cycle = absl::Seconds(options.rsi().cycle_s());
  rsi.reply_budget = absl::Seconds(options.rsi().reply_budget_s() > 0
                                       ? options.rsi().reply_budget_s()
                                       : options.rsi().cycle_s() / 2);
  rsi.reply.type = options.rsi().sen_type();
  rsi.realtime_priority = static_cast<int>(options.rsi().realtime_priority());
  // The same test as the control's: a longer IPOC step is a new session
  // after a stop, not missed cycles.
  rsi.new_session_after_cycles =
      static_cast<int>(options.rsi().controller_max_late_packets());
  MotionServiceImpl* self = service.get();
  rsi.on_reply = [self](absl::Duration turnaround) {
    self->OnReply(turnaround);
  };
  auto server = drivers::rsi::RsiServer::Start(
      rsi, [self](const drivers::rsi::RobotState& t) {
        return self->OnTelegram(t);
      });
  if (!server.ok()) {
    service->Shutdown();
    return absl::UnavailableError(absl::StrCat("rsi.listen ",
                                               options.rsi().listen(), ": ",
                                               server.status().message()));
  }
  service->server_ = *std::move(server);
  service->rsi_listen_address_ =
      absl::StrCat(listen.host, ":", service->server_->port());
  if (!service->server_->realtime_error().empty()) {
    spdlog::warn("RSI: {}", service->server_->realtime_error());
  }
  service->publisher_ = std::thread([self] { self->Publisher(); });
  return service;
}

MotionServiceImpl::MotionServiceImpl(const MotionOptions& options,
                                     std::unique_ptr<RsiControl> control,
                                     service_kit::Metrics& metrics)
    : options_(options),
      cycle_s_(options.rsi().cycle_s()),
      link_timeout_s_(options.rsi().link_timeout_s() > 0
                          ? options.rsi().link_timeout_s()
                          : 0.05),
      control_(std::move(control)),
      moves_total_(metrics.AddCounter(
          "moves_total", "Moves ended, by result (done, failed).")),
      stops_total_(metrics.AddCounter(
          "stops_total",
          "Motions stopped, by reason (the safety monitors' and the laws' "
          "stop reasons; requested = Stop).")),
      telegrams_total_(
          metrics
              .AddCounter("rsi_telegrams_total",
                          "RSI telegrams received from the controller.")
              .With({})),
      late_replies_total_(
          metrics
              .AddCounter("rsi_late_replies_total",
                          "RSI replies sent later than the reply budget "
                          "after their telegram.")
              .With({})),
      off_cycle_total_(
          metrics
              .AddCounter("rsi_off_cycle_telegrams_total",
                          "RSI telegrams whose arrival interval was off the "
                          "cycle by more than 0.5 ms.")
              .With({})),
      missed_cycles_total_(
          metrics
              .AddCounter("rsi_missed_cycles_total",
                          "RSI cycles without a telegram within a session "
                          "(IPOC steps of 2 to rsi.controller_max_late_packets "
                          "cycles; a longer one is a new session).")
              .With({})),
      parse_errors_total_(
          metrics
              .AddCounter("rsi_parse_errors_total",
                          "RSI datagrams that did not parse (unanswered).")
              .With({})),
      stop_replies_total_(
          metrics
              .AddCounter("rsi_stop_replies_total",
                          "RSI telegrams answered with the Stop flag (could "
                          "not be trusted).")
              .With({})),
      moves_done_total_(moves_total_.With({{"result", "done"}})),
      moves_failed_total_(moves_total_.With({{"result", "failed"}})),
      connected_gauge_(metrics
                           .AddGauge("rsi_connected",
                                     "1 while RSI telegrams arrive (within "
                                     "rsi.link_timeout_s), else 0.")
                           .With({})),
      device_connected_gauge_(
          metrics
              .AddGauge("device_connected",
                        "1 while the robot controller's RSI telegrams "
                        "arrive (as rsi_connected; the name every service's "
                        "device gauge has).")
              .With({})),
      controller_late_gauge_(
          metrics
              .AddGauge("rsi_controller_late_telegrams",
                        "The controller's own late-packet count (<Delay>) "
                        "this RSI session.")
              .With({})),
      turnaround_seconds_(
          metrics
              .AddHistogram("rsi_reply_turnaround_seconds",
                            "Receive-to-send time of RSI replies.",
                            {25e-6, 50e-6, 100e-6, 250e-6, 500e-6, 1e-3, 2e-3,
                             4e-3, 8e-3})
              .With({})),
      wrench_age_seconds_(
          metrics
              .AddHistogram("wrench_age_seconds",
                            "Age of the latest F/T sample at each RSI "
                            "telegram (arrival here to the telegram).",
                            AgeBuckets())
              .With({})),
      pose_age_seconds_(
          metrics
              .AddHistogram("pose_age_seconds",
                            "Age of the latest guidance-body frame at each "
                            "RSI telegram (arrival here to the telegram).",
                            AgeBuckets())
              .With({})) {
  rt_.control = control_->snapshot();
  published_rt_.Write(rt_);
  published_ = rt_;
  // Pre-create every label so a scrape shows zeros, not absence.
  for (int r = 1; r < kStopReasonCount; ++r) {
    stops_total_.With({{"reason", StopReasonName(static_cast<StopReason>(r))}});
  }
}

MotionServiceImpl::~MotionServiceImpl() { Shutdown(); }

std::string MotionServiceImpl::MoveMessageLocked(
    const MoveSnapshot& move) const {
  if (move.result != MoveResult::kFailed) return "";
  if (move.stop.reason == StopReason::kRequested) {
    return absl::StrCat("stopped: ", stop_note_);
  }
  return FormatStop(move.stop);
}

void MotionServiceImpl::RequestStop(std::string note) {
  {
    absl::MutexLock lock(&mu_);
    const ControlMode m = published_.control.mode;
    if (m != ControlMode::kMoving) return;
    stop_note_ = std::move(note);
  }
  stop_request_.store(1 + static_cast<int>(StopReason::kRequested));
}

void MotionServiceImpl::Shutdown() {
  if (stop_.exchange(true)) return;
  RequestStop("visforce-motion is shutting down");
  // Keep answering the controller while a move brakes (under 1 s at full
  // speed), so the robot comes to rest instead of holding a moving setpoint.
  if (server_ != nullptr) {
    const double until = service_kit::MonotonicSeconds() + 2.0;
    absl::MutexLock lock(&mu_);
    auto braked = [this]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
      const ControlMode m = published_.control.mode;
      return (m != ControlMode::kStopping && m != ControlMode::kMoving) ||
             !ConnectedLocked(service_kit::MonotonicSeconds());
    };
    while (!braked() && service_kit::MonotonicSeconds() < until) {
      mu_.AwaitWithTimeout(absl::Condition(&braked), absl::Milliseconds(10));
    }
  }
  if (server_ != nullptr) server_->Stop();
  {
    absl::MutexLock lock(&mu_);
    ++generation_;  // wake the waiters
  }
  wakeup_.Notify();
  if (publisher_.joinable()) publisher_.join();
  if (streams_ != nullptr) streams_->Shutdown();
  Drain();  // free what the RSI thread retired last
}

// ---------------------------------------------------------------------------
// RSI thread: no lock, no allocation, no logging in a steady cycle.

absl::StatusOr<drivers::rsi::SensorReply> MotionServiceImpl::OnTelegram(
    const drivers::rsi::RobotState& telegram) {
  const double now = service_kit::MonotonicSeconds();
  int expected = kFree;
  if (!owner_.compare_exchange_strong(expected, kRsi,
                                      std::memory_order_acquire)) {
    // The watchdog is failing the motion after a silence (microseconds):
    // hold still, the same AK as before.
    drivers::rsi::SensorReply hold = last_reply_;
    return hold;
  }
  if (std::unique_ptr<RtCommand> command = commands_.Take()) {
    std::unique_ptr<MotionLaw> retired;
    rt_.command_move_id = control_->Start(std::move(command->law), &retired);
    rt_.command_seq = command->seq;
    command->law = std::move(retired);
    retired_.Push(std::move(command));  // full: freed here (not expected)
  }
  if (const int stop = stop_request_.exchange(0); stop != 0) {
    control_->Stop(static_cast<StopReason>(stop - 1));
  }
  CycleInputs inputs;
  cycle_stat_ = CycleStat{};
  if (streams_ != nullptr) {
    const WrenchSlot w = streams_->wrench().Read();
    if (w.has) {
      WrenchInput in;
      in.F_sensor.force = ToVector3d(w.force_n);
      in.F_sensor.torque = ToVector3d(w.torque_nm);
      in.age_s = now - w.arrival_s;
      in.sequence = w.sequence;
      in.status_word = w.status_word;
      inputs.wrench = in;
      cycle_stat_.wrench_age_s = in.age_s;
    }
    const PoseSlot p = streams_->pose().Read();
    if (p.has) {
      PoseInput in;
      in.X_world_body = ToIsometry(p.X_world_body);
      in.valid = p.valid;
      in.age_s = now - p.arrival_s;
      in.frame = p.frame;
      inputs.guidance = in;
      cycle_stat_.pose_age_s = in.age_s;
    }
  }
  absl::StatusOr<drivers::rsi::SensorReply> reply =
      control_->OnTelegram(telegram, inputs);
  if (reply.ok()) last_reply_ = *reply;
  rt_.receive_s = now;
  ++rt_.generation;
  if (telegram.actual_pose.has_value()) {
    rt_.previous_pose = rt_.pose;
    rt_.previous_pose_ipoc = rt_.pose_ipoc;
    rt_.has_previous_pose = rt_.has_pose;
    rt_.pose = *telegram.actual_pose;
    rt_.pose_ipoc = telegram.ipoc;
    rt_.has_pose = true;
  }
  PublishRt();
  owner_.store(kFree, std::memory_order_release);
  return reply;
}

void MotionServiceImpl::OnReply(absl::Duration turnaround) {
  cycle_stat_.turnaround_s = absl::ToDoubleSeconds(turnaround);
  cycle_stats_.Push(cycle_stat_);  // full: dropped (the publisher is late)
  wakeup_.Notify();
}

void MotionServiceImpl::PublishRt() {
  rt_.control = control_->snapshot();
  published_rt_.Write(rt_);
}

// ---------------------------------------------------------------------------
// Publisher thread.

void MotionServiceImpl::Publisher() {
  uint64_t version = 0;
  while (!stop_.load()) {
    wakeup_.WaitFor(absl::Milliseconds(10));
    uint64_t v = 0;
    const RtPublished p = published_rt_.Read(&v);
    // Records pushed before that snapshot are in the ring now: hand them
    // over first, so a handler that sees its move end has all of them.
    Drain();
    if (v != version) {
      version = v;
      absl::MutexLock lock(&mu_);
      published_ = p;
      generation_ = p.generation;
      const MoveSnapshot& m = p.control.move;
      if (p.control.has_move && m.result != MoveResult::kRunning &&
          (ended_.empty() || ended_.back().id != m.id)) {
        ended_.push_back(m);
        if (ended_.size() > RsiControl::kHistory) ended_.pop_front();
      }
      for (int r = 1; r < kStopReasonCount; ++r) {
        const uint64_t n = p.control.stop_counts[r];
        if (n > exported_stops_[r]) {
          stops_total_
              .With({{"reason", StopReasonName(static_cast<StopReason>(r))}})
              .Increment(static_cast<double>(n - exported_stops_[r]));
          exported_stops_[r] = n;
        }
      }
    }
    ExportCounters(server_->counters());
    const double now = service_kit::MonotonicSeconds();
    const double silent_s = now - p.receive_s;
    const bool connected = silent_s <= link_timeout_s_;
    connected_gauge_.Set(connected ? 1 : 0);
    device_connected_gauge_.Set(connected ? 1 : 0);
    // Once on loss and once on recovery (the RSI thread never logs).
    if (was_connected_ && !connected) {
      lost_since_s_ = now;
      spdlog::warn(
          "RSI: link lost, no telegram for {:.0f} ms after IPOC {} "
          "(rsi.link_timeout_s {:.3f})",
          silent_s * 1e3, p.control.ipoc, link_timeout_s_);
    } else if (!was_connected_ && connected && lost_since_s_ >= 0) {
      spdlog::info("RSI: link back after {:.1f} s: session {}, IPOC {}",
                   now - lost_since_s_, p.control.sessions, p.control.ipoc);
    }
    was_connected_ = connected;
    const ControlMode mode = p.control.mode;
    if (!connected &&
        (mode == ControlMode::kMoving || mode == ControlMode::kStopping)) {
      int expected = kFree;
      if (owner_.compare_exchange_strong(expected, kWatchdog,
                                         std::memory_order_acquire)) {
        control_->LinkLost(silent_s);
        PublishRt();
        owner_.store(kFree, std::memory_order_release);
        wakeup_.Notify();  // publish it now
      }
    }
  }
}

void MotionServiceImpl::Drain() {
  while (std::optional<std::unique_ptr<RtCommand>> c = retired_.Pop()) {
  }  // freed here, off the RSI thread
  while (std::optional<CycleStat> s = cycle_stats_.Pop()) {
    if (s->wrench_age_s >= 0) wrench_age_seconds_.Observe(s->wrench_age_s);
    if (s->pose_age_s >= 0) pose_age_seconds_.Observe(s->pose_age_s);
    if (s->turnaround_s >= 0) turnaround_seconds_.Observe(s->turnaround_s);
  }
  std::optional<MotionRecord> r = control_->records().Pop();
  if (!r.has_value()) return;
  absl::MutexLock lock(&mu_);
  constexpr size_t kMaxRecords = 1 << 16;  // 4.4 min at 4 ms
  for (; r.has_value(); r = control_->records().Pop()) {
    records_.push_back(*r);
    if (records_.size() > kMaxRecords) {
      records_.pop_front();
      ++records_base_;
    }
  }
}

bool MotionServiceImpl::ConnectedLocked(double now_s) const {
  return now_s - published_.receive_s <= link_timeout_s_;
}

absl::Status MotionServiceImpl::NotConnectedLocked(double now_s) const {
  return absl::FailedPreconditionError(
      published_.control.telegrams == 0
          ? absl::StrCat("RSI is not connected: no telegram from the "
                         "controller yet on rsi.listen ",
                         options_.rsi().listen(),
                         "; start the RSI program on the controller (or "
                         "the cell twin) with that address as target")
          : absl::StrFormat("RSI is not connected: the last telegram "
                            "(IPOC %d) came %.1f s ago; restart the RSI "
                            "program on the controller",
                            published_.control.ipoc,
                            now_s - published_.receive_s));
}

void MotionServiceImpl::ExportCounters(
    const drivers::rsi::RsiServerCounters& c) {
  const auto add = [](service_kit::Counter& counter, uint64_t now,
                      uint64_t before) {
    if (now > before) counter.Increment(static_cast<double>(now - before));
  };
  add(telegrams_total_, c.telegrams, exported_.telegrams);
  add(late_replies_total_, c.late_replies, exported_.late_replies);
  add(off_cycle_total_, c.off_cycle_telegrams, exported_.off_cycle_telegrams);
  add(missed_cycles_total_, c.missed_cycles, exported_.missed_cycles);
  add(parse_errors_total_, c.parse_errors, exported_.parse_errors);
  add(stop_replies_total_, c.handler_errors, exported_.handler_errors);
  controller_late_gauge_.Set(static_cast<double>(c.controller_late_telegrams));
  exported_ = c;
}

v1::RobotState MotionServiceImpl::StateLocked(
    const drivers::rsi::RsiServerCounters& c) const {
  const double now = service_kit::MonotonicSeconds();
  const bool connected = ConnectedLocked(now);
  const ControlSnapshot& s = published_.control;
  v1::RobotState out;
  out.set_mode(ToProto(s.mode, connected));
  if (s.has_telegram) {
    *out.mutable_joints() = geometry::ToProto(s.measured);
    *out.mutable_setpoint_joints() = geometry::ToProto(s.setpoint);
    *out.mutable_commanded_joints() = geometry::ToProto(s.commanded);
    *out.mutable_time() =
        service_kit::ToSampleTime(published_.receive_s, s.ipoc);
  }
  if (published_.has_pose) {
    const geometry::KukaFrame k = drivers::rsi::ToKukaFrame(published_.pose);
    const Eigen::Isometry3d X_base_tool = geometry::TransformFromKuka(k);
    *out.mutable_x_base_tool() = geometry::ToProto(X_base_tool, "base", "tool");
    *out.mutable_kuka() = geometry::ToProto(k);
    if (published_.has_previous_pose &&
        published_.pose_ipoc > published_.previous_pose_ipoc) {
      // Body twist over the last IPOC step (IPOC counts milliseconds).
      const double dt = static_cast<double>(published_.pose_ipoc -
                                            published_.previous_pose_ipoc) *
                        1e-3;
      const Eigen::Isometry3d X_prev = geometry::TransformFromKuka(
          drivers::rsi::ToKukaFrame(published_.previous_pose));
      const Eigen::Matrix<double, 6, 1> xi =
          geometry::LogSE3(X_prev.inverse() * X_base_tool) / dt;
      geometry::Twist V;
      V.linear = xi.head<3>();
      V.angular = xi.tail<3>();
      *out.mutable_v_tool() = geometry::ToProto(V, "tool");
    }
  }
  v1::RsiLinkStatus& rsi = *out.mutable_rsi();
  rsi.set_connected(connected);
  rsi.set_ipoc(s.ipoc);  // the telegram this state is from
  rsi.set_late_replies(c.late_replies);
  rsi.set_off_cycle_packets(c.off_cycle_telegrams);
  rsi.set_cycle_s(cycle_s_);
  rsi.set_listen_address(rsi_listen_address_);
  if (c.controller.has_value()) {
    rsi.set_controller_address(c.controller->ToString());
  }
  rsi.set_telegrams(c.telegrams);
  rsi.set_missed_cycles(c.missed_cycles);
  rsi.set_parse_errors(c.parse_errors);
  rsi.set_stop_replies(c.handler_errors);
  rsi.set_controller_late_telegrams(c.controller_late_telegrams);
  rsi.set_sessions(s.sessions);
  rsi.set_max_turnaround_s(absl::ToDoubleSeconds(c.max_turnaround));
  if (c.max_turnaround_at != absl::InfinitePast()) {
    *rsi.mutable_max_turnaround_time() =
        service_kit::ToProtoTimestamp(c.max_turnaround_at);
  }
  rsi.set_realtime(server_ != nullptr && server_->realtime());
  rsi.set_last_telegram_age_s(s.telegrams > 0 ? now - published_.receive_s
                                              : -1);
  rsi.set_last_error(c.last_error);
  *out.mutable_x_flange_tool() =
      geometry::ToProto(control_->cell().X_flange_tool, "flange", "tool");
  *out.mutable_x_flange_sensor() =
      geometry::ToProto(control_->cell().X_flange_sensor, "flange", "sensor");
  v1::ToolCheck& tool = *out.mutable_tool_check();
  tool.set_checked(s.tool.checked);
  tool.set_ok(s.tool.ok);
  tool.set_position_error_m(s.tool.position_error_m);
  tool.set_angle_error_rad(s.tool.angle_error_rad);
  if (s.tool.checked) {
    *tool.mutable_x_base_tool_fk() =
        geometry::ToProto(ToIsometry(s.tool.X_base_tool_fk), "base", "tool");
  }
  if (streams_ != nullptr) {
    out.set_wrench_stream_connected(streams_->wrench_connected());
    out.set_pose_stream_connected(streams_->pose_connected());
    const WrenchSlot w = streams_->wrench().Read();
    const PoseSlot p = streams_->pose().Read();
    out.set_wrench_age_s(w.has ? now - w.arrival_s : -1);
    out.set_pose_age_s(p.has ? now - p.arrival_s : -1);
  }
  if (s.last_fault.reason != StopReason::kNone) {
    out.set_last_fault(FormatStop(s.last_fault));
  }
  if (s.has_move) {
    v1::MoveSummary& m = *out.mutable_move();
    m.set_id(s.move.id);
    m.set_result(MoveResultName(s.move.result));
    m.set_message(MoveMessageLocked(s.move));
    *m.mutable_target() = geometry::ToProto(s.move.target);
    m.set_planned_duration_s(s.move.planned_duration_s);
    m.set_elapsed_s(static_cast<double>(s.move.cycles) * cycle_s_);
  }
  return out;
}

v1::RobotState MotionServiceImpl::State() const {
  const drivers::rsi::RsiServerCounters c = server_->counters();
  absl::MutexLock lock(&mu_);
  return StateLocked(c);
}

grpc::Status MotionServiceImpl::GetState(grpc::ServerContext*,
                                         const v1::GetStateRequest*,
                                         v1::RobotState* response) {
  *response = State();
  return grpc::Status::OK;
}

grpc::Status MotionServiceImpl::StreamState(
    grpc::ServerContext* context, const v1::StreamStateRequest* request,
    grpc::ServerWriter<v1::RobotState>* writer) {
  const uint64_t every = std::max<uint32_t>(1, request->decimation());
  uint64_t seen = 0;
  uint64_t next = 0;  // generation (telegram count) of the next state due
  for (;;) {
    // Without telegrams (RSI down) a state still goes out every
    // kIdleStateInterval_s, saying DISCONNECTED (or FAULT).
    const bool telegram = service_kit::WaitForUpdate(
        mu_, generation_, stop_, context, &seen,
        service_kit::MonotonicSeconds() + kIdleStateInterval_s);
    if (stop_ || context->IsCancelled()) break;
    if (telegram && seen < next) continue;
    const drivers::rsi::RsiServerCounters c = server_->counters();
    v1::RobotState state;
    {
      absl::MutexLock lock(&mu_);
      // Count from the telegram the state is built from, so the states are
      // `every` telegrams apart however late this thread wakes.
      next = generation_ + every;
      state = StateLocked(c);
    }
    if (!writer->Write(state)) break;
  }
  return grpc::Status::OK;
}

grpc::Status MotionServiceImpl::MoveJoints(grpc::ServerContext* context,
                                           const v1::MoveJointsRequest* request,
                                           v1::MoveResult* response) {
  return service_kit::ToGrpcStatus(DoMoveJoints(*request, context, response));
}

grpc::Status MotionServiceImpl::MoveLinear(grpc::ServerContext* context,
                                           const v1::MoveLinearRequest* request,
                                           v1::MoveResult* response) {
  return service_kit::ToGrpcStatus(DoMoveLinear(*request, context, response));
}

grpc::Status MotionServiceImpl::ExecuteTrajectory(
    grpc::ServerContext* context, const v1::ExecuteTrajectoryRequest* request,
    v1::MoveResult* response) {
  return service_kit::ToGrpcStatus(
      DoExecuteTrajectory(*request, context, response));
}

absl::StatusOr<uint64_t> MotionServiceImpl::StartLaw(
    absl::FunctionRef<
        absl::StatusOr<std::unique_ptr<MotionLaw>>(const ControlSnapshot&)>
        prepare) {
  absl::MutexLock command_lock(&command_mu_);
  auto command = std::make_unique<RtCommand>();
  {
    absl::MutexLock lock(&mu_);
    if (stop_) {
      return absl::UnavailableError("visforce-motion is shutting down");
    }
    const double now = service_kit::MonotonicSeconds();
    if (!ConnectedLocked(now)) return NotConnectedLocked(now);
    // Prepared from the state every handler sees (the publisher's copy).
    const ControlSnapshot snapshot = published_.control;
    absl::StatusOr<std::unique_ptr<MotionLaw>> law = prepare(snapshot);
    if (!law.ok()) return law.status();
    command->law = *std::move(law);
  }
  command->seq = next_command_seq_++;
  const uint64_t seq = command->seq;
  if (!commands_.Post(command)) {
    // Only handlers post, one at a time, and each takes its command back
    // or sees it taken: the slot cannot be full.
    return absl::InternalError("the RSI command slot is full");
  }
  absl::MutexLock lock(&mu_);
  auto taken = [this, seq]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
    return published_.command_seq >= seq || stop_.load();
  };
  // Normally taken within a cycle; give the link its timeout.
  const absl::Duration wait = absl::Seconds(link_timeout_s_ + 4 * cycle_s_);
  if (!mu_.AwaitWithTimeout(absl::Condition(&taken), wait) ||
      published_.command_seq < seq) {
    if (std::unique_ptr<RtCommand> back = commands_.Take()) {
      const double now = service_kit::MonotonicSeconds();
      if (!ConnectedLocked(now)) return NotConnectedLocked(now);
      return absl::UnavailableError(
          "the RSI thread did not take the command in time");
    }
    // Taken meanwhile: its answer is being published.
    mu_.Await(absl::Condition(&taken));
  }
  if (published_.command_seq != seq || published_.command_move_id == 0) {
    return absl::FailedPreconditionError(absl::StrCat(
        "the move was refused at start: ",
        StartRefusalName(published_.control.last_command.refusal)));
  }
  return published_.command_move_id;
}

std::optional<MoveSnapshot> MotionServiceImpl::FindMoveLocked(
    uint64_t id) const {
  if (published_.control.has_move && published_.control.move.id == id) {
    return published_.control.move;
  }
  for (const MoveSnapshot& m : ended_) {
    if (m.id == id) return m;
  }
  return std::nullopt;
}

absl::Status MotionServiceImpl::WaitForMove(absl::string_view what,
                                            absl::string_view detail,
                                            uint64_t id,
                                            grpc::ServerContext* context,
                                            v1::MoveResult* response) {
  const double start = service_kit::MonotonicSeconds();
  MoveSnapshot move;
  std::string message;
  bool cancelled = false;
  while (true) {
    std::string stop_note;
    {
      absl::MutexLock lock(&mu_);
      auto ended = [this, id]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
        const std::optional<MoveSnapshot> m = FindMoveLocked(id);
        return !m.has_value() || m->result != MoveResult::kRunning;
      };
      if (mu_.AwaitWithTimeout(absl::Condition(&ended),
                               absl::Milliseconds(50))) {
        // Ended, and among the last kHistory (a later move cannot have
        // started and ended that often before this thread woke).
        move = FindMoveLocked(id).value_or(MoveSnapshot{});
        message = MoveMessageLocked(move);
        break;
      }
      if (!cancelled && (context->IsCancelled() || stop_)) {
        cancelled = true;
        stop_note = stop_ ? "visforce-motion is shutting down"
                          : absl::StrCat("the ", what, " caller went away");
      }
    }
    if (!stop_note.empty()) RequestStop(std::move(stop_note));
  }
  (move.result == MoveResult::kDone ? moves_done_total_ : moves_failed_total_)
      .Increment();
  *response->mutable_final_state() = State();
  response->set_duration_s(service_kit::MonotonicSeconds() - start);
  if (move.result == MoveResult::kDone) return absl::OkStatus();
  const absl::Status aborted = absl::AbortedError(absl::StrFormat(
      "%s %d%s did not complete: %s (after %.3f s of %.3f s planned)", what, id,
      detail, message, static_cast<double>(move.cycles) * cycle_s_,
      move.planned_duration_s));
  spdlog::warn("{}", std::string(aborted.message()));  // one caller a move
  return aborted;
}

absl::Status MotionServiceImpl::DoMoveJoints(
    const v1::MoveJointsRequest& request, grpc::ServerContext* context,
    v1::MoveResult* response) {
  absl::StatusOr<geometry::Joints> target =
      geometry::FromProto(request.target(), "target");
  if (!target.ok()) return target.status();
  const double fraction =
      request.speed_fraction() == 0 ? 0.1 : request.speed_fraction();
  // 1e-300 planned a 4.7e297 s move that held every other move (issue 13).
  if (absl::Status s = service_kit::CheckRange(
          "speed_fraction", fraction, trajectory::kMinSpeedFraction, 1, "");
      !s.ok()) {
    return s;
  }
  absl::StatusOr<uint64_t> id = StartLaw([&](const ControlSnapshot& s) {
    return PrepareMoveJoints(control_->cell(), s, *target, fraction);
  });
  if (!id.ok()) return id.status();
  return WaitForMove("MoveJoints",
                     absl::StrCat(" to ", JointsToString(*target)), *id,
                     context, response);
}

absl::Status MotionServiceImpl::DoMoveLinear(
    const v1::MoveLinearRequest& request, grpc::ServerContext* context,
    v1::MoveResult* response) {
  if (!request.has_x_base_tool_target()) {
    return absl::InvalidArgumentError(
        "X_base_tool_target: required (the tool pose in base to move to)");
  }
  absl::StatusOr<Eigen::Isometry3d> target = geometry::FromProto(
      request.x_base_tool_target(), "X_base_tool_target", "base", "tool");
  if (!target.ok()) return target.status();
  const double v = request.max_linear_speed_mps() == 0
                       ? kDefaultLinearSpeedMps
                       : request.max_linear_speed_mps();
  const double w = request.max_angular_speed_radps() == 0
                       ? kDefaultAngularSpeedRadS
                       : request.max_angular_speed_radps();
  absl::StatusOr<uint64_t> id =
      StartCartesianLaw([&](const ControlSnapshot& s) {
        return PrepareMoveLinear(control_->cell(), s, *target, v, w);
      });
  if (!id.ok()) return id.status();
  return WaitForMove("MoveLinear", "", *id, context, response);
}

absl::Status MotionServiceImpl::DoExecuteTrajectory(
    const v1::ExecuteTrajectoryRequest& request, grpc::ServerContext* context,
    v1::MoveResult* response) {
  const auto& points = request.trajectory().points();
  if (points.size() < 2) {
    return absl::InvalidArgumentError(absl::StrCat(
        "trajectory.points: ", points.size(),
        " given; a trajectory needs at least 2 (planning.PlanApproach)"));
  }
  std::vector<TimedJoints> samples;
  samples.reserve(points.size());
  for (int i = 0; i < points.size(); ++i) {
    v1::JointPositions q;
    *q.mutable_positions() = points[i].positions();
    absl::StatusOr<geometry::Joints> joints = geometry::FromProto(
        q, absl::StrCat("trajectory.points[", i, "].positions"));
    if (!joints.ok()) return joints.status();
    samples.push_back({points[i].time_from_start_s(), *joints});
  }
  absl::StatusOr<uint64_t> id = StartLaw([&](const ControlSnapshot& s) {
    return PrepareTrajectory(control_->cell(), s, samples);
  });
  if (!id.ok()) return id.status();
  return WaitForMove("ExecuteTrajectory", "", *id, context, response);
}

absl::StatusOr<force::Payload> MotionServiceImpl::GetPayload() {
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() +
                       std::chrono::seconds(2));
  v1::PayloadModel p;
  const grpc::Status s = sensor_stub_->GetPayload(&context, {}, &p);
  if (s.error_code() == grpc::StatusCode::NOT_FOUND) {
    return absl::FailedPreconditionError(
        absl::StrCat("sensor at ", options_.sensor_address(),
                     " has no payload model for gravity compensation: run "
                     "SensorService/IdentifyPayload (or SetPayload) first"));
  }
  if (!s.ok()) {
    return absl::UnavailableError(
        absl::StrCat("sensor at ", options_.sensor_address(),
                     ": GetPayload failed: ", s.error_message()));
  }
  absl::StatusOr<Eigen::Vector3d> com =
      geometry::FromProto(p.p_sensor_com(), "payload.p_sensor_com");
  if (!com.ok()) return com.status();
  absl::StatusOr<geometry::Wrench> bias =
      geometry::FromProto(p.bias(), "payload.bias", "sensor");
  if (!bias.ok()) return bias.status();
  return force::Payload{p.mass_kg(), *com, *bias};
}

absl::StatusOr<uint64_t> MotionServiceImpl::StartCartesianLaw(
    absl::FunctionRef<
        absl::StatusOr<std::unique_ptr<MotionLaw>>(const ControlSnapshot&)>
        prepare) {
  return StartLaw([&](const ControlSnapshot& s)
                      -> absl::StatusOr<std::unique_ptr<MotionLaw>> {
    // Checked first, so a wrong tool is named before anything else.
    if (absl::Status tool = CheckToolForCommand(s); !tool.ok()) return tool;
    return prepare(s);
  });
}

uint64_t MotionServiceImpl::RecordCursor() {
  absl::MutexLock lock(&mu_);
  return records_base_ + records_.size();
}

MoveSnapshot MotionServiceImpl::StreamRecords(
    uint64_t id, uint64_t cursor, absl::string_view what,
    grpc::ServerContext* context,
    absl::FunctionRef<void(const MotionRecord&)> emit) {
  std::optional<MoveSnapshot> ended;
  bool cancelled = false;
  while (!ended.has_value()) {
    std::vector<MotionRecord> batch;
    std::string stop_note;
    {
      absl::MutexLock lock(&mu_);
      auto news = [&]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
        const std::optional<MoveSnapshot> m = FindMoveLocked(id);
        return records_base_ + records_.size() > cursor || !m.has_value() ||
               m->result != MoveResult::kRunning;
      };
      mu_.AwaitWithTimeout(absl::Condition(&news), absl::Milliseconds(50));
      cursor = std::max(cursor, records_base_);
      for (; cursor < records_base_ + records_.size(); ++cursor) {
        const MotionRecord& r = records_[cursor - records_base_];
        if (r.move_id == id) batch.push_back(r);
      }
      const std::optional<MoveSnapshot> m = FindMoveLocked(id);
      if (!m.has_value() || m->result != MoveResult::kRunning) {
        // The publisher drained the records before it published the end.
        ended = m.value_or(MoveSnapshot{});
      } else if (!cancelled && (context->IsCancelled() || stop_)) {
        cancelled = true;
        stop_note = stop_ ? "visforce-motion is shutting down"
                          : absl::StrCat("the ", what, " caller went away");
      }
    }
    if (!stop_note.empty()) RequestStop(std::move(stop_note));
    if (cancelled) continue;
    for (const MotionRecord& r : batch) emit(r);
  }
  return *ended;
}

absl::StatusOr<MotionServiceImpl::HandEye> MotionServiceImpl::GetHandEye(
    const std::string& id) {
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() +
                       std::chrono::seconds(2));
  v1::GetCalibrationRequest request;
  if (id.empty()) {
    request.set_kind(v1::CALIBRATION_KIND_HAND_EYE);
  } else {
    request.set_id(id);
  }
  v1::GetCalibrationResponse response;
  const grpc::Status s =
      calibration_stub_->GetCalibration(&context, request, &response);
  const std::string& where = options_.calibration_address();
  if (s.error_code() == grpc::StatusCode::NOT_FOUND) {
    if (!id.empty()) {
      return absl::NotFoundError(
          absl::StrCat("hand_eye_calibration_id \"", id, "\": calibration at ",
                       where, " has no such record (", s.error_message(), ")"));
    }
    return absl::FailedPreconditionError(
        absl::StrCat("calibration at ", where,
                     " has no active hand-eye to close the loop through: run "
                     "CalibrationService/SolveHandEye (or ActivateCalibration) "
                     "first"));
  }
  if (!s.ok()) {
    return absl::UnavailableError(
        absl::StrCat("calibration at ", where,
                     ": GetCalibration failed: ", s.error_message()));
  }
  if (!response.record().has_hand_eye()) {
    return absl::InvalidArgumentError(
        absl::StrCat("hand_eye_calibration_id \"", id, "\": record ",
                     response.record().id(), " is not a hand-eye calibration"));
  }
  const v1::HandEyeCalibration& h = response.record().hand_eye();
  absl::StatusOr<Eigen::Isometry3d> wb = geometry::FromProto(
      h.x_world_base(), "hand_eye.X_world_base", "world", "base");
  if (!wb.ok()) return wb.status();
  absl::StatusOr<Eigen::Isometry3d> te =
      geometry::FromProto(h.x_tool_eebody(), "hand_eye.X_tool_eebody", "tool",
                          options_.guidance_body());
  if (!te.ok()) return te.status();
  return HandEye{*wb, *te};
}

grpc::Status MotionServiceImpl::Approach(
    grpc::ServerContext* context, const v1::ApproachRequest* request,
    grpc::ServerWriter<v1::ApproachEvent>* writer) {
  return service_kit::ToGrpcStatus(DoApproach(*request, context, writer));
}

absl::Status MotionServiceImpl::DoApproach(
    const v1::ApproachRequest& request, grpc::ServerContext* context,
    grpc::ServerWriter<v1::ApproachEvent>* writer) {
  if (!request.has_x_base_tool_target()) {
    return absl::InvalidArgumentError(
        "X_base_tool_target: required (the assembled tool pose in base, "
        "planning's ComputeTargetPose; the approach runs along its tool z)");
  }
  absl::StatusOr<Eigen::Isometry3d> target = geometry::FromProto(
      request.x_base_tool_target(), "X_base_tool_target", "base", "tool");
  if (!target.ok()) return target.status();
  if (!request.guidance_body().empty() &&
      request.guidance_body() != options_.guidance_body()) {
    return absl::InvalidArgumentError(
        absl::StrCat("guidance_body: \"", request.guidance_body(),
                     "\"; motion follows \"", options_.guidance_body(),
                     "\" (its guidance_body option, subscribed at start-up)"));
  }
  ApproachParams params;
  params.X_base_tool_target = *target;
  if (request.contact_force_n() != 0) {
    params.contact_force_n = request.contact_force_n();
  }
  if (request.max_speed_mps() != 0) {
    params.max_speed_mps = request.max_speed_mps();
    params.slow_speed_mps =
        std::min(params.slow_speed_mps, request.max_speed_mps());
  }
  absl::StatusOr<double> gap = service_kit::RequestSeconds(
      request.max_tracking_gap(), "max_tracking_gap", params.max_tracking_gap_s,
      cycle_s_, 1.0);
  if (!gap.ok()) return gap.status();
  params.max_tracking_gap_s = *gap;
  absl::StatusOr<double> step_back = service_kit::RequestSeconds(
      request.contact_step_back(), "contact_step_back",
      params.contact_step_back_s, 0.0, ApproachParams::kMaxContactStepBackS);
  if (!step_back.ok()) return step_back.status();
  params.contact_step_back_s = *step_back;
  absl::StatusOr<HandEye> hand_eye =
      GetHandEye(request.hand_eye_calibration_id());
  if (!hand_eye.ok()) return hand_eye.status();
  params.X_world_base = hand_eye->X_world_base;
  params.X_tool_eebody = hand_eye->X_tool_eebody;
  absl::StatusOr<force::Payload> payload = GetPayload();
  if (!payload.ok()) return payload.status();
  params.payload = *payload;
  const uint64_t cursor = RecordCursor();
  absl::StatusOr<uint64_t> id =
      StartCartesianLaw([&](const ControlSnapshot& s) {
        return PrepareApproach(control_->cell(), s, params);
      });
  if (!id.ok()) return id.status();
  const auto event = [](const MotionRecord& r) {
    v1::ApproachEvent e;
    e.set_remaining_m(r.remaining_m);
    e.set_lateral_error_m(r.lateral_error_m);
    e.set_holding_load(r.holding_load);
    e.mutable_time()->set_source_sequence(r.ipoc);
    e.set_controller_late_telegrams(r.controller_late_telegrams);
    geometry::Wrench F;
    F.force = ToVector3d(r.F_tool);
    F.torque = ToVector3d(r.T_tool);
    *e.mutable_f_tool() = geometry::ToProto(F, "tool");
    geometry::Twist V;
    V.linear = ToVector3d(r.V_tool);
    V.angular = ToVector3d(r.W_tool);
    *e.mutable_v_tool() = geometry::ToProto(V, "tool");
    return e;
  };
  std::optional<MotionRecord> last;
  const MoveSnapshot ended = StreamRecords(*id, cursor, "Approach", context,
                                           [&](const MotionRecord& r) {
                                             last = r;
                                             writer->Write(event(r));
                                           });
  const bool done = ended.result == MoveResult::kDone;
  (done ? moves_done_total_ : moves_failed_total_).Increment();
  // The last event: the state at the end, contact set when it ended on it.
  v1::ApproachEvent final_event =
      last.has_value() ? event(*last) : v1::ApproachEvent();
  *final_event.mutable_state() = State();
  final_event.set_contact(done);
  if (!context->IsCancelled()) writer->Write(final_event);
  if (done) return absl::OkStatus();
  std::string message;
  {
    absl::MutexLock lock(&mu_);
    message = MoveMessageLocked(ended);
  }
  return absl::AbortedError(absl::StrFormat(
      "Approach %d stopped before contact: %s (after %.3f s)", *id, message,
      static_cast<double>(ended.cycles) * cycle_s_));
}

grpc::Status MotionServiceImpl::Insert(
    grpc::ServerContext* context, const v1::InsertRequest* request,
    grpc::ServerWriter<v1::InsertEvent>* writer) {
  return service_kit::ToGrpcStatus(DoInsert(*request, context, writer));
}

absl::Status MotionServiceImpl::DoInsert(
    const v1::InsertRequest& request, grpc::ServerContext* context,
    grpc::ServerWriter<v1::InsertEvent>* writer) {
  if (request.has_insertion_axis_tool()) {
    absl::StatusOr<Eigen::Vector3d> axis = geometry::FromProto(
        request.insertion_axis_tool(), "insertion_axis_tool");
    if (!axis.ok()) return axis.status();
    if ((axis->normalized() - Eigen::Vector3d::UnitZ()).norm() > 1e-9) {
      return absl::InvalidArgumentError(absl::StrCat(
          "insertion_axis_tool: only +z (0, 0, 1) is supported (the tool z "
          "is out of the mounting face); got (",
          axis->x(), ", ", axis->y(), ", ", axis->z(), ")"));
    }
  }
  if (!(request.seat_depth_m() > 0)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "seat_depth_m: ", request.seat_depth_m(),
        "; required, the travel along tool z from here to the seated pose "
        "(target pose minus the pose at contact), metres"));
  }
  InsertParams params;
  params.seat_depth_m = request.seat_depth_m();
  const auto set = [](double value, double* field) {
    if (value != 0) *field = value;
  };
  set(request.force_threshold_n(), &params.force_threshold_n);
  set(request.torque_threshold_nm(), &params.torque_threshold_nm);
  set(request.insertion_force_n(), &params.insertion_force_n);
  set(request.max_stroke_m(), &params.max_stroke_m);
  set(request.abort_force_n(), &params.abort_force_n);
  set(request.abort_torque_nm(), &params.abort_torque_nm);
  set(request.max_speed_mps(), &params.max_speed_mps);
  set(request.lead_in_length_m(), &params.lead_in_length_m);
  set(request.shank_length_m(), &params.shank_length_m);
  set(request.lead_in_half_angle_rad(), &params.lead_in_half_angle_rad);
  params.hold_below_thresholds = request.hold_below_thresholds();
  for (int i = 0; i < request.guide_pins_tool_size(); ++i) {
    absl::StatusOr<Eigen::Vector3d> p = geometry::FromProto(
        request.guide_pins_tool(i), absl::StrCat("guide_pins_tool[", i, "]"));
    if (!p.ok()) return p.status();
    params.guide_pins_tool.push_back(*p);
  }
  // The request's own fields are judged before sensor is asked for the
  // payload (CheckInsertParams again then, with it).
  if (absl::Status s = CheckInsertParams(params); !s.ok()) return s;
  absl::StatusOr<force::Payload> payload = GetPayload();
  if (!payload.ok()) return payload.status();
  params.payload = *payload;
  const uint64_t cursor = RecordCursor();
  absl::StatusOr<uint64_t> id =
      StartCartesianLaw([&](const ControlSnapshot& s) {
        return PrepareInsert(control_->cell(), s, params);
      });
  if (!id.ok()) return id.status();
  const std::optional<MoveSnapshot> ended =
      StreamRecords(*id, cursor, "Insert", context, [&](const MotionRecord& r) {
        v1::InsertEvent e;
        geometry::Wrench F;
        F.force = ToVector3d(r.F_tool);
        F.torque = ToVector3d(r.T_tool);
        *e.mutable_f_tool() = geometry::ToProto(F, "tool");
        geometry::Twist V;
        V.linear = ToVector3d(r.V_tool);
        V.angular = ToVector3d(r.W_tool);
        *e.mutable_v_tool() = geometry::ToProto(V, "tool");
        e.set_depth_m(r.depth_m);
        e.set_seated(r.seated);
        e.set_phase(MotionPhaseName(r.phase));
        e.set_wrench_age_s(r.wrench_age_s);
        e.mutable_time()->set_source_sequence(r.ipoc);
        e.set_controller_late_telegrams(r.controller_late_telegrams);
        writer->Write(e);
      });
  (ended->result == MoveResult::kDone ? moves_done_total_ : moves_failed_total_)
      .Increment();
  if (ended->result == MoveResult::kDone) return absl::OkStatus();
  std::string message;
  {
    absl::MutexLock lock(&mu_);
    message = MoveMessageLocked(*ended);
  }
  return absl::AbortedError(
      absl::StrFormat("Insert %d did not seat: %s (after %.3f s)", *id, message,
                      static_cast<double>(ended->cycles) * cycle_s_));
}

grpc::Status MotionServiceImpl::Stop(grpc::ServerContext*,
                                     const v1::StopRequest* request,
                                     v1::StopResponse* response) {
  RequestStop(request->reason().empty()
                  ? "Stop requested"
                  : absl::StrCat("Stop requested: ", request->reason()));
  {
    // Wait for the brake to end (or the link to drop) so the caller sees
    // the setpoint at rest.
    absl::MutexLock lock(&mu_);
    auto braked = [this]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
      const ControlMode m = published_.control.mode;
      return (m != ControlMode::kStopping && m != ControlMode::kMoving) ||
             !ConnectedLocked(service_kit::MonotonicSeconds());
    };
    const double until = service_kit::MonotonicSeconds() + 3.0;
    while (!braked() && service_kit::MonotonicSeconds() < until) {
      mu_.AwaitWithTimeout(absl::Condition(&braked), absl::Milliseconds(20));
    }
  }
  *response->mutable_state() = State();
  return grpc::Status::OK;
}

absl::StatusOr<std::unique_ptr<service_kit::ServiceInstance>> Create(
    const MotionOptions& options, const ParsedOptions& parsed,
    service_kit::ServiceHost& host) {
  absl::StatusOr<std::unique_ptr<MotionServiceImpl>> service =
      MotionServiceImpl::Start(options, parsed, host.metrics());
  if (!service.ok()) return service.status();
  auto instance = std::make_unique<
      service_kit::OwningInstance<std::unique_ptr<MotionServiceImpl>>>(
      *std::move(service));
  const std::string name = visforce::v1::MotionService::service_full_name();
  host.AddService(instance->service.get(), name);
  // The streams subscribe once every port is bound: a motion that cannot
  // start says why in one line, not after a stream's retry warning.
  host.OnStarted([s = instance->service.get()] { s->StartStreams(); });
  host.OnShutdown([s = instance->service.get()] { s->Shutdown(); });
  spdlog::info(
      "RSI: answering the controller on {} (cycle {} ms, Sen Type "
      "\"{}\")",
      instance->service->rsi_listen_address(), options.rsi().cycle_s() * 1e3,
      options.rsi().sen_type());
  return instance;
}

}  // namespace visforce::motion
