// Service binaries as real processes on loopback, for the tests that run the
// services against the cell twin (twin_round_trip_test, metrology_twin_test):
// start one with a config text, wait for conditions, read its metrics.
#ifndef VISFORCE_TESTS_TWIN_PROCESSES_H_
#define VISFORCE_TESTS_TWIN_PROCESSES_H_

#include <grpcpp/channel.h>

#include <chrono>
#include <cstdint>
#include <initializer_list>
#include <memory>
#include <string>
#include <thread>

#include "tests/subprocess.h"

namespace visforce::testing {

std::string ReadFile(const std::string& path);
// `text` in the test's temporary directory as "<pid>_twin_<name>".
std::string WriteTempFile(const std::string& name, const std::string& text);
// A UDP port free right now (bound then released).
uint16_t FreeUdpPort();
// A TCP port free right now (bound then released).
uint16_t FreeTcpPort();

struct Running {
  std::unique_ptr<Subprocess> process;
  std::shared_ptr<grpc::Channel> channel;  // null if it did not start
  ServingEndpoints endpoints;
};

// build/bin/visforce-<name> with `config`, on free ports; waits until it
// serves. Fails the test (channel null) if it does not.
// `listen`: its gRPC address (port 0: any free one, read back from its
// "serving" line).
Running StartService(const std::string& name, const std::string& config,
                     const std::string& listen = "127.0.0.1:0");
// SIGTERM each; expects a clean exit 0 within 20 s.
void StopAll(std::initializer_list<Running*> running);

// The shipped loopback configs, deploy/config/local/<name>.textproto.
std::string LocalConfig(const std::string& name);

// Polls `f` every 20 ms until it returns true or `seconds` pass.
template <typename F>
bool WaitFor(F f, double seconds = 10) {
  const auto until = std::chrono::steady_clock::now() +
                     std::chrono::milliseconds(static_cast<int>(seconds * 1e3));
  while (std::chrono::steady_clock::now() < until) {
    if (f()) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  return f();
}

// True once `tracking` lists `body` as tracked (within 10 s).
bool TrackingSees(const Running& tracking, const std::string& body);

// A path in the test's temporary directory, "<pid>_<name>", with any file
// (and SQLite -wal/-shm) of that name removed.
std::string TempPath(const std::string& name);

// The suite on the cell twin, wired as on a cell: motion first (cellsim's
// RSI connects to it), cellsim, sensor on its Net F/T and tracking on its
// NatNet (at the addresses motion streams from), calibration
// and metrology with fresh stores, planning; started once tracking sees
// ee_body, motion is idle and streams fresh F/T and ee_body samples.
// Every process is checked (ASSERT in the
// caller: ok()).
struct Twin {
  Running motion, cellsim, sensor, tracking, calibration, planning, metrology;
  bool ok() const;
  // deploy/config/local/coordinator.textproto pointed at these services,
  // with its job store at `db`, reports into `report_dir`, then `extra`.
  std::string CoordinatorConfig(const std::string& db,
                                const std::string& report_dir,
                                const std::string& extra = "") const;
  // StopAll, in the reverse order.
  void Stop();
};
// `tag` names the stores (TempPath).
std::unique_ptr<Twin> StartTwin(const std::string& tag);
// Motion streams fresh samples from sensor (under 50 ms old) and tracking
// (under 100 ms): what its guarded moves need.
bool MotionStreamsFresh(const Running& motion);
// The twin's count of RSI replies that came after their cycle, since its
// scenario loaded (cellsim GetSimStatus; -1: not read).
int64_t TwinLateReplies(const Running& cellsim);

// Coordinator options for a job on the twin, shortened where a step can be
// without faking it: a 20 s pivot recording cap (metrology stops earlier
// once coverage and precision suffice), a 0.5 s dwell per hole, moves at
// half speed. As in production: 12 hand-eye poses.
inline constexpr char kTwinJobOptions[] = R"pb(
call_timeout_s: 20
long_call_timeout_s: 300
hand_eye_poses { count: 12 }
move_speed_fraction: 0.5
probe_calibration { duration { seconds: 20 } }
dwell { dwell { nanos: 500000000 } radius_m: 0.0002 timeout { seconds: 30 } }
)pb";

// The value of one series in a Prometheus text exposition (-1 if absent).
double MetricValue(const std::string& body, const std::string& series);
// That of a running service's /metrics (-1 if absent or unreachable).
double ServiceMetric(const Running& service, const std::string& series);

}  // namespace visforce::testing

#endif  // VISFORCE_TESTS_TWIN_PROCESSES_H_
