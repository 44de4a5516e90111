# visforce-coordinator: the assembly job (libs/coordinator) run on the other
# services, with its SQLite job store.
visforce_library(visforce_job_store
  SOURCES job_store.cc
  HEADERS job_store.h
  DEPS visforce_coordinator visforce_api_proto_messages visforce_store
       SQLite::SQLite3 absl::status absl::statusor absl::strings
       absl::synchronization absl::time)

visforce_library(visforce_coordinator_service
  SOURCES coordinator_service.cc
  HEADERS coordinator_service.h
  DEPS visforce_service_options_proto visforce_api_proto visforce_service_kit)

add_executable(visforce-coordinator main.cc)
target_compile_options(visforce-coordinator PRIVATE ${VISFORCE_WARNINGS})
target_link_libraries(visforce-coordinator PRIVATE visforce_coordinator_service)

visforce_test(job_store_test
  SOURCES job_store_test.cc
  DEPS visforce_job_store)
