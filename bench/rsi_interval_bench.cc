// How regular the emulated KUKA controller's 4 ms RSI telegrams are, judged
// against the machine's own floor measured in the same run (issue 9 §3: on
// a shared VM with CPU steal only the ratio means something):
//  1. the floor: a trivial loop at the sender's priority (SCHED_FIFO 80
//     when permitted) sleeping to absolute 4 ms deadlines (clock_nanosleep,
//     TIMER_ABSTIME), for --seconds;
//  2. a KukaRsiEmulator against an RsiServer that answers at once, on
//     loopback, for as long.
// Prints each figure's share of intervals within 4 +- 1 ms beside the
// floor's (and the ratio: the goal is >= 0.98), the server's reply
// turnaround p50/p99/p99.9/max (goal: p99.9 <= 0.5 ms) and late replies.
//
//   rsi_interval_bench [seconds] [--no-realtime] [--floor_only]
//
// --floor_only: just the floor, to run beside the services (scripts/bench
// runs it beside the demo's job).
//
// The floor also lists its stalls, wake-ups over 6 ms apart (the cycle plus
// motion's 2 ms reply budget), with the wall-clock time each ended: a stall
// of a SCHED_FIFO loop that only sleeps is the machine's (a VM's stolen
// time, which this guest's /proc/stat may not count), and motion's
// GetState gives the time of its longest reply turnaround to set beside it.
#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <thread>
#include <vector>

#include <time.h>

#include "absl/synchronization/mutex.h"
#include "absl/time/clock.h"
#include "absl/time/time.h"
#include "libs/drivers/rsi/rsi_server.h"
#include "sim/devices/robot_controller.h"
#include "sim/wire/kuka_rsi_emulator.h"
#include "sim/wire/realtime.h"

namespace {

namespace rsi = visforce::drivers::rsi;
namespace wire = visforce::sim::wire;
namespace devices = visforce::sim::devices;

double Ms(double s) { return s * 1e3; }

constexpr double kStallS = 0.006;  // the cycle plus the 2 ms reply budget

struct Stall {
  absl::Time ended;  // wall clock at the late wake-up
  double interval_s;
};

// The floor: 4 ms absolute deadlines on CLOCK_MONOTONIC, the interval
// between wake-ups kept, and each interval over kStallS with its time.
void FloorLoop(double seconds, bool realtime, wire::IntervalWindow* out,
               std::vector<Stall>* stalls, std::string* priority) {
  if (realtime) {
    const absl::Status s = wire::TryRealtimePriority(80);
    *priority = s.ok() ? "yes" : std::string(s.message());
  } else {
    *priority = "not requested";
  }
  constexpr long kCycleNs = 4'000'000;
  timespec next{};
  clock_gettime(CLOCK_MONOTONIC, &next);
  timespec last = next;
  const long cycles = static_cast<long>(seconds / 0.004);
  for (long i = 0; i < cycles; ++i) {
    next.tv_nsec += kCycleNs;
    if (next.tv_nsec >= 1'000'000'000) {
      next.tv_nsec -= 1'000'000'000;
      ++next.tv_sec;
    }
    while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &next, nullptr) ==
           EINTR) {
    }
    timespec now{};
    clock_gettime(CLOCK_MONOTONIC, &now);
    const double interval =
        static_cast<double>(now.tv_sec - last.tv_sec) +
        1e-9 * static_cast<double>(now.tv_nsec - last.tv_nsec);
    out->Add(interval);
    // The list is reserved up front so the loop never allocates; stalls
    // past its capacity are left out of it (not of the window).
    if (interval > kStallS && stalls->size() < stalls->capacity()) {
      stalls->push_back({absl::Now(), interval});
    }
    last = now;
  }
}

double Within1ms(const wire::IntervalWindow& w) {
  return w.ShareWithin(0.003, 0.005);
}

// The floor's two lines: its priority, then its intervals (the share within
// 4 +- 0.5 ms too: the tolerance of motion's rsi_off_cycle_telegrams_total).
void PrintFloor(const wire::IntervalWindow& floor,
                std::vector<Stall> stalls, const std::string& priority) {
  std::printf("  floor (a loop sleeping to absolute 4 ms deadlines), "
              "SCHED_FIFO: %s\n",
              priority.c_str());
  std::printf(
      "  floor            within 4+-1 ms %6.2f %%  (4+-0.5 ms %6.2f %%)  p50 "
      "%.3f  p99 %.3f  p99.9 %.3f  max %.3f ms (%zu intervals)\n",
      100 * Within1ms(floor), 100 * floor.ShareWithin(0.0035, 0.0045),
      Ms(floor.Percentile(0.5)), Ms(floor.Percentile(0.99)),
      Ms(floor.Percentile(0.999)), Ms(floor.Max()), floor.total());
  double lost_s = 0;
  for (const Stall& st : stalls) lost_s += st.interval_s - 0.004;
  std::printf(
      "  floor stalls    %zu wake-ups over %.0f ms apart, %.1f ms lost "
      "beyond the cycle in all%s\n",
      stalls.size(), Ms(kStallS), Ms(lost_s),
      stalls.empty() ? "" : "; the longest:");
  std::sort(stalls.begin(), stalls.end(), [](const Stall& a, const Stall& b) {
    return a.interval_s > b.interval_s;
  });
  for (size_t i = 0; i < stalls.size() && i < 5; ++i) {
    std::printf("    %.3f ms, ended %s UTC\n", Ms(stalls[i].interval_s),
                absl::FormatTime("%Y-%m-%d %H:%M:%E3S", stalls[i].ended,
                                 absl::UTCTimeZone())
                    .c_str());
  }
}

}  // namespace

int main(int argc, char** argv) {
  double seconds = 5;
  bool realtime = true;
  bool floor_only = false;
  for (int i = 1; i < argc; ++i) {
    if (std::strcmp(argv[i], "--no-realtime") == 0) {
      realtime = false;
    } else if (std::strcmp(argv[i], "--floor_only") == 0) {
      floor_only = true;
    } else {
      seconds = std::atof(argv[i]);
      if (!(seconds > 0)) {
        std::fprintf(stderr,
                     "usage: %s [seconds] [--no-realtime] [--floor_only]\n",
                     argv[0]);
        return 2;
      }
    }
  }

  // 1. The floor, on its own thread (the priority is per thread).
  wire::IntervalWindow floor(1 << 20);
  std::vector<Stall> stalls;
  stalls.reserve(4096);
  std::string floor_priority;
  std::thread([&] {
    FloorLoop(seconds, realtime, &floor, &stalls, &floor_priority);
  }).join();
  if (floor_only) {
    std::printf("RSI interval bench: the floor alone, %.1f s\n", seconds);
    PrintFloor(floor, stalls, floor_priority);
    return 0;
  }

  // 2. RSI.
  absl::Mutex mu;
  wire::IntervalWindow received(1 << 20);
  wire::IntervalWindow turnaround(1 << 20);
  wire::SteadyClock::time_point last{};
  rsi::RsiServerOptions so;
  so.bind_host = "127.0.0.1";
  so.port = 0;
  so.on_reply = [&](absl::Duration t) {
    absl::MutexLock lock(&mu);
    turnaround.Add(absl::ToDoubleSeconds(t));
  };
  auto server = rsi::RsiServer::Start(so, [&](const rsi::RobotState&) {
    const auto now = wire::SteadyClock::now();
    absl::MutexLock lock(&mu);
    if (last != wire::SteadyClock::time_point{}) {
      received.Add(std::chrono::duration<double>(now - last).count());
    }
    last = now;
    return rsi::SensorReply{};
  });
  if (!server.ok()) {
    std::fprintf(stderr, "RsiServer: %s\n",
                 std::string(server.status().message()).c_str());
    return 1;
  }

  visforce::sim::RobotModel model;
  for (double d : {0.0, -90.0, 90.0, 0.0, 0.0, 0.0}) {
    model.mutable_initial_joints()->add_positions(
        d * visforce::kinematics::kDegToRad);
  }
  model.set_rsi_cycle_s(0.004);
  model.set_servo_time_constant_s(0.02);
  model.set_joint_stddev_rad(1e-5);
  model.set_max_late_replies(1000000);  // measure, do not stop
  auto controller = devices::RobotController::Create(model, 1);
  if (!controller.ok()) {
    std::fprintf(stderr, "controller: %s\n",
                 std::string(controller.status().message()).c_str());
    return 1;
  }
  wire::KukaRsiEmulatorOptions eo;
  eo.bind_host = "127.0.0.1";
  eo.target =
      *visforce::drivers::udp::Endpoint::Parse("127.0.0.1", (*server)->port());
  eo.realtime = realtime;
  eo.interval_window = 1 << 20;
  auto emulator = wire::KukaRsiEmulator::Start(eo, *std::move(controller));
  if (!emulator.ok()) {
    std::fprintf(stderr, "emulator: %s\n",
                 std::string(emulator.status().message()).c_str());
    return 1;
  }
  std::this_thread::sleep_for(std::chrono::duration<double>(seconds));
  (*emulator)->Stop();
  (*server)->Stop();

  const wire::KukaRsiCounters c = (*emulator)->counters();
  std::printf("RSI interval bench: %.1f s each, cycle 4 ms, loopback\n",
              seconds);
  PrintFloor(floor, stalls, floor_priority);
  std::printf("  RSI sender, SCHED_FIFO: %s\n",
              !realtime    ? "not requested"
              : c.realtime ? "yes"
                           : c.realtime_error.c_str());
  std::printf(
      "  telegrams sent %llu, replies on time %llu, late %llu, "
      "stale %llu, overruns %llu\n",
      static_cast<unsigned long long>(c.packets_sent),
      static_cast<unsigned long long>(c.replies_on_time),
      static_cast<unsigned long long>(c.late_replies),
      static_cast<unsigned long long>(c.stale_replies),
      static_cast<unsigned long long>(c.overruns));
  const double floor_share = Within1ms(floor);
  auto ratio = [&](double share) {
    return floor_share > 0 ? share / floor_share : 0.0;
  };
  std::printf(
      "  send interval    within 4+-1 ms %6.2f %% (%.3fx the floor)  p50 "
      "%.3f  p99 %.3f  max %.3f ms (%zu intervals)\n",
      100 * c.interval_within_1ms, ratio(c.interval_within_1ms),
      Ms(c.interval_p50_s), Ms(c.interval_p99_s), Ms(c.interval_max_s),
      c.intervals);
  absl::MutexLock lock(&mu);
  std::printf(
      "  receive interval within 4+-1 ms %6.2f %% (%.3fx the floor)  p50 "
      "%.3f  p99 %.3f  max %.3f ms (%zu intervals)\n",
      100 * Within1ms(received), ratio(Within1ms(received)),
      Ms(received.Percentile(0.5)), Ms(received.Percentile(0.99)),
      Ms(received.Max()), received.total());
  const rsi::RsiServerCounters sc = (*server)->counters();
  std::printf(
      "  server: telegrams %llu, missed cycles (IPOC gaps) %llu, late "
      "replies %llu; turnaround p50 %.3f  p99 %.3f  p99.9 %.3f  max %.3f "
      "ms\n",
      static_cast<unsigned long long>(sc.telegrams),
      static_cast<unsigned long long>(sc.missed_cycles),
      static_cast<unsigned long long>(sc.late_replies),
      Ms(turnaround.Percentile(0.5)), Ms(turnaround.Percentile(0.99)),
      Ms(turnaround.Percentile(0.999)), Ms(turnaround.Max()));
  return 0;
}
