// How regular the emulated KUKA controller's 4 ms RSI telegrams are: runs a
// KukaRsiEmulator against an RsiServer that answers at once, on loopback,
// for --seconds (default 5), with SCHED_FIFO when permitted, and prints the
// interval percentiles seen by the sender and by the receiver.
//
//   rsi_interval_bench [seconds] [--no-realtime]
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <thread>
#include <vector>

#include "absl/synchronization/mutex.h"
#include "libs/drivers/rsi/rsi_server.h"
#include "sim/devices/robot_controller.h"
#include "sim/wire/kuka_rsi_emulator.h"

namespace {

namespace rsi = visforce::drivers::rsi;
namespace wire = visforce::sim::wire;
namespace devices = visforce::sim::devices;

double Ms(double s) { return s * 1e3; }

}  // namespace

int main(int argc, char** argv) {
  double seconds = 5;
  bool realtime = true;
  for (int i = 1; i < argc; ++i) {
    if (std::strcmp(argv[i], "--no-realtime") == 0) {
      realtime = false;
    } else {
      seconds = std::atof(argv[i]);
      if (!(seconds > 0)) {
        std::fprintf(stderr, "usage: %s [seconds] [--no-realtime]\n", argv[0]);
        return 2;
      }
    }
  }

  absl::Mutex mu;
  wire::IntervalWindow received(1 << 20);
  wire::SteadyClock::time_point last{};
  rsi::RsiServerOptions so;
  so.bind_host = "127.0.0.1";
  so.port = 0;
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
  std::printf("RSI interval bench: %.1f s, cycle 4 ms, loopback\n", seconds);
  std::printf("  realtime (SCHED_FIFO) for the sender: %s\n",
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
  std::printf(
      "  send interval    p50 %.3f ms  p99 %.3f ms  max %.3f ms "
      "(%zu intervals)\n",
      Ms(c.interval_p50_s), Ms(c.interval_p99_s), Ms(c.interval_max_s),
      c.intervals);
  absl::MutexLock lock(&mu);
  std::printf(
      "  receive interval p50 %.3f ms  p99 %.3f ms  max %.3f ms "
      "(%zu intervals)\n",
      Ms(received.Percentile(0.5)), Ms(received.Percentile(0.99)),
      Ms(received.Max()), received.total());
  const rsi::RsiServerCounters sc = (*server)->counters();
  std::printf(
      "  server: telegrams %llu, missed cycles (IPOC gaps) %llu, "
      "max turnaround %.3f ms\n",
      static_cast<unsigned long long>(sc.telegrams),
      static_cast<unsigned long long>(sc.missed_cycles),
      absl::ToDoubleMilliseconds(sc.max_turnaround));
  return 0;
}
