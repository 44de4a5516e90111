#include "libs/service_kit/rpc_interceptor.h"

#include <chrono>
#include "absl/strings/string_view.h"
#include <utility>

#include "absl/strings/str_cat.h"
#include "libs/service_kit/status.h"

namespace visforce::service_kit {
namespace {

using grpc::experimental::InterceptionHookPoints;

class RpcInterceptor : public grpc::experimental::Interceptor {
 public:
  RpcInterceptor(std::string method_path, CounterFamily requests,
                 HistogramFamily latency,
                 const std::string* unimplemented_message)
      : method_path_(std::move(method_path)),
        requests_(requests),
        latency_(latency),
        unimplemented_message_(unimplemented_message),
        start_(std::chrono::steady_clock::now()) {}

  void Intercept(grpc::experimental::InterceptorBatchMethods* methods) override {
    if (methods->QueryInterceptionHookPoint(
            InterceptionHookPoints::PRE_SEND_STATUS)) {
      grpc::Status status = methods->GetSendStatus();
      if (status.error_code() == grpc::StatusCode::UNIMPLEMENTED &&
          status.error_message().empty()) {
        status = grpc::Status(
            grpc::StatusCode::UNIMPLEMENTED,
            unimplemented_message_ != nullptr
                ? *unimplemented_message_
                : absl::StrCat(method_path_.substr(1),
                               " is not implemented in this build"));
        methods->ModifySendStatus(status);
      }
      const auto [service, method] = SplitPath();
      requests_
          .With({{"service", service},
                 {"method", method},
                 {"code", StatusCodeName(status.error_code())}})
          .Increment();
      latency_.With({{"service", service}, {"method", method}})
          .Observe(std::chrono::duration<double>(
                       std::chrono::steady_clock::now() - start_)
                       .count());
    }
    methods->Proceed();
  }

 private:
  std::pair<std::string, std::string> SplitPath() const {
    // "/visforce.v1.TrackingService/GetPose"
    const absl::string_view path(method_path_);
    const size_t slash = path.rfind('/');
    if (slash == absl::string_view::npos || slash == 0) {
      return {"", std::string(path)};
    }
    return {std::string(path.substr(1, slash - 1)),
            std::string(path.substr(slash + 1))};
  }

  std::string method_path_;
  CounterFamily requests_;
  HistogramFamily latency_;
  const std::string* unimplemented_message_;
  std::chrono::steady_clock::time_point start_;
};

}  // namespace

RpcInterceptorFactory::RpcInterceptorFactory(
    Metrics& metrics,
    std::shared_ptr<const std::map<std::string, std::string>> unimplemented)
    : requests_(metrics.AddCounter(
          "grpc_requests_total",
          "RPCs handled, by service, method and gRPC status code.")),
      latency_(metrics.AddHistogram(
          "grpc_request_duration_seconds",
          "Time from the start of an RPC to its status, by service and method.",
          Metrics::LatencyBuckets())),
      unimplemented_(std::move(unimplemented)) {}

grpc::experimental::Interceptor* RpcInterceptorFactory::CreateServerInterceptor(
    grpc::experimental::ServerRpcInfo* info) {
  std::string path = info->method() != nullptr ? info->method() : "";
  const std::string* message = nullptr;
  if (unimplemented_ != nullptr) {
    const auto it = unimplemented_->find(path);
    if (it != unimplemented_->end()) message = &it->second;
  }
  return new RpcInterceptor(std::move(path), requests_, latency_, message);
}

}  // namespace visforce::service_kit
