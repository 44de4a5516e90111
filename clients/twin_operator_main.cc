// visforce-twin-operator: runs one assembly job on the cell twin with the
// twin's operator (clients/twin_operator.h) doing what the prompts ask, and
// prints a line per finished step and a summary (per-step time, result).
// For scripts/demo; on a real cell the operator is a person and the MES or
// `visforce job run` drives the job.
//
//   visforce-twin-operator [--cacert=FILE [--cert=FILE --key=FILE]
//                           [--servername=NAME]]
//                          [--coordinator=HOST:PORT] [--cellsim=HOST:PORT]
//                          SPEC.json [REQUEST_ID]
// TLS as the visforce CLI takes it (clients/tls_flags.h), for both
// channels; plain text without --cacert.
// Exit 0 if the job succeeded, 1 if not, 2 on bad usage.
#include <cstdio>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include <google/protobuf/util/json_util.h>
#include <grpcpp/grpcpp.h>

#include "absl/strings/match.h"
#include "absl/strings/strip.h"
#include "absl/time/clock.h"
#include "clients/tls_flags.h"
#include "clients/twin_operator.h"
#include "libs/coordinator/job_machine.h"
#include "libs/service_kit/grpc_client_env.h"

namespace {

using visforce::coordinator::FromTimestamp;
using visforce::coordinator::StateName;
using visforce::coordinator::StepName;
namespace v1 = visforce::v1;

int Main(int argc, char** argv) {
  std::string coordinator = "127.0.0.1:50050", cellsim = "127.0.0.1:50059";
  std::vector<std::string> args;
  visforce::service_kit::TlsClientOptions tls_files;
  for (int i = 1; i < argc; ++i) {
    absl::string_view a = argv[i];
    if (visforce::clients::ConsumeTlsFlag(a, tls_files)) continue;
    if (absl::ConsumePrefix(&a, "--coordinator=")) {
      coordinator = std::string(a);
    } else if (absl::ConsumePrefix(&a, "--cellsim=")) {
      cellsim = std::string(a);
    } else {
      args.emplace_back(a);
    }
  }
  if (args.empty() || args.size() > 2) {
    std::fprintf(stderr,
                 "usage: visforce-twin-operator [--cacert=FILE "
                 "[--cert=FILE --key=FILE] [--servername=NAME]] "
                 "[--coordinator=HOST:PORT] [--cellsim=HOST:PORT] SPEC.json "
                 "[REQUEST_ID]\n");
    return 2;
  }
  if (int code = visforce::clients::UseTlsFlags(tls_files); code != 0) {
    return code;
  }
  std::ifstream in(args[0]);
  std::stringstream text;
  text << in.rdbuf();
  v1::CreateJobRequest create;
  if (!in || !google::protobuf::util::JsonStringToMessage(
                  text.str(), create.mutable_spec()).ok()) {
    std::fprintf(stderr, "%s: cannot read a JobSpec (proto JSON)\n",
                 args[0].c_str());
    return 2;
  }
  if (args.size() == 2) create.set_request_id(args[1]);
  auto channel = visforce::service_kit::CreateClientChannel(coordinator);
  auto stub = v1::CoordinatorService::NewStub(channel);
  v1::Job job;
  {
    grpc::ClientContext c;
    grpc::Status s = stub->CreateJob(&c, create, &job);
    if (!s.ok()) {
      std::fprintf(stderr, "CreateJob: %s\n", s.error_message().c_str());
      return 1;
    }
    grpc::ClientContext sc;
    v1::StartJobRequest start;
    start.set_job_id(job.id());
    s = stub->StartJob(&sc, start, &job);
    if (!s.ok()) {
      std::fprintf(stderr, "StartJob: %s\n", s.error_message().c_str());
      return 1;
    }
  }
  std::printf("job %s started\n", job.id().c_str());
  const absl::Time t0 = absl::Now();
  visforce::clients::TwinOperator hand(
      channel, visforce::service_kit::CreateClientChannel(cellsim));
  auto ended = hand.Run(job.id(), [&](const v1::JobEvent& e) {
    if (absl::StrContains(e.message(), " done: ") ||
        e.job_state() == v1::JOB_STATE_FAILED ||
        e.job_state() == v1::JOB_STATE_ABORTED) {
      std::printf("[%6.1f s] %s\n", absl::ToDoubleSeconds(absl::Now() - t0),
                  e.message().c_str());
      std::fflush(stdout);
    }
  });
  if (!ended.ok()) {
    std::fprintf(stderr, "%s\n", std::string(ended.status().message()).c_str());
    return 1;
  }
  std::printf("\n%-18s %-10s %8s\n", "STEP", "STATE", "TIME s");
  for (const v1::JobStep& s : ended->steps()) {
    const double seconds =
        s.has_finished_at() && s.has_started_at()
            ? absl::ToDoubleSeconds(FromTimestamp(s.finished_at()) -
                                    FromTimestamp(s.started_at()))
            : 0;
    std::printf("%-18s %-10s %8.1f\n", StepName(s.kind()).c_str(),
                StateName(s.state()).c_str(), seconds);
  }
  std::printf("job %s %s in %.1f s; seated: %s%s%s\n", ended->id().c_str(),
              StateName(ended->state()).c_str(),
              absl::ToDoubleSeconds(absl::Now() - t0),
              ended->seated() ? "yes" : "no",
              ended->failure().empty() ? "" : "\n  why: ",
              ended->failure().c_str());
  return ended->state() == v1::JOB_STATE_SUCCEEDED ? 0 : 1;
}

}  // namespace

int main(int argc, char** argv) { return Main(argc, argv); }
