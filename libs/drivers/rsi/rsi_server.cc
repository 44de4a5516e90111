#include "libs/drivers/rsi/rsi_server.h"

#include <future>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "libs/drivers/common/thread_priority.h"

namespace visforce::drivers::rsi {

absl::StatusOr<std::unique_ptr<RsiServer>> RsiServer::Start(
    const RsiServerOptions& options, Handler handler) {
  if (!handler) return absl::InvalidArgumentError("RSI handler is empty");
  if (options.cycle <= absl::ZeroDuration()) {
    return absl::InvalidArgumentError("RSI cycle must be > 0");
  }
  // Validate the reply options once instead of failing every cycle.
  absl::StatusOr<std::string> probe = EncodeSensorReply({}, options.reply);
  if (!probe.ok()) return probe.status();
  absl::StatusOr<udp::UdpSocket> socket =
      udp::UdpSocket::Bind(options.bind_host, options.port);
  if (!socket.ok()) return socket.status();
  if (options.realtime_priority < 0 || options.realtime_priority > 99) {
    return absl::InvalidArgumentError(absl::StrCat(
        "realtime_priority ", options.realtime_priority,
        " is outside 0-99 (0 = normal priority)"));
  }
  std::unique_ptr<RsiServer> server(
      new RsiServer(options, std::move(handler), *std::move(socket)));
  std::promise<absl::Status> priority;
  std::future<absl::Status> priority_set = priority.get_future();
  server->thread_ = std::thread([s = server.get(), &priority] {
    priority.set_value(s->options_.realtime_priority > 0
                           ? TryRealtimePriority(s->options_.realtime_priority)
                           : absl::OkStatus());
    s->Run();
  });
  const absl::Status got = priority_set.get();
  server->realtime_ = options.realtime_priority > 0 && got.ok();
  if (!got.ok()) server->realtime_error_ = std::string(got.message());
  return server;
}

RsiServer::RsiServer(const RsiServerOptions& options, Handler handler,
                     udp::UdpSocket socket)
    : options_(options),
      handler_(std::move(handler)),
      socket_(std::move(socket)),
      cycle_monitor_(options.cycle) {}

RsiServer::~RsiServer() { Stop(); }

void RsiServer::Stop() {
  stop_.store(true);
  if (thread_.joinable()) thread_.join();
}

RsiServerCounters RsiServer::counters() const {
  absl::MutexLock lock(&mu_);
  return counters_;
}

void RsiServer::Run() {
  std::vector<uint8_t> buffer(kMaxPacketBytes + 1);
  while (!stop_.load()) {
    absl::StatusOr<udp::UdpSocket::Received> got =
        socket_.ReceiveInto(absl::MakeSpan(buffer), absl::Milliseconds(50));
    const absl::Time now = absl::Now();
    if (!got.ok()) {
      if (absl::IsDeadlineExceeded(got.status())) continue;
      absl::MutexLock lock(&mu_);
      ++counters_.parse_errors;  // oversize datagram or socket error
      counters_.last_error = std::string(got.status().message());
      continue;
    }
    HandleDatagram(absl::MakeConstSpan(buffer.data(), got->size), got->from,
                   now);
  }
}

bool CycleMonitor::Observe(absl::Time received) {
  const std::optional<absl::Time> last = last_;
  last_ = received;
  if (!last.has_value()) return false;
  const absl::Duration interval = received - *last;
  if (interval >= 2 * cycle_ - tolerance_) return false;  // a missed cycle
  if (absl::AbsDuration(interval - cycle_) <= tolerance_) return false;
  ++off_cycle_;
  return true;
}

void RsiServer::HandleDatagram(absl::Span<const uint8_t> data,
                               const udp::Endpoint& from, absl::Time received) {
  absl::StatusOr<RobotState> state = DecodeRobotState(absl::string_view(
      reinterpret_cast<const char*>(data.data()), data.size()));
  if (!state.ok()) {
    absl::MutexLock lock(&mu_);
    ++counters_.parse_errors;
    counters_.last_error = std::string(state.status().message());
    return;
  }
  absl::StatusOr<SensorReply> reply = handler_(*state);
  bool handler_failed = !reply.ok();
  std::string handler_error;
  if (handler_failed) {
    handler_error = std::string(reply.status().message());
    reply = SensorReply{};
    reply->stop = true;
  }
  reply->ipoc = state->ipoc;
  absl::StatusOr<std::string> xml = EncodeSensorReply(*reply, options_.reply);
  if (!xml.ok()) {
    // A non-finite correction from the handler: halt instead.
    handler_failed = true;
    handler_error = std::string(xml.status().message());
    SensorReply stop;
    stop.stop = true;
    stop.ipoc = state->ipoc;
    xml = EncodeSensorReply(stop, options_.reply);
  }
  absl::Status sent = socket_.SendTo(*xml, from);
  const absl::Duration turnaround = absl::Now() - received;

  if (sent.ok() && options_.on_reply) options_.on_reply(turnaround);
  absl::MutexLock lock(&mu_);
  ++counters_.telegrams;
  counters_.controller = from;
  if (state->late_telegrams.has_value()) {
    counters_.controller_late_telegrams = *state->late_telegrams;
  }
  // IPOC counts milliseconds; a step of k cycles means k - 1 were missed.
  const int64_t cycle_ms = absl::ToInt64Milliseconds(options_.cycle);
  if (have_ipoc_ && cycle_ms > 0 && state->ipoc > counters_.last_ipoc) {
    const uint64_t step = state->ipoc - counters_.last_ipoc;
    const uint64_t cycles = (step + cycle_ms / 2) / cycle_ms;
    if (options_.new_session_after_cycles > 0 &&
        cycles > static_cast<uint64_t>(options_.new_session_after_cycles)) {
      ++counters_.new_sessions;  // the controller's stopped time
    } else if (cycles > 1) {
      counters_.missed_cycles += cycles - 1;
    }
  }
  have_ipoc_ = true;
  counters_.last_ipoc = state->ipoc;
  if (cycle_monitor_.Observe(received)) ++counters_.off_cycle_telegrams;
  if (handler_failed) {
    ++counters_.handler_errors;
    counters_.last_error = handler_error;
  }
  if (!sent.ok()) {
    ++counters_.send_errors;
    counters_.last_error = std::string(sent.message());
    return;
  }
  ++counters_.replies;
  if (turnaround > counters_.max_turnaround) {
    counters_.max_turnaround = turnaround;
    counters_.max_turnaround_at = received;
  }
  if (turnaround > options_.reply_budget) ++counters_.late_replies;
}

}  // namespace visforce::drivers::rsi
