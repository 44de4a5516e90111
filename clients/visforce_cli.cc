// visforce: a small command-line client for the cell's services.
//
//   visforce [--cacert=FILE [--cert=FILE --key=FILE] [--servername=NAME]]
//            COMMAND ...                TLS (mutual with --cert/--key) for
//                                       every channel the command opens;
//                                       plain text without --cacert
//   visforce health HOST:PORT [SERVICE]     health check; exit 0 if SERVING
//   visforce wait HOST:PORT [SECONDS]       wait until the server is SERVING
//   visforce services HOST:PORT             services and methods, by reflection
//   visforce call HOST:PORT pkg.Service/Method ['{json}' | @FILE]
//                                           a unary RPC, request and reply as
//                                           proto JSON (grpcurl -d style);
//                                           @FILE reads the request from FILE
//   visforce store backup DB_FILE DEST_FILE a consistent copy of a service's
//                                           SQLite store, safe while the
//                                           service runs
//   visforce store check DB_FILE            integrity check; exit 0 if ok
//   visforce job run|watch|get|list|abort   an assembly job on the
//                                           coordinator (clients/job_commands.h)
//   visforce grpcurl [-plaintext | -cacert F [-cert F -key F] | -insecure]
//                    [-servername N] [-d '{json}' | -d @] [-max-time S]
//                    ADDRESS (list [SERVICE] | describe SYMBOL | METHOD)
//                                           the subset of grpcurl's command
//                                           line the procedures use (server
//                                           streaming included, one JSON
//                                           object per message, fields by
//                                           their JSON names: lowerCamelCase
//                                           as grpcurl prints), so scripts
//                                           written for grpcurl run with
//                                           GRPCURL="visforce grpcurl"
//
// Talks gRPC health and server reflection only, so it works with any
// visforce service (and with any gRPC server that serves reflection).
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <thread>

#include <cctype>
#include <fstream>
#include <iostream>
#include <future>
#include <sstream>

#include <google/protobuf/dynamic_message.h>
#include <google/protobuf/util/json_util.h>
#include <grpcpp/generic/generic_stub.h>
#include <grpcpp/grpcpp.h>
#include <grpcpp/support/byte_buffer.h>

#include "clients/job_commands.h"
#include "clients/tls_flags.h"
#include "grpc/health/v1/health.grpc.pb.h"
#include "libs/service_kit/client/reflection_client.h"
#include "libs/service_kit/grpc_client_env.h"
#include "libs/service_kit/status.h"
#include "libs/store/sqlite_db.h"

namespace {

using grpc::health::v1::HealthCheckResponse;

int Usage() {
  std::fprintf(stderr,
               "usage: visforce [TLS] health HOST:PORT [SERVICE]\n"
               "       visforce wait HOST:PORT [SECONDS]\n"
               "       visforce services HOST:PORT\n"
               "       visforce call HOST:PORT pkg.Service/Method ['{json}' | @FILE]\n"
               "       visforce store backup DB_FILE DEST_FILE\n"
               "       visforce store check DB_FILE\n"
               "       visforce job [--coordinator=HOST:PORT] "
               "run|watch|get|list|abort ...\n"
               "       visforce grpcurl [-plaintext | -cacert F [-cert F -key F] "
               "| -insecure] [-servername N] [-d DATA|@] [-max-time S] "
               "ADDRESS (list [SERVICE] | describe SYMBOL | METHOD)\n"
               "TLS: --cacert=FILE [--cert=FILE --key=FILE] "
               "[--servername=NAME] (plain text without --cacert)\n");
  return 2;
}

grpc::Status Check(const std::shared_ptr<grpc::Channel>& channel,
                   const std::string& service, HealthCheckResponse* response,
                   bool wait_for_ready = false) {
  auto stub = grpc::health::v1::Health::NewStub(channel);
  grpc::ClientContext context;
  context.set_wait_for_ready(wait_for_ready);
  context.set_deadline(std::chrono::system_clock::now() +
                       std::chrono::seconds(wait_for_ready ? 1 : 5));
  grpc::health::v1::HealthCheckRequest request;
  request.set_service(service);
  return stub->Check(&context, request, response);
}

int Health(const std::string& address, const std::string& service) {
  auto channel = visforce::service_kit::CreateClientChannel(address);
  HealthCheckResponse response;
  const grpc::Status s = Check(channel, service, &response);
  if (!s.ok()) {
    std::fprintf(stderr, "%s: %s\n", address.c_str(), s.error_message().c_str());
    return 1;
  }
  std::printf("%s %s\n", address.c_str(),
              HealthCheckResponse::ServingStatus_Name(response.status()).c_str());
  return response.status() == HealthCheckResponse::SERVING ? 0 : 1;
}

int Wait(const std::string& address, double seconds) {
  auto channel = visforce::service_kit::CreateClientChannel(address);
  const auto deadline = std::chrono::steady_clock::now() +
                        std::chrono::duration<double>(seconds);
  std::string last = "no answer";
  while (std::chrono::steady_clock::now() < deadline) {
    HealthCheckResponse response;
    // wait_for_ready rides out connection back-off while the server starts.
    const grpc::Status s = Check(channel, "", &response, true);
    if (s.ok() && response.status() == HealthCheckResponse::SERVING) {
      std::printf("%s SERVING\n", address.c_str());
      return 0;
    }
    last = s.ok() ? HealthCheckResponse::ServingStatus_Name(response.status())
                  : s.error_message();
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  std::fprintf(stderr, "%s: not SERVING after %.1f s (%s)\n", address.c_str(),
               seconds, last.c_str());
  return 1;
}

int Services(const std::string& address) {
  visforce::service_kit::client::ReflectionClient reflection(
      visforce::service_kit::CreateClientChannel(address));
  auto services = reflection.ListServices();
  if (!services.ok()) {
    std::fprintf(stderr, "%s: %s\n", address.c_str(),
                 std::string(services.status().message()).c_str());
    return 1;
  }
  for (const std::string& service : *services) {
    std::printf("%s\n", service.c_str());
    auto methods = reflection.DescribeService(service);
    if (!methods.ok()) {
      std::fprintf(stderr, "  %s\n",
                   std::string(methods.status().message()).c_str());
      return 1;
    }
    for (const std::string& m : *methods) std::printf("  rpc %s\n", m.c_str());
  }
  return 0;
}

// grpcurl's name of a status code: INVALID_ARGUMENT -> InvalidArgument.
std::string CamelCode(grpc::StatusCode code) {
  std::string out;
  bool upper = true;
  for (const char c : std::string(visforce::service_kit::StatusCodeName(code))) {
    if (c == '_') {
      upper = true;
      continue;
    }
    out += upper ? c : static_cast<char>(std::tolower(c));
    upper = false;
  }
  return out == "Ok" ? "OK" : out;
}

// `json_names`: fields by their JSON names (lowerCamelCase: X_base_tool ->
// XBaseTool), as grpcurl prints them; else by their proto names.
std::string ToJson(const google::protobuf::Message& message, bool json_names) {
  google::protobuf::util::JsonPrintOptions print;
  print.add_whitespace = true;
  print.preserve_proto_field_names = !json_names;
  std::string out;
  (void)google::protobuf::util::MessageToJsonString(message, &out, print);
  return out;
}

std::string SliceBytes(grpc::ByteBuffer& buffer) {
  std::vector<grpc::Slice> slices;
  std::string bytes;
  if (buffer.Dump(&slices).ok()) {
    for (const auto& s : slices) {
      bytes.append(reinterpret_cast<const char*>(s.begin()), s.size());
    }
  }
  return bytes;
}

// A server-streaming call: every reply printed as it comes.
grpc::Status StreamCall(const std::shared_ptr<grpc::Channel>& channel,
                        grpc::ClientContext& context, const std::string& path,
                        const std::string& request_bytes,
                        google::protobuf::Message& reply, bool json_names) {
  grpc::GenericStub stub(channel);
  grpc::CompletionQueue cq;
  void* tag;
  bool ok;
  auto call = stub.PrepareCall(&context, path, &cq);
  call->StartCall(reinterpret_cast<void*>(1));
  if (!cq.Next(&tag, &ok) || !ok) {
    grpc::Status status;
    call->Finish(&status, reinterpret_cast<void*>(9));
    cq.Next(&tag, &ok);
    return status;
  }
  grpc::Slice slice(request_bytes);
  grpc::ByteBuffer request(&slice, 1);
  call->Write(request, reinterpret_cast<void*>(2));
  cq.Next(&tag, &ok);
  call->WritesDone(reinterpret_cast<void*>(3));
  cq.Next(&tag, &ok);
  for (;;) {
    grpc::ByteBuffer buffer;
    call->Read(&buffer, reinterpret_cast<void*>(4));
    if (!cq.Next(&tag, &ok) || !ok) break;
    reply.Clear();
    if (!reply.ParseFromString(SliceBytes(buffer))) {
      return grpc::Status(grpc::StatusCode::INTERNAL, "unparsable reply");
    }
    std::printf("%s\n", ToJson(reply, json_names).c_str());
    std::fflush(stdout);
  }
  grpc::Status status;
  call->Finish(&status, reinterpret_cast<void*>(5));
  cq.Next(&tag, &ok);
  cq.Shutdown();
  while (cq.Next(&tag, &ok)) {
  }
  return status;
}

// `grpcurl`: replies printed and a failed RPC reported as grpcurl does (JSON
// names, `Code: InvalidArgument`); else with proto field names and the
// code's proto name.
int Call(const std::string& address, const std::string& full_method,
         const std::string& json, bool grpcurl = false,
         double max_time_s = 60) {
  const size_t slash = full_method.rfind('/');
  if (slash == std::string::npos || slash == 0) {
    std::fprintf(stderr, "method must be pkg.Service/Method, got %s\n",
                 full_method.c_str());
    return 2;
  }
  const std::string service = full_method.substr(0, slash);
  const std::string method_name = full_method.substr(slash + 1);
  auto channel = visforce::service_kit::CreateClientChannel(address);
  visforce::service_kit::client::ReflectionClient reflection(channel);
  auto pool = reflection.FetchPool(service);
  if (!pool.ok()) {
    std::fprintf(stderr, "%s: %s\n", address.c_str(),
                 std::string(pool.status().message()).c_str());
    return 1;
  }
  const auto* service_descriptor = (*pool)->FindServiceByName(service);
  const auto* method = service_descriptor == nullptr
                           ? nullptr
                           : service_descriptor->FindMethodByName(method_name);
  if (method == nullptr) {
    std::fprintf(stderr, "%s: no method %s\n", address.c_str(),
                 full_method.c_str());
    return 1;
  }
  if (method->client_streaming()) {
    std::fprintf(stderr, "%s is a client-streaming RPC; only unary and "
                 "server-streaming ones are supported\n", full_method.c_str());
    return 2;
  }
  google::protobuf::DynamicMessageFactory factory(pool->get());
  std::unique_ptr<google::protobuf::Message> request(
      factory.GetPrototype(method->input_type())->New());
  std::unique_ptr<google::protobuf::Message> reply(
      factory.GetPrototype(method->output_type())->New());
  if (const auto s = google::protobuf::util::JsonStringToMessage(json, request.get());
      !s.ok()) {
    std::fprintf(stderr, "request JSON for %s: %s\n",
                 method->input_type()->full_name().c_str(),
                 s.message().as_string().c_str());
    return 2;
  }
  const std::string bytes = request->SerializeAsString();
  const std::string path = "/" + full_method;
  grpc::ClientContext context;
  context.set_deadline(
      std::chrono::system_clock::now() +
      std::chrono::milliseconds(static_cast<int64_t>(max_time_s * 1e3)));
  grpc::Status status;
  if (method->server_streaming()) {
    status = StreamCall(channel, context, path, bytes, *reply, grpcurl);
  } else {
    grpc::Slice slice(bytes);
    grpc::ByteBuffer request_buffer(&slice, 1), reply_buffer;
    grpc::GenericStub stub(channel);
    std::promise<grpc::Status> done;
    stub.UnaryCall(&context, path, grpc::StubOptions(), &request_buffer,
                   &reply_buffer,
                   [&](grpc::Status s) { done.set_value(std::move(s)); });
    status = done.get_future().get();
    if (status.ok()) {
      if (!reply->ParseFromString(SliceBytes(reply_buffer))) {
        std::fprintf(stderr, "unparsable %s reply\n",
                     method->output_type()->full_name().c_str());
        return 1;
      }
      std::printf("%s\n", ToJson(*reply, grpcurl).c_str());
    }
  }
  if (!status.ok()) {
    std::fprintf(stderr, "ERROR:\n  Code: %s\n  Message: %s\n",
                 grpcurl
                     ? CamelCode(status.error_code()).c_str()
                     : visforce::service_kit::StatusCodeName(status.error_code()),
                 status.error_message().c_str());
    return 1;
  }
  return 0;
}

std::string ReadAll(std::istream& in) {
  std::stringstream buffer;
  buffer << in.rdbuf();
  return buffer.str();
}

// grpcurl's `list [SERVICE]` and `describe SYMBOL`, by reflection.
int GrpcurlList(const std::string& address, const std::string& service) {
  visforce::service_kit::client::ReflectionClient reflection(
      visforce::service_kit::CreateClientChannel(address));
  if (service.empty()) {
    auto services = reflection.ListServices();
    if (!services.ok()) {
      std::fprintf(stderr, "Failed to list services: %s\n",
                   std::string(services.status().message()).c_str());
      return 1;
    }
    for (const std::string& s : *services) std::printf("%s\n", s.c_str());
    return 0;
  }
  auto pool = reflection.FetchPool(service);
  const auto* descriptor =
      pool.ok() ? (*pool)->FindServiceByName(service) : nullptr;
  if (descriptor == nullptr) {
    std::fprintf(stderr, "Failed to list methods for service \"%s\": %s\n",
                 service.c_str(),
                 pool.ok() ? "not found"
                           : std::string(pool.status().message()).c_str());
    return 1;
  }
  for (int i = 0; i < descriptor->method_count(); ++i) {
    std::printf("%s\n", descriptor->method(i)->full_name().c_str());
  }
  return 0;
}

int GrpcurlDescribe(const std::string& address, const std::string& symbol) {
  visforce::service_kit::client::ReflectionClient reflection(
      visforce::service_kit::CreateClientChannel(address));
  auto pool = reflection.FetchPool(symbol);
  if (!pool.ok()) {
    std::fprintf(stderr, "Failed to resolve symbol \"%s\": %s\n",
                 symbol.c_str(), std::string(pool.status().message()).c_str());
    return 1;
  }
  if (const auto* s = (*pool)->FindServiceByName(symbol)) {
    std::printf("%s is a service:\n%s", symbol.c_str(), s->DebugString().c_str());
    return 0;
  }
  if (const auto* m = (*pool)->FindMessageTypeByName(symbol)) {
    std::printf("%s is a message:\n%s", symbol.c_str(), m->DebugString().c_str());
    return 0;
  }
  std::fprintf(stderr, "Symbol not found: %s\n", symbol.c_str());
  return 1;
}

// visforce grpcurl ARGS...: grpcurl's flags -plaintext, -d, -max-time (and
// -format json, the only format) then ADDRESS and list/describe/METHOD.
// METHOD may be pkg.Service/Method or pkg.Service.Method.
// Without -plaintext it speaks TLS, as grpcurl does: -cacert (else the
// system's CAs), -cert/-key for mutual TLS, -insecure to skip checking the
// server's certificate, -servername for the name it must carry.
int Grpcurl(int argc, char** argv) {
  std::string data = "{}";
  double max_time_s = 60;
  bool plaintext = false, insecure = false;
  visforce::service_kit::TlsClientOptions tls_files;
  int i = 2;
  for (; i < argc && argv[i][0] == '-'; ++i) {
    const std::string flag = argv[i];
    if (flag == "-plaintext") {
      plaintext = true;
      continue;
    }
    if (flag == "-insecure") {
      insecure = true;
      continue;
    }
    if ((flag == "-d" || flag == "-max-time" || flag == "-format" ||
         flag == "-cacert" || flag == "-cert" || flag == "-key" ||
         flag == "-servername") &&
        i + 1 < argc) {
      const std::string value = argv[++i];
      if (flag == "-cacert") {
        tls_files.set_ca_file(value);
      } else if (flag == "-cert") {
        tls_files.set_cert_file(value);
      } else if (flag == "-key") {
        tls_files.set_key_file(value);
      } else if (flag == "-servername") {
        tls_files.set_server_name(value);
      } else if (flag == "-d") {
        data = value == "@" ? ReadAll(std::cin) : value;
      } else if (flag == "-max-time") {
        max_time_s = std::atof(value.c_str());
      } else if (value != "json") {
        std::fprintf(stderr, "-format %s: only json is supported\n",
                     value.c_str());
        return 2;
      }
      continue;
    }
    std::fprintf(stderr, "grpcurl flag %s is not supported here (-plaintext, "
                 "-cacert, -cert, -key, -insecure, -servername, -d, "
                 "-max-time, -format json are)\n", flag.c_str());
    return 2;
  }
  if (i >= argc) return Usage();
  if (plaintext && (insecure || !tls_files.ca_file().empty() ||
                    !tls_files.cert_file().empty())) {
    std::fprintf(stderr,
                 "-plaintext cannot be combined with -cacert, -cert, -key or "
                 "-insecure\n");
    return 2;
  }
  if (!plaintext) {
    if (int code = visforce::clients::UseClientTls(
            tls_files, insecure, {"TLS", "-cacert", "-cert", "-key"});
        code != 0) {
      return code;
    }
  }
  const std::string address = argv[i++];
  if (i >= argc) return Usage();
  const std::string verb = argv[i++];
  if (verb == "list") return GrpcurlList(address, i < argc ? argv[i] : "");
  if (verb == "describe" && i < argc) return GrpcurlDescribe(address, argv[i]);
  if (i != argc) return Usage();
  std::string method = verb;
  if (method.find('/') == std::string::npos) {
    const size_t dot = method.rfind('.');
    if (dot != std::string::npos) method[dot] = '/';
  }
  return Call(address, method, data, /*grpcurl=*/true, max_time_s);
}

// The operator's backup and check of a store (calibration, metrology,
// coordinator): exit 0 on success, 1 with one line on failure.
int Store(const std::string& verb, int argc, char** argv) {
  if (verb == "backup" && argc == 5) {
    const absl::Status s = visforce::store::BackupFile(argv[3], argv[4]);
    if (!s.ok()) {
      std::fprintf(stderr, "%s\n", std::string(s.message()).c_str());
      return 1;
    }
    std::printf("backed up %s to %s\n", argv[3], argv[4]);
    return 0;
  }
  if (verb == "check" && argc == 4) {
    const absl::StatusOr<std::string> s = visforce::store::CheckFile(argv[3]);
    if (!s.ok()) {
      std::fprintf(stderr, "%s\n", std::string(s.status().message()).c_str());
      return 1;
    }
    std::printf("%s: %s\n", argv[3], s->c_str());
    return 0;
  }
  return Usage();
}

}  // namespace

int main(int argc, char** argv) {
  if (argc >= 2 && std::string(argv[1]) == "grpcurl") return Grpcurl(argc, argv);
  // Leading TLS options, for every other command.
  visforce::service_kit::TlsClientOptions tls_files;
  int skip = 0;
  while (skip + 1 < argc &&
         visforce::clients::ConsumeTlsFlag(argv[skip + 1], tls_files)) {
    ++skip;
  }
  if (int code = visforce::clients::UseTlsFlags(tls_files); code != 0) {
    return code;
  }
  if (skip > 0) {
    // The command sees its arguments where it expects them.
    argv[skip] = argv[0];
    argv += skip;
    argc -= skip;
  }
  if (argc >= 2 && std::string(argv[1]) == "job") {
    return visforce::clients::JobCommand(argc, argv);
  }
  if (argc < 3) return Usage();
  const std::string command = argv[1];
  const std::string address = argv[2];
  if (command == "store") return Store(argv[2], argc, argv);
  if (command == "health") return Health(address, argc > 3 ? argv[3] : "");
  if (command == "wait") return Wait(address, argc > 3 ? std::atof(argv[3]) : 10);
  if (command == "services" && argc == 3) return Services(address);
  if (command == "call" && (argc == 4 || argc == 5)) {
    std::string json = argc == 5 ? argv[4] : "{}";
    if (!json.empty() && json[0] == '@') {
      std::ifstream in(json.substr(1));
      if (!in) {
        std::fprintf(stderr, "cannot read %s\n", json.substr(1).c_str());
        return 2;
      }
      json = ReadAll(in);
    }
    return Call(address, argv[3], json);
  }
  return Usage();
}
