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
Running StartService(const std::string& name, const std::string& config);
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

// The value of one series in a Prometheus text exposition (-1 if absent).
double MetricValue(const std::string& body, const std::string& series);
// That of a running service's /metrics (-1 if absent or unreachable).
double ServiceMetric(const Running& service, const std::string& series);

}  // namespace visforce::testing

#endif  // VISFORCE_TESTS_TWIN_PROCESSES_H_
