// Time and memory of the largest requests that grow with their input and
// are now bounded (issue 13): DefineRigidBody (64 markers at most) and a
// List page (at most 1 MiB of records).
//
// Each case runs in a child process and prints its wall time and peak
// resident memory (the child's ru_maxrss). The "before" rows time what
// DefineRigidBody did under the lock the NatNet data thread needs before the
// marker limit (the layout check of a 5,000- and 10,000-marker body). Not a
// test: numbers depend on the machine and its load.
// Usage: request_limits_bench [--before]

#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <Eigen/Core>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <functional>
#include <random>
#include <string>
#include <vector>

#include <grpcpp/grpcpp.h>

#include "absl/strings/str_cat.h"
#include "libs/drivers/udp/udp_socket.h"
#include "libs/geometry/proto_conversions.h"
#include "libs/service_kit/service_host.h"
#include "libs/tracking/pose_window.h"
#include "services/calibration/calibration_store.h"
#include "services/tracking/tracking_service.h"

namespace {

using Clock = std::chrono::steady_clock;

double Since(Clock::time_point start) {
  return std::chrono::duration<double>(Clock::now() - start).count();
}

// Runs `work` in a child; prints the child's wall time and peak RSS, and
// what `work` reports.
void Measure(const std::string& label,
             const std::function<bool(std::string*)>& work) {
  std::fflush(stdout);
  int pipe_fd[2];
  if (pipe(pipe_fd) != 0) return;
  const auto start = Clock::now();
  const pid_t pid = fork();
  if (pid == 0) {
    close(pipe_fd[0]);
    std::string note;
    const bool ok = work(&note);
    (void)!write(pipe_fd[1], note.data(), note.size());
    _exit(ok ? 0 : 1);
  }
  close(pipe_fd[1]);
  std::string note;
  char buffer[256];
  for (ssize_t n; (n = read(pipe_fd[0], buffer, sizeof buffer)) > 0;) {
    note.append(buffer, static_cast<size_t>(n));
  }
  close(pipe_fd[0]);
  int status = 0;
  rusage usage{};
  wait4(pid, &status, 0, &usage);
  std::printf("%-52s %8.3f s %8.1f MB  %s %s\n", label.c_str(), Since(start),
              usage.ru_maxrss / 1024.0,
              WIFEXITED(status) && WEXITSTATUS(status) == 0 ? "ok" : "FAILED",
              note.c_str());
}

// n markers, seeded, uniform in a 0.5 m cube: the layout check forms and
// sorts all n (n - 1) / 2 distances before it can refuse them.
std::vector<Eigen::Vector3d> Markers(int n) {
  std::mt19937 rng(13);
  std::uniform_real_distribution<double> u(-0.25, 0.25);
  std::vector<Eigen::Vector3d> out;
  for (int i = 0; i < n; ++i) out.emplace_back(u(rng), u(rng), u(rng));
  return out;
}

bool LayoutCheck(int n, std::string* note) {
  const std::vector<Eigen::Vector3d> markers = Markers(n);
  const auto start = Clock::now();
  const absl::Status s = visforce::tracking::CheckMarkerLayout(markers, 0.005);
  *note = absl::StrCat("check ", Since(start), " s (", s.ok() ? "ok" : "refused",
                       ")");
  return true;
}

// DefineRigidBody through an in-process tracking service (no tracker: its
// link never connects, which the handler does not need).
bool Define(int markers, int calls, std::string* note) {
  auto silent = visforce::drivers::udp::UdpSocket::Bind("127.0.0.1", 0);
  if (!silent.ok()) return false;
  visforce::tracking::TrackingOptions options =
      visforce::tracking::DefaultOptions();
  options.mutable_natnet()->set_command_port(silent->local().port);
  options.mutable_natnet()->set_data_port(0);
  visforce::service_kit::ServiceHost host("tracking");
  auto instance = visforce::tracking::Create(options, host);
  if (!instance.ok() || !host.Start("127.0.0.1:0", "127.0.0.1:0").ok()) {
    return false;
  }
  auto stub = visforce::v1::TrackingService::NewStub(grpc::CreateChannel(
      absl::StrCat("127.0.0.1:", host.port()),
      grpc::InsecureChannelCredentials()));
  visforce::v1::DefineRigidBodyRequest request;
  request.mutable_body()->set_name("bench_body");
  request.mutable_body()->set_streaming_id(40);
  for (const Eigen::Vector3d& m : Markers(markers)) {
    *request.mutable_body()->add_markers() = visforce::geometry::ToProto(m);
  }
  double worst = 0;
  grpc::Status last;
  for (int i = 0; i < calls; ++i) {
    grpc::ClientContext context;
    visforce::v1::RigidBodyDefinition response;
    const auto start = Clock::now();
    last = stub->DefineRigidBody(&context, request, &response);
    worst = std::max(worst, Since(start));
  }
  *note = absl::StrCat("slowest call ", worst * 1e3, " ms, ",
                       request.ByteSizeLong(), " B request: ",
                       last.ok() ? "OK" : last.error_message().substr(0, 60));
  host.Shutdown(absl::Seconds(1));
  return true;
}

// The first ListCalibrations page of a store of `records` records, each
// with the longest note accepted.
bool ListPage(int records, std::string* note) {
  const std::string path = absl::StrCat("/tmp/request_limits_bench_",
                                        getpid(), ".db");
  for (const char* suffix : {"", "-wal", "-shm"}) {
    unlink(absl::StrCat(path, suffix).c_str());
  }
  bool ok = false;
  {
    auto store = visforce::calibration::CalibrationStore::Open(path);
    if (!store.ok()) return false;
    visforce::v1::CalibrationRecord r;
    r.set_kind(visforce::v1::CALIBRATION_KIND_PROBE_TIP);
    r.set_method("least_squares");
    r.mutable_probe_tip()->set_probe_body("probe");
    r.set_note(std::string(
        visforce::calibration::CalibrationStore::kMaxNoteBytes, 'n'));
    for (int i = 0; i < records; ++i) {
      if (!(*store)->Add(r, {}, false).ok()) return false;
    }
    const auto start = Clock::now();
    auto page = (*store)->List(visforce::v1::CALIBRATION_KIND_UNSPECIFIED,
                               visforce::calibration::CalibrationStore::kMaxPageSize,
                               "");
    const double seconds = Since(start);
    if (page.ok()) {
      size_t bytes = 0;
      for (const auto& record : page->records) bytes += record.ByteSizeLong();
      *note = absl::StrCat(page->records.size(), " records, ", bytes,
                           " B in ", seconds * 1e3, " ms, more: ",
                           page->next_page_token.empty() ? "no" : "yes");
      ok = true;
    }
  }
  for (const char* suffix : {"", "-wal", "-shm"}) {
    unlink(absl::StrCat(path, suffix).c_str());
  }
  return ok;
}

}  // namespace

int main(int argc, char** argv) {
  const bool before = argc > 1 && std::strcmp(argv[1], "--before") == 0;
  std::printf("%-52s %10s %11s\n", "case", "wall", "peak RSS");
  Measure("layout check, 64 markers (largest accepted)",
          [](std::string* n) { return LayoutCheck(64, n); });
  if (before) {
    for (int markers : {5000, 10000}) {
      Measure(absl::StrCat("before: layout check under the lock, ", markers,
                           " markers"),
              [markers](std::string* n) { return LayoutCheck(markers, n); });
    }
  }
  Measure("DefineRigidBody 64 markers x 100 (largest accepted)",
          [](std::string* n) { return Define(64, 100, n); });
  Measure("DefineRigidBody 10000 markers x 10 (refused)",
          [](std::string* n) { return Define(10000, 10, n); });
  Measure("ListCalibrations page of 400 records, 4 KiB notes",
          [](std::string* n) { return ListPage(400, n); });
  return 0;
}
