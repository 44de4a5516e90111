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
#include "libs/service_kit/request_limits.h"
#include "libs/service_kit/sample_time.h"
#include "libs/service_kit/status.h"
#include "libs/service_kit/wait_for_update.h"
#include "libs/trajectory/joint_trajectory.h"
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
    return absl::InvalidArgumentError(absl::StrCat(
        "rsi.reply_budget_s: ", rsi.reply_budget_s(),
        " s; must be in [0, rsi.cycle_s) (0 = half the cycle)"));
  }
  if (rsi.realtime_priority() > 99) {
    return absl::InvalidArgumentError(absl::StrCat(
        "rsi.realtime_priority: ", rsi.realtime_priority(),
        "; SCHED_FIFO priorities are 1-99 (0 = normal priority)"));
  }
  if (!(rsi.link_timeout_s() >= 2 * rsi.cycle_s() &&
        rsi.link_timeout_s() <= 1.0)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "rsi.link_timeout_s: ", rsi.link_timeout_s(),
        " s; must be between two cycles and 1 s"));
  }
  for (const auto& [value, field] :
       {std::pair{options.tracking_address(), "tracking_address"},
        std::pair{options.sensor_address(), "sensor_address"},
        std::pair{options.calibration_address(), "calibration_address"}}) {
    if (auto s = service_kit::CheckAddress(value, field); !s.ok()) return s;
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

const char* ResultName(MoveResult r) {
  switch (r) {
    case MoveResult::kRunning:
      return "running";
    case MoveResult::kDone:
      return "done";
    case MoveResult::kFailed:
      return "failed";
  }
  return "?";
}

}  // namespace

absl::StatusOr<std::unique_ptr<MotionServiceImpl>> MotionServiceImpl::Start(
    const MotionOptions& options, const ParsedOptions& parsed,
    service_kit::Metrics& metrics) {
  RsiJointControlOptions control_options;
  control_options.cycle_s = options.rsi().cycle_s();
  control_options.controller_max_late_packets =
      static_cast<int>(options.rsi().controller_max_late_packets());
  absl::StatusOr<RsiJointControl> control =
      RsiJointControl::Create(control_options);
  if (!control.ok()) return control.status();
  std::unique_ptr<MotionServiceImpl> service(
      new MotionServiceImpl(options, *std::move(control), metrics));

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
    self->turnaround_seconds_.Observe(absl::ToDoubleSeconds(turnaround));
  };
  auto server = drivers::rsi::RsiServer::Start(
      rsi, [self](const drivers::rsi::RobotState& t) {
        return self->OnTelegram(t);
      });
  if (!server.ok()) {
    return absl::UnavailableError(absl::StrCat(
        "rsi.listen ", options.rsi().listen(), ": ", server.status().message()));
  }
  service->server_ = *std::move(server);
  service->rsi_listen_address_ =
      absl::StrCat(listen.host, ":", service->server_->port());
  if (!service->server_->realtime_error().empty()) {
    spdlog::warn("RSI: {}", service->server_->realtime_error());
  }
  service->watchdog_ = std::thread([self] { self->Watchdog(); });
  return service;
}

MotionServiceImpl::MotionServiceImpl(const MotionOptions& options,
                                     RsiJointControl control,
                                     service_kit::Metrics& metrics)
    : options_(options),
      cycle_s_(options.rsi().cycle_s()),
      link_timeout_s_(options.rsi().link_timeout_s() > 0
                          ? options.rsi().link_timeout_s()
                          : 0.05),
      control_(std::move(control)),
      moves_total_(metrics.AddCounter(
          "moves_total", "Moves ended, by result (done, failed).")),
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
              .With({})) {}

MotionServiceImpl::~MotionServiceImpl() { Shutdown(); }

void MotionServiceImpl::Shutdown() {
  if (stop_.exchange(true)) return;
  {
    absl::MutexLock lock(&mu_);
    control_.Stop("visforce-motion is shutting down");
    ++generation_;
  }
  // Keep answering the controller while a move brakes (under 1 s at full
  // speed), so the robot comes to rest instead of holding a moving setpoint.
  const double until = service_kit::MonotonicSeconds() + 2.0;
  while (service_kit::MonotonicSeconds() < until) {
    {
      absl::MutexLock lock(&mu_);
      if (control_.status().mode != ControlMode::kStopping ||
          !ConnectedLocked(service_kit::MonotonicSeconds())) {
        break;
      }
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  if (watchdog_.joinable()) watchdog_.join();
  if (server_ != nullptr) server_->Stop();
}

absl::StatusOr<drivers::rsi::SensorReply> MotionServiceImpl::OnTelegram(
    const drivers::rsi::RobotState& telegram) {
  const double now = service_kit::MonotonicSeconds();
  absl::MutexLock lock(&mu_);
  absl::StatusOr<drivers::rsi::SensorReply> reply =
      control_.OnTelegram(telegram);
  ++generation_;
  last_receive_s_ = now;
  if (!reply.ok()) {
    last_telegram_error_ = std::string(reply.status().message());
  }
  if (telegram.actual_pose.has_value()) {
    previous_pose_ = pose_;
    previous_pose_ipoc_ = pose_ipoc_;
    pose_ = telegram.actual_pose;
    pose_ipoc_ = telegram.ipoc;
  }
  return reply;
}

bool MotionServiceImpl::ConnectedLocked(double now_s) const {
  return now_s - last_receive_s_ <= link_timeout_s_;
}

void MotionServiceImpl::Watchdog() {
  while (!stop_.load()) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
    const drivers::rsi::RsiServerCounters c = server_->counters();
    ExportCounters(c);
    // Composed under mu_, written after it: the RSI thread needs mu_ for
    // every telegram and must not wait for a log write.
    std::string lost_line, back_line;
    {
      absl::MutexLock lock(&mu_);
      const double now = service_kit::MonotonicSeconds();
      const bool connected = ConnectedLocked(now);
      connected_gauge_.Set(connected ? 1 : 0);
      device_connected_gauge_.Set(connected ? 1 : 0);
      // Once on loss and once on recovery (the RSI thread never logs).
      if (was_connected_ && !connected) {
        lost_since_s_ = now;
        lost_line = absl::StrFormat(
            "RSI: link lost, no telegram for %.0f ms after IPOC %d from %s "
            "(rsi.link_timeout_s %.3f)",
            (now - last_receive_s_) * 1e3, control_.status().ipoc,
            c.controller.has_value() ? c.controller->ToString() : "-",
            link_timeout_s_);
      } else if (!was_connected_ && connected && lost_since_s_ >= 0) {
        back_line =
            absl::StrFormat("RSI: link back after %.1f s: session %d, IPOC %d",
                            now - lost_since_s_, control_.status().sessions,
                            control_.status().ipoc);
      }
      was_connected_ = connected;
      if (!connected) {
        const ControlMode m = control_.status().mode;
        if (m == ControlMode::kMoving || m == ControlMode::kStopping) {
          control_.LinkLost(absl::StrFormat(
              "no telegram for %.0f ms after IPOC %d (rsi.link_timeout_s "
              "%.3f)",
              (now - last_receive_s_) * 1e3, control_.status().ipoc,
              link_timeout_s_));
          ++generation_;  // wake the waiters
        }
      }
    }
    if (!lost_line.empty()) spdlog::warn("{}", lost_line);
    if (!back_line.empty()) spdlog::info("{}", back_line);
  }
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
  const ControlStatus& s = control_.status();
  v1::RobotState out;
  out.set_mode(ToProto(s.mode, connected));
  if (s.last_telegram.has_value()) {
    const drivers::rsi::RobotState& t = *s.last_telegram;
    if (t.actual_axes.has_value()) {
      *out.mutable_joints() = geometry::ToProto(*t.actual_axes);
    }
    if (t.setpoint_axes.has_value()) {
      *out.mutable_setpoint_joints() = geometry::ToProto(*t.setpoint_axes);
    }
    *out.mutable_commanded_joints() = geometry::ToProto(s.commanded);
    *out.mutable_time() = service_kit::ToSampleTime(last_receive_s_, t.ipoc);
  }
  if (pose_.has_value()) {
    const geometry::KukaFrame k = drivers::rsi::ToKukaFrame(*pose_);
    const Eigen::Isometry3d X_base_tool = geometry::TransformFromKuka(k);
    *out.mutable_x_base_tool() = geometry::ToProto(X_base_tool, "base", "tool");
    *out.mutable_kuka() = geometry::ToProto(k);
    if (previous_pose_.has_value() && pose_ipoc_ > previous_pose_ipoc_) {
      // Body twist over the last IPOC step (IPOC counts milliseconds).
      const double dt = static_cast<double>(pose_ipoc_ - previous_pose_ipoc_) * 1e-3;
      const Eigen::Isometry3d X_prev = geometry::TransformFromKuka(
          drivers::rsi::ToKukaFrame(*previous_pose_));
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
  rsi.set_realtime(server_ != nullptr && server_->realtime());
  rsi.set_last_telegram_age_s(s.telegrams > 0 ? now - last_receive_s_ : -1);
  rsi.set_last_error(c.last_error.empty() ? last_telegram_error_
                                          : c.last_error);
  out.set_last_fault(s.last_fault);
  if (s.move.has_value()) {
    v1::MoveSummary& m = *out.mutable_move();
    m.set_id(s.move->id);
    m.set_result(ResultName(s.move->result));
    m.set_message(s.move->message);
    *m.mutable_target() = geometry::ToProto(s.move->target);
    m.set_planned_duration_s(s.move->planned_duration_s);
    m.set_elapsed_s(static_cast<double>(s.move->cycles) * cycle_s_);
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
  uint64_t id = 0;
  {
    absl::MutexLock lock(&mu_);
    if (stop_) {
      return absl::UnavailableError("visforce-motion is shutting down");
    }
    const double now = service_kit::MonotonicSeconds();
    if (!ConnectedLocked(now)) {
      return absl::FailedPreconditionError(
          control_.status().telegrams == 0
              ? absl::StrCat("RSI is not connected: no telegram from the "
                             "controller yet on rsi.listen ",
                             options_.rsi().listen(),
                             "; start the RSI program on the controller (or "
                             "the cell twin) with that address as target")
              : absl::StrFormat("RSI is not connected: the last telegram "
                                "(IPOC %d) came %.1f s ago; restart the RSI "
                                "program on the controller",
                                control_.status().ipoc, now - last_receive_s_));
    }
    absl::StatusOr<uint64_t> started = control_.MoveJoints(*target, fraction);
    if (!started.ok()) return started.status();
    id = *started;
  }
  const double start = service_kit::MonotonicSeconds();
  MoveRecord move;
  {
    bool cancelled = false;
    absl::MutexLock lock(&mu_);
    auto ended = [this, id]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
      const std::optional<MoveRecord> m = control_.FindMove(id);
      return !m.has_value() || m->result != MoveResult::kRunning;
    };
    while (!mu_.AwaitWithTimeout(absl::Condition(&ended),
                                 absl::Milliseconds(50))) {
      if (!cancelled && (context->IsCancelled() || stop_)) {
        cancelled = true;
        control_.Stop(stop_ ? "visforce-motion is shutting down"
                            : "the MoveJoints caller went away");
      }
      // The watchdog ends with the service; do its job for this move.
      if (stop_ && !ConnectedLocked(service_kit::MonotonicSeconds())) {
        control_.LinkLost("visforce-motion shut down during the move");
      }
    }
    // Ended, and among the last 16 (a later move cannot have started and
    // ended 16 times before this thread woke).
    move = control_.FindMove(id).value_or(MoveRecord{});
  }
  (move.result == MoveResult::kDone ? moves_done_total_ : moves_failed_total_)
      .Increment();
  *response->mutable_final_state() = State();
  response->set_duration_s(service_kit::MonotonicSeconds() - start);
  if (move.result == MoveResult::kDone) return absl::OkStatus();
  const absl::Status aborted = absl::AbortedError(absl::StrFormat(
      "MoveJoints %d to %s did not complete: %s (after %.3f s "
      "of %.3f s planned)",
      id, JointsToString(move.target), move.message,
      static_cast<double>(move.cycles) * cycle_s_, move.planned_duration_s));
  spdlog::warn("{}", std::string(aborted.message()));  // one caller a move
  return aborted;
}

grpc::Status MotionServiceImpl::Stop(grpc::ServerContext*,
                                     const v1::StopRequest* request,
                                     v1::StopResponse* response) {
  {
    absl::MutexLock lock(&mu_);
    control_.Stop(request->reason().empty()
                      ? "Stop requested"
                      : absl::StrCat("Stop requested: ", request->reason()));
    // Wait for the brake to end (or the link to drop) so the caller sees
    // the setpoint at rest.
    auto braked = [this]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
      return control_.status().mode != ControlMode::kStopping ||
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
  std::map<std::string, std::string> unimplemented;
  for (const auto& [method, why] :
       {std::pair{"MoveLinear",
                  "it needs the Cartesian interpolation over RSI (MoveJoints "
                  "works)"},
        std::pair{"ExecuteTrajectory",
                  "it needs the trajectory follower (MoveJoints works)"},
        std::pair{"Approach",
                  "it needs the visual-guidance loop on tracking's poses"},
        std::pair{"Insert",
                  "it needs the hybrid force/position loop on sensor's "
                  "wrenches (paper section 4)"}}) {
    unimplemented[absl::StrCat("/", name, "/", method)] =
        absl::StrCat(name, "/", method, " is not built yet: ", why);
  }
  host.AddService(instance->service.get(), name, unimplemented);
  host.OnShutdown([s = instance->service.get()] { s->Shutdown(); });
  spdlog::info("RSI: answering the controller on {} (cycle {} ms, Sen Type "
               "\"{}\")",
               instance->service->rsi_listen_address(),
               options.rsi().cycle_s() * 1e3, options.rsi().sen_type());
  return instance;
}

}  // namespace visforce::motion
