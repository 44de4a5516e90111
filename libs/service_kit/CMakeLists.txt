visforce_proto_library(visforce_server_options_proto
  PROTOS libs/service_kit/server_options.proto
  IMPORT_DIRS ${PROJECT_SOURCE_DIR})

# What needs no gRPC: options files and addresses, the host clock. The
# twin's real-time core uses these without linking gRPC.
visforce_library(visforce_service_kit_core
  SOURCES config.cc request_limits.cc
  HEADERS clock.h config.h request_limits.h
  DEPS protobuf::libprotobuf absl::status absl::statusor absl::strings
       absl::str_format)

visforce_library(visforce_service_kit
  SOURCES authorization.cc health_service.cc metrics.cc rpc_interceptor.cc
          service_host.cc service_main.cc status.cc transport_security.cc
  HEADERS authorization.h grpc_client_env.h health_service.h metrics.h
          rpc_interceptor.h wait_for_update.h
          service_host.h service_main.h status.h transport_security.h
  DEPS visforce_service_kit_core visforce_server_options_proto
       visforce_health_proto
       gRPC::grpc++ gRPC::grpc++_reflection
       prometheus-cpp::core prometheus-cpp::pull
       spdlog::spdlog absl::status absl::statusor absl::strings
       absl::synchronization absl::time absl::flat_hash_map absl::flags
       absl::flags_parse absl::flags_usage OpenSSL::SSL OpenSSL::Crypto
       Threads::Threads)

# SampleTime stamping of device samples (needs the API's common.proto).
visforce_library(visforce_sample_time
  SOURCES sample_time.cc
  HEADERS sample_time.h
  DEPS visforce_api_proto_messages absl::time)

# Test support: our own reflection client and an HTTP GET for /metrics.
visforce_library(visforce_service_kit_client
  SOURCES client/reflection_client.cc client/http_get.cc
          client/dev_certificates.cc
  HEADERS client/reflection_client.h client/http_get.h client/captured_log.h
          client/dev_certificates.h
  DEPS visforce_testing_reflection_proto gRPC::grpc++ absl::status
       absl::statusor absl::strings spdlog::spdlog)
# scripts/dev-ca, for MakeDevCertificates.
target_compile_definitions(visforce_service_kit_client PRIVATE
  VISFORCE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

visforce_test(service_kit_test
  SOURCES config_test.cc status_test.cc service_host_test.cc
          sample_time_test.cc request_limits_test.cc
          authorization_test.cc transport_security_test.cc
  DEPS visforce_service_kit visforce_service_kit_client visforce_api_proto
       visforce_sample_time)
