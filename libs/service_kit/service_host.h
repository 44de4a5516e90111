// A gRPC server with what every visforce service shares: health, reflection,
// per-RPC metrics and their /metrics endpoint, and graceful shutdown.
#ifndef VISFORCE_LIBS_SERVICE_KIT_SERVICE_HOST_H_
#define VISFORCE_LIBS_SERVICE_KIT_SERVICE_HOST_H_

#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include <grpcpp/server.h>

#include "absl/status/status.h"
#include "absl/time/time.h"
#include "libs/service_kit/authorization.h"
#include "libs/service_kit/health_service.h"
#include "libs/service_kit/metrics.h"
#include "libs/service_kit/transport_security.h"

namespace visforce::service_kit {

// For an RPC not built yet: maps every method of `service_full_name`
// ("visforce.v1.TrackingService") to "<Service>/<Method> is not built yet:
// <missing>", for ServiceHost::AddService.
std::map<std::string, std::string> NotBuiltYet(
    const std::string& service_full_name, const std::string& missing);

class ServiceHost {
 public:
  // `service_name` is the short name ("tracking"): the metric prefix
  // visforce_<service_name>_ and the log tag.
  explicit ServiceHost(std::string service_name);
  ~ServiceHost();

  ServiceHost(const ServiceHost&) = delete;
  ServiceHost& operator=(const ServiceHost&) = delete;

  const std::string& service_name() const { return service_name_; }
  Metrics& metrics() { return metrics_; }

  // Registers a service (not owned; must outlive the host) under its full
  // proto name (e.g. TrackingService::service_full_name()), which health
  // reports. Call before Start(). `unimplemented` maps "/pkg.Service/Method"
  // to what is missing, for RPCs the service does not implement yet.
  void AddService(grpc::Service* service, std::string full_name,
                  std::map<std::string, std::string> unimplemented = {});

  // A request larger than this is refused (RESOURCE_EXHAUSTED) before any
  // handler sees it; call before Start(). Default 4 MiB.
  static constexpr int kDefaultMaxReceiveMessageBytes = 4 << 20;
  void SetMaxReceiveMessageBytes(int bytes) { max_receive_bytes_ = bytes; }

  // TLS for the listener (nullopt = plain text, the default), and who may
  // call what (needs tls->client_ca_pem); transport_security.h. Call
  // before Start(). Plain text on an address other than loopback logs a
  // warning at Start().
  void SetSecurity(std::optional<ServerTls> tls,
                   std::optional<AuthorizationPolicy> authorization) {
    tls_ = std::move(tls);
    authorization_ = std::move(authorization);
  }

  // Binds both listeners and starts serving; health turns SERVING for ""
  // and every registered service. UNAVAILABLE with the address if a port
  // cannot be bound.
  absl::Status Start(const std::string& listen,
                     const std::string& metrics_listen);

  // Ports actually bound (useful with port 0).
  int port() const { return port_; }
  uint16_t metrics_port() const;

  // Runs at the end of a successful Start(), once both ports are bound and
  // the server serves: the place for a service to start what connects out
  // (streams from other services), so that a service which cannot bind
  // says only that.
  void OnStarted(std::function<void()> callback);

  // Runs at Shutdown(), after health turns NOT_SERVING and before the
  // server waits for in-flight RPCs: the place for a service to end its
  // streams and device threads.
  void OnShutdown(std::function<void()> callback);

  // Health NOT_SERVING, then stops accepting RPCs and waits up to `grace`
  // for in-flight ones before cancelling them. Idempotent.
  void Shutdown(absl::Duration grace);

  // Blocks until Shutdown() has completed.
  void Wait();

 private:
  std::string service_name_;
  Metrics metrics_;
  HealthService health_;
  std::vector<grpc::Service*> services_;
  std::vector<std::string> service_full_names_;
  std::map<std::string, std::string> unimplemented_;
  std::vector<std::function<void()>> on_started_;
  std::vector<std::function<void()>> on_shutdown_;
  std::unique_ptr<grpc::Server> server_;
  std::unique_ptr<MetricsExporter> exporter_;
  int port_ = 0;
  int max_receive_bytes_ = kDefaultMaxReceiveMessageBytes;
  std::optional<ServerTls> tls_;
  std::optional<AuthorizationPolicy> authorization_;
  bool shut_down_ = false;
};

}  // namespace visforce::service_kit

#endif  // VISFORCE_LIBS_SERVICE_KIT_SERVICE_HOST_H_
