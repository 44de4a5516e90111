#include "clients/job_commands.h"

#include <cstdio>
#include <fstream>
#include <iostream>
#include <sstream>
#include <string>
#include <vector>

#include <google/protobuf/util/json_util.h>
#include <grpcpp/grpcpp.h>

#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/strip.h"
#include "libs/coordinator/job_machine.h"
#include "libs/service_kit/grpc_client_env.h"
#include "libs/service_kit/status.h"
#include "visforce/v1/coordinator.grpc.pb.h"

namespace visforce::clients {
namespace {

using v1::CoordinatorService;

int JobUsage() {
  std::fprintf(stderr,
               "usage: visforce job [--coordinator=HOST:PORT] run SPEC.json "
               "[REQUEST_ID]\n"
               "       visforce job watch JOB_ID [FROM_SEQ]\n"
               "       visforce job get JOB_ID\n"
               "       visforce job list [STATE]\n"
               "       visforce job abort JOB_ID [REASON]\n"
               "       visforce job report JOB_ID [--html FILE] [--json FILE]\n");
  return 2;
}

int Failed(const grpc::Status& s, const char* what) {
  std::fprintf(stderr, "%s: %s: %s\n", what,
               service_kit::StatusCodeName(s.error_code()),
               s.error_message().c_str());
  return 1;
}

std::string Json(const google::protobuf::Message& m) {
  std::string out;
  google::protobuf::util::JsonPrintOptions options;
  options.add_whitespace = true;
  options.preserve_proto_field_names = true;
  (void)google::protobuf::util::MessageToJsonString(m, &out, options);
  return out;
}

void PrintEvent(const v1::JobEvent& e) {
  const std::string step = e.step() == v1::STEP_KIND_UNSPECIFIED
                               ? "JOB"
                               : coordinator::StepName(e.step());
  std::printf("[%4llu] %-17s %s\n", static_cast<unsigned long long>(e.seq()),
              step.c_str(), e.message().c_str());
  std::fflush(stdout);
}

bool AskedOnTheTerminal(const v1::JobEvent& e) {
  return e.job_state() == v1::JOB_STATE_WAITING_FOR_OPERATOR &&
         e.step() != v1::STEP_KIND_MEASURE_WORKPIECE &&
         e.step() != v1::STEP_KIND_MEASURE_MOUNT;
}

// Watches until the job ends; with `ask`, operator confirmations are read
// from stdin. Returns the exit code (0 = SUCCEEDED).
int Watch(CoordinatorService::Stub& stub, const std::string& id,
          uint64_t from_seq, bool ask) {
  grpc::ClientContext context;
  v1::WatchJobRequest request;
  request.set_job_id(id);
  request.set_from_seq(from_seq);
  auto reader = stub.WatchJob(&context, request);
  v1::JobEvent e;
  while (reader->Read(&e)) {
    PrintEvent(e);
    if (!ask || !AskedOnTheTerminal(e)) continue;
    std::printf("       confirm %s? [y/N] ", coordinator::StepName(e.step()).c_str());
    std::fflush(stdout);
    std::string answer;
    std::getline(std::cin, answer);
    grpc::ClientContext c;
    v1::ConfirmOperatorStepRequest confirm;
    confirm.set_job_id(id);
    confirm.set_step(e.step());
    confirm.set_confirmed(absl::StartsWith(answer, "y"));
    confirm.set_note(confirm.confirmed() ? "confirmed on the terminal"
                                         : "declined on the terminal");
    v1::Job job;
    grpc::Status s = stub.ConfirmOperatorStep(&c, confirm, &job);
    if (!s.ok()) Failed(s, "ConfirmOperatorStep");
  }
  grpc::Status s = reader->Finish();
  if (!s.ok()) return Failed(s, "WatchJob");
  grpc::ClientContext c;
  v1::GetJobRequest get;
  get.set_job_id(id);
  v1::Job job;
  s = stub.GetJob(&c, get, &job);
  if (!s.ok()) return Failed(s, "GetJob");
  std::printf("job %s %s%s%s\n", job.id().c_str(),
              coordinator::StateName(job.state()).c_str(),
              job.failure().empty() ? "" : ": ", job.failure().c_str());
  return job.state() == v1::JOB_STATE_SUCCEEDED ? 0 : 1;
}

int Run(CoordinatorService::Stub& stub, const std::string& spec_path,
        const std::string& request_id) {
  std::ifstream in(spec_path);
  if (!in) {
    std::fprintf(stderr, "cannot read %s\n", spec_path.c_str());
    return 2;
  }
  std::stringstream text;
  text << in.rdbuf();
  v1::CreateJobRequest create;
  auto parsed =
      google::protobuf::util::JsonStringToMessage(text.str(), create.mutable_spec());
  if (!parsed.ok()) {
    std::fprintf(stderr, "%s: not a JobSpec in proto JSON: %s\n",
                 spec_path.c_str(), parsed.ToString().c_str());
    return 2;
  }
  create.set_request_id(request_id);
  grpc::ClientContext c;
  v1::Job job;
  grpc::Status s = stub.CreateJob(&c, create, &job);
  if (!s.ok()) return Failed(s, "CreateJob");
  std::printf("created %s\n", job.id().c_str());
  grpc::ClientContext sc;
  v1::StartJobRequest start;
  start.set_job_id(job.id());
  s = stub.StartJob(&sc, start, &job);
  if (!s.ok()) return Failed(s, "StartJob");
  return Watch(stub, job.id(), 0, /*ask=*/true);
}

bool WriteFile(const std::string& path, const std::string& text) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out << text;
  out.close();
  if (!out) {
    std::fprintf(stderr, "cannot write %s\n", path.c_str());
    return false;
  }
  std::printf("wrote %s\n", path.c_str());
  return true;
}

// report JOB_ID [--html FILE] [--json FILE]: no file named = the JSON on
// stdout.
int Report(CoordinatorService::Stub& stub, const std::vector<std::string>& args) {
  std::string html_file, json_file;
  for (size_t i = 2; i < args.size(); i += 2) {
    if (i + 1 >= args.size()) return JobUsage();
    if (args[i] == "--html") {
      html_file = args[i + 1];
    } else if (args[i] == "--json") {
      json_file = args[i + 1];
    } else {
      return JobUsage();
    }
  }
  v1::GetJobReportRequest request;
  request.set_job_id(args[1]);
  if (html_file.empty()) request.set_format(v1::REPORT_FORMAT_JSON);
  grpc::ClientContext c;
  v1::JobReport report;
  grpc::Status s = stub.GetJobReport(&c, request, &report);
  if (!s.ok()) return Failed(s, "GetJobReport");
  if (html_file.empty() && json_file.empty()) {
    std::fputs(report.json().c_str(), stdout);
    return 0;
  }
  if (!html_file.empty() && !WriteFile(html_file, report.html())) return 1;
  if (!json_file.empty() && !WriteFile(json_file, report.json())) return 1;
  if (!report.path().empty()) {
    std::printf("the coordinator keeps it at %s\n", report.path().c_str());
  }
  return 0;
}

}  // namespace

int JobCommand(int argc, char** argv) {
  std::string address = "127.0.0.1:50050";
  std::vector<std::string> args;
  for (int i = 2; i < argc; ++i) {
    absl::string_view a = argv[i];
    if (absl::ConsumePrefix(&a, "--coordinator=")) {
      address = std::string(a);
    } else {
      args.emplace_back(a);
    }
  }
  if (args.empty()) return JobUsage();
  auto stub = CoordinatorService::NewStub(service_kit::CreateClientChannel(address));
  const std::string& verb = args[0];
  if (verb == "run" && (args.size() == 2 || args.size() == 3)) {
    return Run(*stub, args[1], args.size() == 3 ? args[2] : "");
  }
  if (verb == "watch" && (args.size() == 2 || args.size() == 3)) {
    uint64_t from = 0;
    if (args.size() == 3 && !absl::SimpleAtoi(args[2], &from)) return JobUsage();
    return Watch(*stub, args[1], from, /*ask=*/false);
  }
  if (verb == "get" && args.size() == 2) {
    grpc::ClientContext c;
    v1::GetJobRequest get;
    get.set_job_id(args[1]);
    v1::Job job;
    grpc::Status s = stub->GetJob(&c, get, &job);
    if (!s.ok()) return Failed(s, "GetJob");
    std::printf("%s\n", Json(job).c_str());
    return 0;
  }
  if (verb == "list" && args.size() <= 2) {
    v1::ListJobsRequest list;
    if (args.size() == 2) {
      v1::JobState state;
      if (!v1::JobState_Parse("JOB_STATE_" + args[1], &state) &&
          !v1::JobState_Parse(args[1], &state)) {
        std::fprintf(stderr, "not a job state: %s (e.g. RUNNING, FAILED)\n",
                     args[1].c_str());
        return 2;
      }
      list.set_state(state);
    }
    // Every page (the service returns 50 jobs a page by default).
    do {
      grpc::ClientContext c;
      v1::ListJobsResponse jobs;
      grpc::Status s = stub->ListJobs(&c, list, &jobs);
      if (!s.ok()) return Failed(s, "ListJobs");
      for (const v1::Job& job : jobs.jobs()) {
        std::printf("%s  %-22s %s\n", job.id().c_str(),
                    coordinator::StateName(job.state()).c_str(),
                    job.failure().c_str());
      }
      list.set_page_token(jobs.next_page_token());
    } while (!list.page_token().empty());
    return 0;
  }
  if (verb == "abort" && (args.size() == 2 || args.size() == 3)) {
    grpc::ClientContext c;
    v1::AbortJobRequest abort;
    abort.set_job_id(args[1]);
    if (args.size() == 3) abort.set_reason(args[2]);
    v1::Job job;
    grpc::Status s = stub->AbortJob(&c, abort, &job);
    if (!s.ok()) return Failed(s, "AbortJob");
    std::printf("job %s %s: %s\n", job.id().c_str(),
                coordinator::StateName(job.state()).c_str(),
                job.failure().c_str());
    return 0;
  }
  if (verb == "report" && args.size() >= 2) return Report(*stub, args);
  return JobUsage();
}

}  // namespace visforce::clients
