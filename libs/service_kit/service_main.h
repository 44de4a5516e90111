// main() for every service binary: flags, options file, logging, signals.
//
//   visforce-<name> [--config=FILE] [--listen=HOST:PORT]
//                   [--metrics_listen=HOST:PORT] [--log_level=LEVEL]
//
// Options are the service's typed options message (field 1 "server" is a
// ServerOptions) loaded from FILE (text proto, or JSON if it ends in .json)
// over the built-in defaults, then the flags override the server fields,
// then everything is checked once. Any problem ends the process before it
// serves, exit code 2, with one line on stderr saying why. A bind failure
// exits 1. Once serving, it prints one line to stdout:
//   visforce-<name> serving grpc=HOST:PORT metrics=HOST:PORT
// and runs until SIGTERM or SIGINT, then shuts down gracefully, exit 0.
#ifndef VISFORCE_LIBS_SERVICE_KIT_SERVICE_MAIN_H_
#define VISFORCE_LIBS_SERVICE_KIT_SERVICE_MAIN_H_

#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <utility>

#include <google/protobuf/message.h>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "libs/service_kit/server_options.pb.h"
#include "libs/service_kit/service_host.h"

namespace visforce::service_kit {

// Whatever a service builds at start-up (its handlers, driver threads,
// clients); destroyed after the server has stopped.
class ServiceInstance {
 public:
  virtual ~ServiceInstance() = default;
};

// The ServiceInstance of a service that is one object (or one owning
// pointer): `service`, built from the constructor's arguments, lives until
// the server has stopped. What every service's `create` returns:
//   auto instance =
//       std::make_unique<OwningInstance<FooServiceImpl>>(options, metrics);
//   host.AddService(&instance->service, ...);
template <typename Service>
class OwningInstance : public ServiceInstance {
 public:
  template <typename... Args>
  explicit OwningInstance(Args&&... args)
      : service(std::forward<Args>(args)...) {}
  Service service;
};

struct ServiceMainSpec {
  // Short name: "tracking" -> binary visforce-tracking, metrics prefix
  // visforce_tracking_.
  std::string name;
  // The options message, holding the service's defaults.
  google::protobuf::Message* options = nullptr;
  // Its "server" field.
  ServerOptions* server = nullptr;
  // Service-specific checks of the loaded options; the message names the
  // field ("natnet.server_address: ...").
  std::function<absl::Status()> validate;
  // Builds the service and registers it with the host (not started yet).
  std::function<absl::StatusOr<std::unique_ptr<ServiceInstance>>(
      ServiceHost& host)>
      create;
};

int RunServiceMain(int argc, char** argv, const ServiceMainSpec& spec);

// Checks of the shared server options (addresses, log level).
absl::Status ValidateServerOptions(const ServerOptions& server);

// Typed convenience: `Options` must have a `server` field.
template <typename Options>
int RunServiceMain(
    int argc, char** argv, const std::string& name, Options defaults,
    std::function<absl::Status(const Options&)> validate,
    std::function<absl::StatusOr<std::unique_ptr<ServiceInstance>>(
        const Options&, ServiceHost&)>
        create) {
  Options options = std::move(defaults);
  ServiceMainSpec spec;
  spec.name = name;
  spec.options = &options;
  spec.server = options.mutable_server();
  spec.validate = [&]() { return validate(options); };
  spec.create = [&](ServiceHost& host) { return create(options, host); };
  return RunServiceMain(argc, argv, spec);
}

// Typed convenience for a service whose check parses options it keeps (an
// address, a transform): `validate` returns what it parsed and `create` gets
// it, so each such option is parsed once, at start-up.
template <typename Options, typename Parsed>
int RunServiceMain(
    int argc, char** argv, const std::string& name, Options defaults,
    std::function<absl::StatusOr<Parsed>(const Options&)> validate,
    std::function<absl::StatusOr<std::unique_ptr<ServiceInstance>>(
        const Options&, const Parsed&, ServiceHost&)>
        create) {
  std::optional<Parsed> parsed;
  return RunServiceMain<Options>(
      argc, argv, name, std::move(defaults),
      [&](const Options& options) -> absl::Status {
        absl::StatusOr<Parsed> p = validate(options);
        if (!p.ok()) return p.status();
        parsed = *std::move(p);
        return absl::OkStatus();
      },
      [&](const Options& options, ServiceHost& host) {
        return create(options, *parsed, host);
      });
}

}  // namespace visforce::service_kit

#endif  // VISFORCE_LIBS_SERVICE_KIT_SERVICE_MAIN_H_
