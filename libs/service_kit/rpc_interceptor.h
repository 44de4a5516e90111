// Server interceptor: per-RPC metrics, and a message for UNIMPLEMENTED.
#ifndef VISFORCE_LIBS_SERVICE_KIT_RPC_INTERCEPTOR_H_
#define VISFORCE_LIBS_SERVICE_KIT_RPC_INTERCEPTOR_H_

#include <map>
#include <memory>
#include <string>

#include <grpcpp/support/server_interceptor.h>

#include "libs/service_kit/metrics.h"

namespace visforce::service_kit {

// Counts every RPC by service, method and status code
// (visforce_<svc>_grpc_requests_total) and times it
// (visforce_<svc>_grpc_request_duration_seconds, from the call's start to
// its status). A handler that answers UNIMPLEMENTED with no message (the
// generated default for an RPC not built yet) gets the message registered
// for its method in `unimplemented`, keyed "/pkg.Service/Method", or a
// generic one naming the method.
class RpcInterceptorFactory
    : public grpc::experimental::ServerInterceptorFactoryInterface {
 public:
  RpcInterceptorFactory(Metrics& metrics,
                        std::shared_ptr<const std::map<std::string, std::string>>
                            unimplemented);

  grpc::experimental::Interceptor* CreateServerInterceptor(
      grpc::experimental::ServerRpcInfo* info) override;

 private:
  CounterFamily requests_;
  HistogramFamily latency_;
  std::shared_ptr<const std::map<std::string, std::string>> unimplemented_;
};

}  // namespace visforce::service_kit

#endif  // VISFORCE_LIBS_SERVICE_KIT_RPC_INTERCEPTOR_H_
