// The PC side of an RSI connection: answers every controller telegram from a
// callback, on its own thread.
//
// Per telegram: parse <Rob>, call the handler, build <Sen> with the echoed
// IPOC, send it back to the telegram's source. A telegram that does not
// parse gets no answer (the controller counts it late and, past its limit,
// stops RSI). A handler error is answered with Stop = 1 so the robot halts
// rather than holding a stale correction. Counters say how healthy the link
// is; late_replies counts answers whose receive-to-send time exceeded the
// reply budget (the controller's cycle minus its own margin).
#ifndef VISFORCE_LIBS_DRIVERS_RSI_RSI_SERVER_H_
#define VISFORCE_LIBS_DRIVERS_RSI_RSI_SERVER_H_

#include <atomic>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <thread>

#include "absl/base/thread_annotations.h"
#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/time.h"
#include "libs/drivers/rsi/rsi_codec.h"
#include "libs/drivers/udp/udp_socket.h"

namespace visforce::drivers::rsi {

struct RsiServerOptions {
  std::string bind_host = "0.0.0.0";
  uint16_t port = 49152;  // the port in the controller's RSI_Ethernet.xml
  absl::Duration cycle = absl::Milliseconds(4);  // 4 or 12 ms
  absl::Duration reply_budget = absl::Milliseconds(2);
  SensorReplyOptions reply;
  // Called on the server thread after every reply sent, with its
  // receive-to-send time (for a latency histogram); optional.
  std::function<void(absl::Duration turnaround)> on_reply;
  // SCHED_FIFO priority of the server thread, 1-99; 0 = normal priority.
  // Not permitted (no CAP_SYS_NICE): it runs at normal priority and
  // Start's result says why in realtime_error().
  int realtime_priority = 0;
  // An IPOC step of more than this many cycles is a new RSI session (the
  // controller stopped and RSI was started again; its IPOC ran on
  // meanwhile), not missed cycles; 0 = every step counts as missed.
  int new_session_after_cycles = 0;
};

// Counts telegrams whose arrival interval is off the controller's cycle by
// more than a tolerance (0.5 ms by default): the jitter a KR C4 integrator
// watches, separate from missed cycles. Pure, so it is tested on synthetic
// arrival times.
class CycleMonitor {
 public:
  explicit CycleMonitor(absl::Duration cycle,
                        absl::Duration tolerance = absl::Microseconds(500))
      : cycle_(cycle), tolerance_(tolerance) {}
  // True if this arrival's interval from the previous one is off the cycle.
  // The first arrival, and an interval of two or more cycles (a missed
  // cycle, counted apart), are not judged.
  bool Observe(absl::Time received);
  uint64_t off_cycle() const { return off_cycle_; }

 private:
  absl::Duration cycle_, tolerance_;
  std::optional<absl::Time> last_;
  uint64_t off_cycle_ = 0;
};

struct RsiServerCounters {
  uint64_t telegrams = 0;       // parsed <Rob> telegrams
  uint64_t replies = 0;         // <Sen> sent
  uint64_t parse_errors = 0;    // datagrams that did not parse (unanswered)
  uint64_t handler_errors = 0;  // answered with Stop = 1
  uint64_t send_errors = 0;
  uint64_t late_replies = 0;   // receive-to-send above the budget
  // From IPOC steps larger than one cycle within a session.
  uint64_t missed_cycles = 0;
  // IPOC steps past new_session_after_cycles (not counted as missed).
  uint64_t new_sessions = 0;
  // Arrival interval off the cycle by more than 0.5 ms (CycleMonitor).
  uint64_t off_cycle_telegrams = 0;
  absl::Duration max_turnaround = absl::ZeroDuration();
  // When the telegram with that longest turnaround arrived (wall clock),
  // to set beside what else stalled then (a VM's stolen time, say).
  absl::Time max_turnaround_at = absl::InfinitePast();
  uint64_t last_ipoc = 0;
  int64_t controller_late_telegrams = 0;  // last <Delay D>
  std::string last_error;
  std::optional<udp::Endpoint> controller;  // source of the last telegram
};

class RsiServer {
 public:
  // Returns the reply for one telegram; the server fills in the IPOC.
  using Handler = std::function<absl::StatusOr<SensorReply>(const RobotState&)>;

  static absl::StatusOr<std::unique_ptr<RsiServer>> Start(
      const RsiServerOptions& options, Handler handler);
  ~RsiServer();
  RsiServer(const RsiServer&) = delete;
  RsiServer& operator=(const RsiServer&) = delete;

  void Stop();
  uint16_t port() const { return socket_.local_port(); }
  // Whether the thread got its SCHED_FIFO priority, and why not.
  bool realtime() const { return realtime_; }
  const std::string& realtime_error() const { return realtime_error_; }
  RsiServerCounters counters() const;

 private:
  RsiServer(const RsiServerOptions& options, Handler handler,
            udp::UdpSocket socket);
  void Run();
  void HandleDatagram(absl::Span<const uint8_t> data, const udp::Endpoint& from,
                      absl::Time received);

  const RsiServerOptions options_;
  Handler handler_;
  udp::UdpSocket socket_;
  std::atomic<bool> stop_{false};
  std::thread thread_;
  bool realtime_ = false;       // set before Start returns
  std::string realtime_error_;  // likewise
  mutable absl::Mutex mu_;
  RsiServerCounters counters_ ABSL_GUARDED_BY(mu_);
  bool have_ipoc_ ABSL_GUARDED_BY(mu_) = false;
  CycleMonitor cycle_monitor_ ABSL_GUARDED_BY(mu_);
};

}  // namespace visforce::drivers::rsi

#endif  // VISFORCE_LIBS_DRIVERS_RSI_RSI_SERVER_H_
