// gRPC client settings for processes that keep channels open to our
// servers (services calling each other, the CLI, tests driving the
// binaries), and the one function that opens those channels.
#ifndef VISFORCE_LIBS_SERVICE_KIT_GRPC_CLIENT_ENV_H_
#define VISFORCE_LIBS_SERVICE_KIT_GRPC_CLIENT_ENV_H_

#include <grpcpp/channel.h>
#include <grpcpp/create_channel.h>
#include <grpcpp/security/credentials.h>

#include <cstdlib>
#include <memory>
#include <string>

namespace visforce::service_kit {

// A gRPC server's graceful shutdown waits until each connected client has
// answered its GOAWAY. A C++ client with an idle channel (no call in
// flight) only reads its sockets on gRPC's backup poller, every 5 s by
// default, so stopping a server that such a client talks to took 3-5 s.
// Polling every 100 ms makes it prompt. Must run before gRPC initialises
// (first thing in main, or a static initialiser); an explicit setting in
// the environment wins.
inline void UsePromptClientPolling() {
  setenv("GRPC_CLIENT_CHANNEL_BACKUP_POLL_INTERVAL_MS", "100",
         /*overwrite=*/0);
}

struct ClientTls;  // transport_security.h

// A channel to the gRPC server at `address` (HOST:PORT, as in the options).
// Every client channel of the product is made here, so transport settings
// apply to all of them: TLS as set by SetDefaultClientTls
// (transport_security.h; from ServerOptions.client_tls in a service, from
// --cacert/--cert/--key in the CLI), else plain text.
std::shared_ptr<grpc::Channel> CreateClientChannel(const std::string& address);

// Same with explicit credentials: `tls` null = plain text.
std::shared_ptr<grpc::Channel> CreateClientChannel(const std::string& address,
                                                   const ClientTls* tls);

}  // namespace visforce::service_kit

#endif  // VISFORCE_LIBS_SERVICE_KIT_GRPC_CLIENT_ENV_H_
