#include "libs/service_kit/service_main.h"

#include <pthread.h>
#include <signal.h>

#include <cstdio>
#include <iostream>
#include <optional>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/flags/reflection.h"
#include "absl/flags/usage.h"
#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_replace.h"
#include "absl/strings/strip.h"
#include "absl/time/time.h"
#include "grpc/support/log.h"
#include "libs/service_kit/config.h"
#include "libs/service_kit/grpc_client_env.h"
#include "libs/service_kit/request_limits.h"
#include "libs/service_kit/transport_security.h"
#include "spdlog/sinks/stdout_color_sinks.h"
#include "spdlog/spdlog.h"

ABSL_FLAG(std::string, config, "",
          "Options file: text proto, or JSON if the name ends in .json.");
ABSL_FLAG(std::string, listen, "",
          "gRPC listen address HOST:PORT (overrides server.listen).");
ABSL_FLAG(std::string, metrics_listen, "",
          "Prometheus /metrics address HOST:PORT (overrides "
          "server.metrics_listen).");
ABSL_FLAG(std::string, log_level, "",
          "trace|debug|info|warn|error|critical|off (overrides "
          "server.log_level).");

namespace visforce::service_kit {
namespace {

int Fail(const std::string& binary, int code, const absl::Status& status) {
  // One line a person can act on; nothing else on stderr.
  std::string message(status.message());
  absl::StrReplaceAll({{"\r", " "}, {"\n", " "}}, &message);
  std::cerr << binary << ": " << absl::StripTrailingAsciiWhitespace(message)
            << std::endl;
  return code;
}

// gRPC core logs through spdlog, so its lines look like ours and follow the
// log level.
void LogGrpcThroughSpdlog(gpr_log_func_args* args) {
  const spdlog::level::level_enum level =
      args->severity == GPR_LOG_SEVERITY_ERROR  ? spdlog::level::err
      : args->severity == GPR_LOG_SEVERITY_INFO ? spdlog::level::info
                                                : spdlog::level::debug;
  spdlog::log(level, "grpc {}:{}: {}", args->file, args->line, args->message);
}

constexpr const char* kFlags[] = {"config", "listen", "metrics_listen",
                                  "log_level"};

// The flags absl would print on --help, with their help text.
std::string FlagsHelp(const std::string& usage) {
  std::string out = absl::StrCat(usage, "\n\nFlags:\n");
  for (const char* name : kFlags) {
    const absl::CommandLineFlag* flag = absl::FindCommandLineFlag(name);
    if (flag == nullptr) continue;
    absl::StrAppend(&out, "  --", name, "=...  ", flag->Help(), "\n");
  }
  return out;
}

// Before absl parses them (it exits 1 on --help or an unknown flag, with
// several lines): --help prints the flags (exit 0); an unknown flag or one
// without its value is a configuration error. 0 = go on.
std::optional<int> CheckFlags(int argc, char** argv, const std::string& binary,
                              const std::string& usage) {
  for (int i = 1; i < argc; ++i) {
    const absl::string_view arg = argv[i];
    if (arg == "--") break;
    if (!absl::StartsWith(arg, "-") || arg == "-") continue;
    absl::string_view name =
        absl::StripPrefix(absl::StripPrefix(arg, "-"), "-");
    const size_t eq = name.find('=');
    const bool has_value = eq != absl::string_view::npos;
    name = name.substr(0, eq);
    if (name == "help" || name == "h" || name == "helpfull") {
      std::fputs(FlagsHelp(usage).c_str(), stdout);
      return 0;
    }
    bool known = false;
    for (const char* f : kFlags) known = known || name == f;
    if (!known) {
      return Fail(binary, 2,
                  absl::InvalidArgumentError(absl::StrCat(
                      "unknown flag \"", Echo(arg),
                      "\"; the flags are --config, --listen, "
                      "--metrics_listen and --log_level (--help)")));
    }
    if (!has_value) {
      if (i + 1 >= argc) {
        return Fail(binary, 2,
                    absl::InvalidArgumentError(absl::StrCat(
                        "--", name, " needs a value: --", name, "=...")));
      }
      ++i;  // "--flag value"
    }
  }
  return std::nullopt;
}

// A refusal the operator fixes in the config or in the files it names (a
// value only checked when building, a damaged or foreign store) is a
// configuration error, exit 2; a busy or absent resource (a port) exits 1.
int StartFailureCode(const absl::Status& status) {
  switch (status.code()) {
    case absl::StatusCode::kInvalidArgument:
    case absl::StatusCode::kFailedPrecondition:
    case absl::StatusCode::kDataLoss:
      return 2;
    default:
      return 1;
  }
}

}  // namespace

absl::Status ValidateServerOptions(const ServerOptions& server) {
  if (auto hp = ParseHostPort(server.listen(), "server.listen"); !hp.ok()) {
    return hp.status();
  }
  if (auto hp = ParseHostPort(server.metrics_listen(), "server.metrics_listen");
      !hp.ok()) {
    return hp.status();
  }
  if (!server.log_level().empty() &&
      spdlog::level::from_str(server.log_level()) == spdlog::level::off &&
      server.log_level() != "off") {
    return absl::InvalidArgumentError(absl::StrCat(
        "server.log_level: \"", server.log_level(),
        "\" is not one of trace, debug, info, warn, error, critical, off"));
  }
  if (const uint32_t bytes = server.max_receive_message_bytes();
      bytes != 0 && (bytes < (64u << 10) || bytes > (64u << 20))) {
    return absl::InvalidArgumentError(
        absl::StrCat("server.max_receive_message_bytes: ", bytes,
                     " is outside [65536, 67108864] (0 = 4 MiB)"));
  }
  if (server.shutdown_grace_s() < 0 || server.shutdown_grace_s() > 600) {
    return absl::InvalidArgumentError(absl::StrCat(
        "server.shutdown_grace_s: ", server.shutdown_grace_s(),
        " is outside [0, 600] seconds"));
  }
  return absl::OkStatus();
}

int RunServiceMain(int argc, char** argv, const ServiceMainSpec& spec) {
  UsePromptClientPolling();  // this service may be another's client
  const std::string binary = absl::StrCat("visforce-", spec.name);

  // Block the shutdown signals before any thread exists, so every thread
  // inherits the mask and only sigwait() below sees them.
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGTERM);
  sigaddset(&signals, SIGINT);
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);

  const std::string usage = absl::StrCat(
      binary, ": the visforce ", spec.name, " service.\nUsage: ", binary,
      " [--config=FILE] [--listen=HOST:PORT] [--metrics_listen=HOST:PORT] "
      "[--log_level=LEVEL]");
  absl::SetProgramUsageMessage(usage);
  if (std::optional<int> code = CheckFlags(argc, argv, binary, usage)) {
    return *code;
  }
  const std::vector<char*> rest = absl::ParseCommandLine(argc, argv);
  if (rest.size() > 1) {
    return Fail(binary, 2,
                absl::InvalidArgumentError(absl::StrCat(
                    "unexpected argument \"", rest[1],
                    "\"; options go in --config=FILE or --flag=value")));
  }

  if (const std::string path = absl::GetFlag(FLAGS_config); !path.empty()) {
    if (auto status = LoadOptionsFile(path, spec.options); !status.ok()) {
      return Fail(binary, 2, status);
    }
  }
  ServerOptions& server = *spec.server;
  if (auto v = absl::GetFlag(FLAGS_listen); !v.empty()) server.set_listen(v);
  if (auto v = absl::GetFlag(FLAGS_metrics_listen); !v.empty()) {
    server.set_metrics_listen(v);
  }
  if (auto v = absl::GetFlag(FLAGS_log_level); !v.empty()) {
    server.set_log_level(v);
  }
  if (server.log_level().empty()) server.set_log_level("info");
  if (server.shutdown_grace_s() == 0) server.set_shutdown_grace_s(5);
  if (auto status = ValidateServerOptions(server); !status.ok()) {
    return Fail(binary, 2, status);
  }
  if (spec.validate) {
    if (auto status = spec.validate(); !status.ok()) {
      return Fail(binary, 2, status);
    }
  }

  // Reads the certificate files: a missing or wrong one is a config error.
  auto server_tls = LoadServerTls(server.tls());
  if (!server_tls.ok()) return Fail(binary, 2, server_tls.status());
  auto client_tls = LoadClientTls(server.client_tls(), "server.client_tls");
  if (!client_tls.ok()) return Fail(binary, 2, client_tls.status());
  std::optional<AuthorizationPolicy> authorization;
  if (server.authorization().enabled()) {
    if (!server_tls->has_value() || (*server_tls)->client_ca_pem.empty()) {
      return Fail(binary, 2,
                  absl::InvalidArgumentError(
                      "server.authorization: needs server.tls with "
                      "client_ca_file (identities come from client "
                      "certificates)"));
    }
    auto policy = AuthorizationPolicy::Create(server.authorization());
    if (!policy.ok()) return Fail(binary, 2, policy.status());
    authorization = *std::move(policy);
  }
  SetDefaultClientTls(*client_tls);

  auto logger = spdlog::stderr_color_mt(binary);
  logger->set_pattern("%Y-%m-%dT%H:%M:%S.%e %^%l%$ [%n] %v");
  logger->set_level(spdlog::level::from_str(server.log_level()));
  spdlog::set_default_logger(logger);
  gpr_set_log_function(LogGrpcThroughSpdlog);

  auto host = std::make_unique<ServiceHost>(spec.name);
  if (server_tls->has_value()) {
    spdlog::info("gRPC over TLS; client certificates {}; authorization {}",
                 (*server_tls)->client_ca_pem.empty() ? "not asked for"
                 : (*server_tls)->require_client_cert || authorization
                     ? "required"
                     : "checked when presented",
                 authorization ? absl::StrCat(authorization->rules().size(),
                                              " rules")
                               : std::string("off"));
  }
  if (client_tls->has_value()) {
    spdlog::info("channels to other services over TLS");
  }
  host->SetSecurity(*std::move(server_tls), std::move(authorization));
  if (server.max_receive_message_bytes() != 0) {
    host->SetMaxReceiveMessageBytes(
        static_cast<int>(server.max_receive_message_bytes()));
  }
  absl::StatusOr<std::unique_ptr<ServiceInstance>> instance =
      spec.create(*host);
  if (!instance.ok()) {
    return Fail(binary, StartFailureCode(instance.status()), instance.status());
  }
  if (auto status = host->Start(server.listen(), server.metrics_listen());
      !status.ok()) {
    return Fail(binary, StartFailureCode(status), status);
  }
  const auto grpc_hp = *ParseHostPort(server.listen(), "server.listen");
  const auto metrics_hp =
      *ParseHostPort(server.metrics_listen(), "server.metrics_listen");
  const std::string grpc_address = absl::StrCat(grpc_hp.host, ":", host->port());
  const std::string metrics_address =
      absl::StrCat(metrics_hp.host, ":", host->metrics_port());
  spdlog::info("serving gRPC on {}, metrics on http://{}/metrics", grpc_address,
               metrics_address);
  // The machine-readable line scripts and tests wait for.
  std::printf("%s serving grpc=%s metrics=%s\n", binary.c_str(),
              grpc_address.c_str(), metrics_address.c_str());
  std::fflush(stdout);

  int signal_number = 0;
  sigwait(&signals, &signal_number);
  spdlog::info("received {}, shutting down (grace {} s)",
               signal_number == SIGTERM ? "SIGTERM" : "SIGINT",
               server.shutdown_grace_s());
  host->Shutdown(absl::Seconds(server.shutdown_grace_s()));
  instance->reset();
  host.reset();
  spdlog::info("stopped");
  return 0;
}

}  // namespace visforce::service_kit
