# End-to-end tests: the service binaries as real processes.
visforce_library(visforce_tests_subprocess
  SOURCES subprocess.cc
  HEADERS subprocess.h
  DEPS absl::status absl::statusor absl::strings absl::time)

visforce_test(services_e2e_test
  SOURCES services_e2e_test.cc
  DEPS visforce_tests_subprocess visforce_service_kit_client visforce_service_kit
       visforce_health_proto gRPC::grpc++ absl::strings
  LABELS e2e)
target_compile_definitions(services_e2e_test PRIVATE
  VISFORCE_BIN_DIR="${CMAKE_BINARY_DIR}/bin"
  VISFORCE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(services_e2e_test
  visforce-tracking visforce-sensor visforce-calibration visforce-metrology
  visforce-planning visforce-motion visforce-coordinator visforce-cellsim
  visforce)

# The binaries as processes against the cell twin (configs, waits, metrics).
visforce_library(visforce_tests_twin_processes
  SOURCES twin_processes.cc
  HEADERS twin_processes.h
  DEPS visforce_tests_subprocess visforce_service_kit_client
       visforce_api_proto gRPC::grpc++ GTest::gtest absl::strings)
target_compile_definitions(visforce_tests_twin_processes PRIVATE
  VISFORCE_BIN_DIR="${CMAKE_BINARY_DIR}/bin"
  VISFORCE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

visforce_test(twin_round_trip_test
  SOURCES twin_round_trip_test.cc
  DEPS visforce_tests_twin_processes visforce_service_kit_client
       visforce_geometry_proto visforce_api_proto
       gRPC::grpc++ absl::strings
  LABELS e2e)
add_dependencies(twin_round_trip_test
  visforce-cellsim visforce-tracking visforce-sensor visforce-motion)

# The probe procedure through the processes: cellsim, tracking,
# calibration, metrology and planning.
visforce_test(metrology_twin_test
  SOURCES metrology_twin_test.cc
  DEPS visforce_tests_twin_processes visforce_geometry_proto
       visforce_api_proto gRPC::grpc++ absl::strings absl::str_format
  LABELS e2e)
add_dependencies(metrology_twin_test
  visforce-cellsim visforce-tracking visforce-calibration visforce-metrology
  visforce-planning)

# README's grpcurl / CLI examples against the API (no processes).
visforce_test(readme_examples_test
  SOURCES readme_examples_test.cc
  DEPS visforce_api_proto visforce_health_proto absl::strings)
target_compile_definitions(readme_examples_test PRIVATE
  VISFORCE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
