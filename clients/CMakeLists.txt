add_executable(visforce visforce_cli.cc)
target_compile_options(visforce PRIVATE ${VISFORCE_WARNINGS})
target_include_directories(visforce PRIVATE ${PROJECT_SOURCE_DIR})
target_link_libraries(visforce PRIVATE visforce_service_kit_client visforce_service_kit
  visforce_store
  visforce_health_proto gRPC::grpc++)
