# visforce-calibration: hand-eye / pivot solvers behind gRPC, and the SQLite
# store of calibration records.
visforce_library(visforce_calibration_store
  SOURCES calibration_store.cc
  HEADERS calibration_store.h
  DEPS visforce_api_proto visforce_store visforce_service_kit_core SQLite::SQLite3
       absl::status absl::statusor
       absl::strings absl::str_format absl::synchronization absl::time)

visforce_library(visforce_calibration_service
  SOURCES calibration_service.cc
  HEADERS calibration_service.h
  DEPS visforce_calibration_store visforce_tool_source
       visforce_service_options_proto
       visforce_api_proto visforce_service_kit visforce_calibration
       visforce_kinematics visforce_geometry_proto visforce_geometry)

add_executable(visforce-calibration main.cc)
target_compile_options(visforce-calibration PRIVATE ${VISFORCE_WARNINGS})
target_link_libraries(visforce-calibration PRIVATE visforce_calibration_service)

visforce_test(calibration_service_test
  SOURCES calibration_store_test.cc calibration_service_test.cc
  DEPS visforce_calibration_service visforce_service_kit_client
       SQLite::SQLite3 gRPC::grpc++)
