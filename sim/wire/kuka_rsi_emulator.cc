#include "sim/wire/kuka_rsi_emulator.h"

#include <chrono>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"

namespace visforce::sim::wire {
namespace {

double Seconds(SteadyClock::duration d) {
  return std::chrono::duration<double>(d).count();
}

}  // namespace

absl::StatusOr<std::unique_ptr<KukaRsiEmulator>> KukaRsiEmulator::Start(
    const KukaRsiEmulatorOptions& options,
    devices::RobotController controller) {
  if (options.target.port == 0) {
    return absl::InvalidArgumentError(
        "RSI target port is 0; give the PC's RSI port (motion's rsi.listen)");
  }
  if (options.decimals < 0 || options.decimals > 12) {
    return absl::InvalidArgumentError(
        absl::StrCat("decimals must be in [0, 12], got ", options.decimals));
  }
  absl::StatusOr<drivers::udp::UdpSocket> socket =
      drivers::udp::UdpSocket::Bind(options.bind_host, options.local_port);
  if (!socket.ok()) return socket.status();
  std::unique_ptr<KukaRsiEmulator> e(
      new KukaRsiEmulator(options, std::move(controller), *std::move(socket)));
  e->thread_ = std::thread([p = e.get()] { p->Run(); });
  return e;
}

KukaRsiEmulator::KukaRsiEmulator(const KukaRsiEmulatorOptions& options,
                                 devices::RobotController controller,
                                 drivers::udp::UdpSocket socket)
    : options_(options),
      cycle_(std::chrono::duration_cast<SteadyClock::duration>(
          std::chrono::duration<double>(controller.cycle_s()))),
      socket_(std::move(socket)),
      controller_(std::move(controller)),
      intervals_(options.interval_window),
      loss_(options.loss_seed) {}

KukaRsiEmulator::~KukaRsiEmulator() { Stop(); }

void KukaRsiEmulator::Stop() {
  stop_.store(true);
  if (thread_.joinable()) thread_.join();
}

KukaRsiCounters KukaRsiEmulator::counters() const {
  absl::MutexLock lock(&mu_);
  KukaRsiCounters c = counters_;
  const devices::RobotControllerStatus& s = controller_.status();
  c.late_replies = s.late_replies;
  c.stopped = s.state == devices::RsiState::kStopped;
  c.stop_reason = s.stop_reason;
  c.stop_message = s.stop_message;
  c.intervals = intervals_.total();
  c.interval_p50_s = intervals_.Percentile(0.5);
  c.interval_p99_s = intervals_.Percentile(0.99);
  c.interval_max_s = intervals_.Max();
  const double cycle_s = std::chrono::duration<double>(cycle_).count();
  c.interval_within_1ms =
      intervals_.ShareWithin(cycle_s - 0.001, cycle_s + 0.001);
  return c;
}

devices::RobotControllerStatus KukaRsiEmulator::robot() const {
  absl::MutexLock lock(&mu_);
  return controller_.status();
}

void KukaRsiEmulator::RequestStop(const std::string& why) {
  absl::MutexLock lock(&mu_);
  controller_.RequestStop(why);
}

void KukaRsiEmulator::RestartRsi() {
  absl::MutexLock lock(&mu_);
  controller_.Restart();
}

void KukaRsiEmulator::DropReplies(uint64_t cycles) {
  absl::MutexLock lock(&mu_);
  drop_replies_ += cycles;
}

absl::Status KukaRsiEmulator::SetPacketLoss(double probability) {
  absl::MutexLock lock(&mu_);
  return loss_.Set(probability);
}

bool KukaRsiEmulator::Lost() {
  absl::MutexLock lock(&mu_);
  return loss_.Draw();
}

std::optional<drivers::rsi::SensorReply> KukaRsiEmulator::AwaitReply(
    uint64_t ipoc, SteadyClock::time_point deadline) {
  std::vector<uint8_t> buffer(drivers::rsi::kMaxPacketBytes + 1);
  while (!stop_.load()) {
    if (!WaitReadable(socket_.fd(), deadline).ok()) return std::nullopt;
    absl::StatusOr<drivers::udp::UdpSocket::Received> got =
        socket_.ReceiveInto(absl::MakeSpan(buffer), absl::ZeroDuration());
    if (!got.ok()) {
      if (absl::IsDeadlineExceeded(got.status())) continue;
      absl::MutexLock lock(&mu_);
      ++counters_.parse_errors;  // oversize or socket error
      counters_.last_error = std::string(got.status().message());
      continue;
    }
    if (got->from.ip != options_.target.ip) {
      absl::MutexLock lock(&mu_);
      ++counters_.foreign_datagrams;
      continue;
    }
    absl::StatusOr<drivers::rsi::SensorReply> reply =
        drivers::rsi::DecodeSensorReply(
            absl::string_view(reinterpret_cast<const char*>(buffer.data()),
                              got->size),
            options_.reply);
    if (!reply.ok()) {
      absl::MutexLock lock(&mu_);
      ++counters_.parse_errors;
      counters_.last_error = std::string(reply.status().message());
      continue;
    }
    if (reply->ipoc != ipoc) {
      absl::MutexLock lock(&mu_);
      ++counters_.stale_replies;
      continue;
    }
    if (Lost()) {
      absl::MutexLock lock(&mu_);
      ++counters_.replies_lost;
      continue;  // as if it never arrived
    }
    return *std::move(reply);
  }
  return std::nullopt;
}

void KukaRsiEmulator::Run() {
  if (options_.realtime) {
    absl::Status s = TryRealtimePriority(options_.realtime_priority);
    absl::MutexLock lock(&mu_);
    counters_.realtime = s.ok();
    if (!s.ok()) counters_.realtime_error = std::string(s.message());
  }
  // Time of the previous telegram; none yet (or RSI was off) when unset.
  SteadyClock::time_point last_send{};
  bool have_last_send = false;
  SteadyClock::time_point next = SteadyClock::now();
  while (!stop_.load()) {
    const SteadyClock::time_point deadline = next + cycle_;
    std::optional<drivers::rsi::RobotState> telegram;
    {
      absl::MutexLock lock(&mu_);
      if (controller_.running()) telegram = controller_.Telegram();
    }
    std::optional<drivers::rsi::SensorReply> reply;
    if (telegram.has_value()) {
      absl::StatusOr<std::string> xml =
          drivers::rsi::EncodeRobotState(*telegram, options_.decimals);
      const SteadyClock::time_point sent_at = SteadyClock::now();
      const bool lost = Lost();
      absl::Status s =
          !xml.ok() ? xml.status()
          : lost    ? absl::OkStatus()
                    : socket_.SendTo(*xml, options_.target);
      {
        absl::MutexLock lock(&mu_);
        if (lost) {
          ++counters_.telegrams_lost;  // sent, never arrives
        }
        if (s.ok()) {
          ++counters_.packets_sent;
          if (have_last_send) intervals_.Add(Seconds(sent_at - last_send));
        } else {
          ++counters_.send_errors;
          counters_.last_error = std::string(s.message());
        }
      }
      last_send = sent_at;
      have_last_send = true;
      if (s.ok()) reply = AwaitReply(telegram->ipoc, deadline);
    } else {
      // RSI is off: swallow whatever still arrives, send nothing.
      have_last_send = false;
      (void)AwaitReply(0, deadline);
    }
    devices::RobotControllerStatus status;
    {
      absl::MutexLock lock(&mu_);
      const bool dropped = reply.has_value() && drop_replies_ > 0;
      if (telegram.has_value() && drop_replies_ > 0) --drop_replies_;
      const bool on_time = reply.has_value() && !dropped;
      controller_.EndCycle(on_time ? &*reply : nullptr);
      ++counters_.cycles;
      if (on_time) ++counters_.replies_on_time;
      status = controller_.status();
    }
    if (options_.on_cycle) options_.on_cycle(status);
    next = deadline;
    const SteadyClock::time_point now = SteadyClock::now();
    if (now - next > cycle_) {
      // More than a cycle behind (the machine stalled us): resynchronize
      // rather than bursting telegrams.
      absl::MutexLock lock(&mu_);
      ++counters_.overruns;
      next = now;
    }
    std::this_thread::sleep_until(next);
  }
}

}  // namespace visforce::sim::wire
