// The TLS options of the cell's command-line clients (visforce,
// visforce-twin-operator):
//   --cacert=FILE [--cert=FILE --key=FILE] [--servername=NAME]
// TLS (mutual with --cert/--key) for every channel the process opens with
// service_kit::CreateClientChannel; plain text without them.
#ifndef VISFORCE_CLIENTS_TLS_FLAGS_H_
#define VISFORCE_CLIENTS_TLS_FLAGS_H_

#include "absl/strings/string_view.h"
#include "libs/service_kit/server_options.pb.h"
#include "libs/service_kit/transport_security.h"

namespace visforce::clients {

// If `arg` is one of the options above, its value goes into `files` and
// the answer is true.
bool ConsumeTlsFlag(absl::string_view arg,
                    service_kit::TlsClientOptions& files);

// From now on every channel speaks TLS with `files` (an empty CA file: the
// system's CAs); `insecure`: the server's certificate is not checked
// (grpcurl's -insecure). `names`: how a load error names the options.
// 0, or the exit code 2 after a line on stderr.
int UseClientTls(service_kit::TlsClientOptions files, bool insecure,
                 const service_kit::ClientTlsFieldNames& names);

// The options above as given: nothing (0, plain text) if none was; TLS if
// --cacert was; refused (2, with a line on stderr) for --cert, --key or
// --servername without --cacert.
int UseTlsFlags(const service_kit::TlsClientOptions& files);

}  // namespace visforce::clients

#endif  // VISFORCE_CLIENTS_TLS_FLAGS_H_
