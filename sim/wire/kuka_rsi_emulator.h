// The KUKA controller end of RSI on UDP: a thread that, every rsi_cycle_s
// (steady clock, sleep_until), sends the RobotController's <Rob> telegram
// to the PC (visforce-motion's rsi.listen), waits for the <Sen> reply until
// the end of the cycle, and hands it (or "none in time") to the controller.
//
// A reply is on time when it parses, comes from the target's address and
// echoes this cycle's IPOC before the next cycle starts; anything else
// (stale IPOC, unparsable) is counted and left for the controller to count
// as late. After RSI stops (max_late_replies, Stop flag, joint limit,
// RequestStop) no more telegrams are sent, as on a KR C4, until
// RestartRsi(). The robot's joint state is read with robot() (the cellsim
// binary's physics thread, sim/realtime_cell.cc, reads it every 2 ms
// chunk), or pushed on every cycle through options.on_cycle.
#ifndef VISFORCE_SIM_WIRE_KUKA_RSI_EMULATOR_H_
#define VISFORCE_SIM_WIRE_KUKA_RSI_EMULATOR_H_

#include <atomic>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <thread>

#include "absl/base/thread_annotations.h"
#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "libs/drivers/rsi/rsi_codec.h"
#include "libs/drivers/udp/udp_socket.h"
#include "sim/devices/robot_controller.h"
#include "sim/wire/realtime.h"

namespace visforce::sim::wire {

struct KukaRsiEmulatorOptions {
  drivers::udp::Endpoint target;  // the PC's RSI port (motion's rsi.listen)
  std::string bind_host = "0.0.0.0";
  uint16_t local_port = 0;
  // Try SCHED_FIFO for the cycle thread (falls back to normal priority;
  // counters().realtime says which).
  bool realtime = false;
  int realtime_priority = 80;
  int decimals = 6;                        // digits on the wire
  drivers::rsi::SensorReplyOptions reply;  // Stop element name etc.
  size_t interval_window = 20000;          // send intervals kept
  uint64_t loss_seed = 1;                  // SetPacketLoss's draws
  // Called on the cycle thread after every cycle, without the emulator's
  // lock held. Keep it short (it eats into the next cycle).
  std::function<void(const devices::RobotControllerStatus&)> on_cycle;
};

struct KukaRsiCounters {
  uint64_t cycles = 0;
  uint64_t packets_sent = 0;
  uint64_t send_errors = 0;
  uint64_t replies_on_time = 0;
  uint64_t late_replies = 0;       // the controller's count (no reply in time)
  uint64_t stale_replies = 0;      // parsed, wrong IPOC (a late answer)
  uint64_t parse_errors = 0;       // replies that did not parse
  uint64_t foreign_datagrams = 0;  // not from the target's address
  uint64_t overruns = 0;           // cycles that started > 1 cycle late
  // Lost on the wire by the injected packet loss (SetPacketLoss).
  uint64_t telegrams_lost = 0;
  uint64_t replies_lost = 0;
  bool stopped = false;
  devices::StopReason stop_reason = devices::StopReason::kNone;
  std::string stop_message;
  bool realtime = false;  // SCHED_FIFO obtained
  std::string realtime_error;
  // Intervals between consecutive telegrams, seconds, over the window.
  size_t intervals = 0;
  double interval_p50_s = 0;
  double interval_p99_s = 0;
  double interval_max_s = 0;
  // Share of the kept intervals within 4 +- 1 ms (the cycle +- 1 ms).
  double interval_within_1ms = 0;
  std::string last_error;
};

class KukaRsiEmulator {
 public:
  static absl::StatusOr<std::unique_ptr<KukaRsiEmulator>> Start(
      const KukaRsiEmulatorOptions& options,
      devices::RobotController controller);
  ~KukaRsiEmulator();
  KukaRsiEmulator(const KukaRsiEmulator&) = delete;
  KukaRsiEmulator& operator=(const KukaRsiEmulator&) = delete;

  // Joins the cycle thread; idempotent.
  void Stop();
  uint16_t local_port() const { return socket_.local_port(); }

  KukaRsiCounters counters() const;
  devices::RobotControllerStatus robot() const;
  // Operator actions on the emulated controller.
  void RequestStop(const std::string& why);
  void RestartRsi();
  // Drops every reply during the next `cycles` cycles as if lost on the
  // wire (fault injection).
  void DropReplies(uint64_t cycles);
  // Loses each telegram, and each reply, on the wire with probability p
  // (seeded by options.loss_seed); InvalidArgument outside [0, 1].
  absl::Status SetPacketLoss(double probability);

 private:
  KukaRsiEmulator(const KukaRsiEmulatorOptions& options,
                  devices::RobotController controller,
                  drivers::udp::UdpSocket socket);
  void Run();
  // Receives until the reply of `ipoc` or the deadline.
  std::optional<drivers::rsi::SensorReply> AwaitReply(
      uint64_t ipoc, SteadyClock::time_point deadline);

  const KukaRsiEmulatorOptions options_;
  const SteadyClock::duration cycle_;
  drivers::udp::UdpSocket socket_;
  std::atomic<bool> stop_{false};
  std::thread thread_;
  mutable absl::Mutex mu_;
  devices::RobotController controller_ ABSL_GUARDED_BY(mu_);
  KukaRsiCounters counters_ ABSL_GUARDED_BY(mu_);
  IntervalWindow intervals_ ABSL_GUARDED_BY(mu_);
  uint64_t drop_replies_ ABSL_GUARDED_BY(mu_) = 0;
  PacketLoss loss_ ABSL_GUARDED_BY(mu_);
  // loss_.Draw() under mu_.
  bool Lost();
};

}  // namespace visforce::sim::wire

#endif  // VISFORCE_SIM_WIRE_KUKA_RSI_EMULATOR_H_
