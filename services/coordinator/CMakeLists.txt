# visforce-coordinator: the assembly job (libs/coordinator) run on the other
# services, with its SQLite job store.
visforce_library(visforce_job_store
  SOURCES job_store.cc
  HEADERS job_store.h
  DEPS visforce_coordinator visforce_api_proto_messages visforce_store
       SQLite::SQLite3 absl::status absl::statusor absl::strings
       absl::synchronization absl::time)

visforce_library(visforce_coordinator_service
  SOURCES coordinator_service.cc job_runner.cc cell_services.cc job_reports.cc
  HEADERS coordinator_service.h job_runner.h cell_services.h job_reports.h
  DEPS visforce_job_store visforce_coordinator visforce_service_options_proto
       visforce_api_proto visforce_service_kit visforce_geometry_proto
       gRPC::grpc++ spdlog::spdlog absl::synchronization absl::time)

add_executable(visforce-coordinator main.cc)
target_compile_options(visforce-coordinator PRIVATE ${VISFORCE_WARNINGS})
target_link_libraries(visforce-coordinator PRIVATE visforce_coordinator_service)

visforce_test(job_store_test
  SOURCES job_store_test.cc
  DEPS visforce_job_store)

# The service and its worker against an in-process fake of the other
# services (CellServices), over gRPC on port 0.
visforce_test(coordinator_service_test
  SOURCES coordinator_service_test.cc
  DEPS visforce_coordinator_service visforce_service_kit_client gRPC::grpc++)

visforce_test(cell_services_test
  SOURCES cell_services_test.cc
  DEPS visforce_coordinator_service)
