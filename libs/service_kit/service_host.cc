#include "libs/service_kit/service_host.h"

#include <netdb.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstring>
#include <utility>

#include <google/protobuf/descriptor.h>
#include <grpcpp/ext/proto_server_reflection_plugin.h>
#include <grpcpp/grpcpp.h>
#include <grpcpp/support/server_interceptor.h>

#include "absl/strings/str_cat.h"
#include "libs/service_kit/config.h"
#include "libs/service_kit/rpc_interceptor.h"
#include "spdlog/spdlog.h"

namespace visforce::service_kit {
std::map<std::string, std::string> NotBuiltYet(
    const std::string& service_full_name, const std::string& missing) {
  std::map<std::string, std::string> out;
  const google::protobuf::ServiceDescriptor* service =
      google::protobuf::DescriptorPool::generated_pool()->FindServiceByName(
          service_full_name);
  if (service == nullptr) return out;
  for (int i = 0; i < service->method_count(); ++i) {
    const std::string path =
        absl::StrCat(service_full_name, "/", service->method(i)->name());
    out["/" + path] = absl::StrCat(path, " is not built yet: ", missing);
  }
  return out;
}

ServiceHost::ServiceHost(std::string service_name)
    : service_name_(std::move(service_name)), metrics_(service_name_) {}

ServiceHost::~ServiceHost() { Shutdown(absl::ZeroDuration()); }

void ServiceHost::AddService(grpc::Service* service, std::string full_name,
                             std::map<std::string, std::string> unimplemented) {
  services_.push_back(service);
  service_full_names_.push_back(std::move(full_name));
  for (auto& [path, why] : unimplemented) unimplemented_[path] = std::move(why);
}

namespace {

// Binds (and releases) a TCP socket on the address, so a busy port or a
// host that is not this machine's is reported in our words before gRPC or
// civetweb try it ("null context when constructing CivetServer").
// `what`: "gRPC" or "metrics"; `field`: the option that holds the address.
absl::Status CheckCanListen(const HostPort& address, const std::string& text,
                            absl::string_view what, absl::string_view field) {
  addrinfo hints{};
  hints.ai_socktype = SOCK_STREAM;
  hints.ai_flags = AI_NUMERICSERV;
  addrinfo* found = nullptr;
  const std::string port = std::to_string(address.port);
  if (getaddrinfo(address.host.c_str(), port.c_str(), &hints, &found) != 0 ||
      found == nullptr) {
    return absl::InvalidArgumentError(
        absl::StrCat(field, ": cannot resolve host \"", address.host, "\""));
  }
  absl::Status status = absl::OkStatus();
  const int fd = socket(found->ai_family, SOCK_STREAM, 0);
  if (fd >= 0) {
    const int one = 1;
    setsockopt(fd, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one);
    if (bind(fd, found->ai_addr, found->ai_addrlen) != 0) {
      const int error = errno;
      status = error == EADDRNOTAVAIL
                   ? absl::InvalidArgumentError(absl::StrCat(
                         field, ": ", text, ": host \"", address.host,
                         "\" is not a local address of this machine; listen on "
                         "127.0.0.1, 0.0.0.0 or one of its own addresses"))
                   : absl::UnavailableError(absl::StrCat(
                         what, ": cannot listen on ", text, " (",
                         std::strerror(error), "); is the port in use?"));
    }
    close(fd);
  }
  freeaddrinfo(found);
  return status;
}

}  // namespace

absl::Status ServiceHost::Start(const std::string& listen,
                                const std::string& metrics_listen) {
  auto hp = ParseHostPort(listen, "server.listen");
  if (!hp.ok()) return hp.status();
  if (auto s = CheckCanListen(*hp, listen, "gRPC", "server.listen"); !s.ok()) {
    return s;
  }
  auto metrics_hp = ParseHostPort(metrics_listen, "server.metrics_listen");
  if (!metrics_hp.ok()) return metrics_hp.status();
  if (auto s = CheckCanListen(*metrics_hp, metrics_listen, "metrics",
                              "server.metrics_listen");
      !s.ok()) {
    return s;
  }
  std::shared_ptr<grpc::ServerCredentials> credentials =
      grpc::InsecureServerCredentials();
  if (tls_.has_value()) {
    auto secure = MakeServerCredentials(*tls_, authorization_, metrics_);
    if (!secure.ok()) return secure.status();
    credentials = *std::move(secure);
  } else if (authorization_.has_value()) {
    return absl::InvalidArgumentError(
        "server.authorization: needs server.tls (identities come from client "
        "certificates)");
  } else if (!IsLoopbackHost(hp->host)) {
    spdlog::warn(
        "!!! server.listen {} is reachable from other machines and serves "
        "PLAIN TEXT: anyone on that network can call every RPC (move the "
        "robot, write calibrations). Set server.tls (and "
        "server.authorization) or listen on 127.0.0.1 !!!",
        listen);
  }
  auto exporter = MetricsExporter::Start(metrics_listen, metrics_);
  if (!exporter.ok()) return exporter.status();
  exporter_ = std::move(*exporter);

  grpc::EnableDefaultHealthCheckService(false);
  grpc::reflection::InitProtoReflectionServerBuilderPlugin();
  grpc::ServerBuilder builder;
  // Without this Linux lets a second server bind the same port silently.
  builder.AddChannelArgument(GRPC_ARG_ALLOW_REUSEPORT, 0);
  builder.SetMaxReceiveMessageSize(max_receive_bytes_);
  builder.AddListeningPort(listen, credentials, &port_);
  builder.RegisterService(&health_);
  for (grpc::Service* service : services_) builder.RegisterService(service);
  std::vector<std::unique_ptr<
      grpc::experimental::ServerInterceptorFactoryInterface>>
      interceptors;
  interceptors.push_back(std::make_unique<RpcInterceptorFactory>(
      metrics_, std::make_shared<const std::map<std::string, std::string>>(
                    unimplemented_)));
  builder.experimental().SetInterceptorCreators(std::move(interceptors));
  server_ = builder.BuildAndStart();
  if (server_ == nullptr || port_ == 0) {
    server_.reset();
    exporter_.reset();
    return absl::UnavailableError(absl::StrCat(
        "gRPC: cannot listen on ", listen, "; is the port in use?"));
  }
  health_.SetStatus("", grpc::health::v1::HealthCheckResponse::SERVING);
  health_.SetStatus("grpc.health.v1.Health",
                    grpc::health::v1::HealthCheckResponse::SERVING);
  for (const auto& name : service_full_names_) {
    health_.SetStatus(name, grpc::health::v1::HealthCheckResponse::SERVING);
  }
  for (auto& callback : on_started_) callback();
  return absl::OkStatus();
}

void ServiceHost::OnStarted(std::function<void()> callback) {
  on_started_.push_back(std::move(callback));
}

void ServiceHost::OnShutdown(std::function<void()> callback) {
  on_shutdown_.push_back(std::move(callback));
}

uint16_t ServiceHost::metrics_port() const {
  return exporter_ != nullptr ? exporter_->port() : 0;
}

void ServiceHost::Shutdown(absl::Duration grace) {
  if (shut_down_ || server_ == nullptr) return;
  shut_down_ = true;
  health_.Shutdown();
  for (auto& callback : on_shutdown_) callback();
  spdlog::debug("service stopped; stopping the gRPC server");
  server_->Shutdown(std::chrono::system_clock::now() +
                    absl::ToChronoMilliseconds(grace));
  server_->Wait();
  spdlog::debug("gRPC server stopped");
  exporter_.reset();
  spdlog::debug("metrics exporter stopped");
}

void ServiceHost::Wait() {
  if (server_ != nullptr) server_->Wait();
}

}  // namespace visforce::service_kit
