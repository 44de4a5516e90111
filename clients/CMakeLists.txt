# The TLS options of the command-line clients (clients/tls_flags.h).
visforce_library(visforce_client_tls_flags
  SOURCES tls_flags.cc
  HEADERS tls_flags.h
  DEPS visforce_service_kit absl::strings)

add_executable(visforce visforce_cli.cc job_commands.cc)
target_compile_options(visforce PRIVATE ${VISFORCE_WARNINGS})
target_include_directories(visforce PRIVATE ${PROJECT_SOURCE_DIR})
target_link_libraries(visforce PRIVATE visforce_client_tls_flags
  visforce_service_kit_client visforce_service_kit
  visforce_store visforce_coordinator visforce_api_proto
  visforce_health_proto gRPC::grpc++)

# The twin's operator (scripts/demo, e2e tests): acts on a job's prompts
# through CellSimService and confirms its operator steps.
visforce_library(visforce_twin_operator
  SOURCES twin_operator.cc
  HEADERS twin_operator.h
  DEPS visforce_api_proto visforce_service_kit gRPC::grpc++ absl::status
       absl::statusor absl::strings)

add_executable(visforce-twin-operator twin_operator_main.cc)
target_compile_options(visforce-twin-operator PRIVATE ${VISFORCE_WARNINGS})
target_link_libraries(visforce-twin-operator PRIVATE visforce_twin_operator
  visforce_client_tls_flags visforce_coordinator visforce_service_kit absl::time)

# The MES's Python client (clients/python/mes_client.py) and its stubs.
add_subdirectory(python)
