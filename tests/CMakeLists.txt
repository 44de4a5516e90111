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
  visforce visforce-twin-operator)

# The binaries as processes against the cell twin (configs, waits, metrics).
visforce_library(visforce_tests_twin_processes
  SOURCES twin_processes.cc
  HEADERS twin_processes.h
  DEPS visforce_tests_subprocess visforce_service_kit_client
       visforce_service_kit visforce_api_proto gRPC::grpc++ GTest::gtest
       absl::strings)
target_compile_definitions(visforce_tests_twin_processes PRIVATE
  VISFORCE_BIN_DIR="${CMAKE_BINARY_DIR}/bin"
  VISFORCE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

visforce_test(twin_round_trip_test
  SOURCES twin_round_trip_test.cc
  DEPS visforce_tests_twin_processes visforce_service_kit_client
       visforce_geometry_proto visforce_api_proto
       gRPC::grpc++ absl::strings
  LABELS e2e
  RUN_SERIAL)
add_dependencies(twin_round_trip_test
  visforce-cellsim visforce-tracking visforce-sensor visforce-motion)

# The probe procedure through the processes: cellsim, tracking,
# calibration, metrology and planning.
visforce_test(metrology_twin_test
  SOURCES metrology_twin_test.cc
  DEPS visforce_tests_twin_processes visforce_geometry_proto
       visforce_api_proto gRPC::grpc++ absl::strings absl::str_format
  LABELS e2e
  RUN_SERIAL)
add_dependencies(metrology_twin_test
  visforce-cellsim visforce-tracking visforce-calibration visforce-metrology
  visforce-planning)

# README's grpcurl / CLI examples against the API (no processes).
visforce_test(readme_examples_test
  SOURCES readme_examples_test.cc
  DEPS visforce_api_proto visforce_health_proto absl::strings)
target_compile_definitions(readme_examples_test PRIVATE
  VISFORCE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

# A real Prometheus (Debian's) scraping the suite on the twin with the
# shipped scrape config, alerts and Grafana dashboard (deploy/).
visforce_test(prometheus_e2e_test
  SOURCES prometheus_e2e_test.cc
  DEPS visforce_tests_twin_processes visforce_service_kit_client
       visforce_health_proto protobuf::libprotobuf gRPC::grpc++ absl::strings absl::str_format
  LABELS e2e
  RUN_SERIAL)
target_compile_definitions(prometheus_e2e_test PRIVATE
  VISFORCE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(prometheus_e2e_test
  visforce-cellsim visforce-tracking visforce-sensor visforce-motion
  visforce-calibration visforce-metrology visforce-planning
  visforce-coordinator)

# Issue 12's security against the binaries: TLS, client certificates and
# the shipped authorization on cellsim and motion; hostile clients refused,
# the twin's robot unmoved, the coordinator moves it.
visforce_test(security_twin_test
  SOURCES security_twin_test.cc
  DEPS visforce_tests_twin_processes visforce_service_kit_client
       visforce_service_kit visforce_api_proto gRPC::grpc++ absl::strings
  LABELS e2e
  RUN_SERIAL)
target_compile_definitions(security_twin_test PRIVATE
  VISFORCE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(security_twin_test visforce-cellsim visforce-motion)

# The deployment without a Docker engine: promtool, docker-compose config,
# the compose file against the tree, every cell/twin config starting its
# binary, and the Dockerfile's runtime packages (deploy/). Debian's python3
# (python3-yaml comes with docker-compose).
find_program(VISFORCE_DEBIAN_PYTHON3 python3 PATHS /usr/bin NO_DEFAULT_PATH)
add_test(NAME deploy_test
  COMMAND ${VISFORCE_DEBIAN_PYTHON3} -W ignore
          ${CMAKE_CURRENT_SOURCE_DIR}/deploy_test.py ${PROJECT_SOURCE_DIR}
          ${CMAKE_BINARY_DIR}/bin)
set_tests_properties(deploy_test PROPERTIES LABELS e2e TIMEOUT 300)

# The grpcurl procedure scripts (clients/procedures/) against the twin, with
# GRPCURL = the CLI's grpcurl-compatible mode.
visforce_test(procedures_e2e_test
  SOURCES procedures_e2e_test.cc
  DEPS visforce_tests_twin_processes visforce_geometry_proto visforce_api_proto
       gRPC::grpc++ absl::strings
  LABELS e2e
  RUN_SERIAL)
target_compile_definitions(procedures_e2e_test PRIVATE
  VISFORCE_BIN_DIR="${CMAKE_BINARY_DIR}/bin"
  VISFORCE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(procedures_e2e_test
  visforce-cellsim visforce-tracking visforce-calibration visforce-metrology
  visforce-planning visforce-sensor visforce-motion visforce-coordinator
  visforce)

# The calibration store across process deaths (damaged file, kill -9 and a
# lost -wal).
visforce_test(store_e2e_test
  SOURCES store_e2e_test.cc
  DEPS visforce_tests_twin_processes visforce_geometry_proto
       visforce_api_proto gRPC::grpc++ absl::strings
  LABELS e2e)
target_compile_definitions(store_e2e_test PRIVATE
  VISFORCE_BIN_DIR="${CMAKE_BINARY_DIR}/bin")
add_dependencies(store_e2e_test visforce-calibration)

# The assembly job through every process on the twin, with the twin's
# operator (clients/twin_operator.h).
visforce_test(coordinator_twin_test
  SOURCES coordinator_twin_test.cc
  DEPS visforce_tests_twin_processes visforce_twin_operator
       visforce_coordinator visforce_job_store visforce_service_options_proto
       visforce_geometry_proto visforce_api_proto
       gRPC::grpc++ absl::strings absl::time
  LABELS e2e
  RUN_SERIAL)
add_dependencies(coordinator_twin_test
  visforce-cellsim visforce-tracking visforce-calibration visforce-metrology
  visforce-planning visforce-motion visforce-coordinator)

# The job report in headless Chromium (Debian's chromium): the DOM's SVG
# curves, no console messages, a screenshot kept in build/test-artifacts/.
visforce_library(visforce_tests_browser
  SOURCES browser.cc
  HEADERS browser.h
  DEPS visforce_tests_subprocess absl::status absl::statusor absl::strings)

visforce_test(job_report_browser_test
  SOURCES job_report_browser_test.cc
  DEPS visforce_tests_browser visforce_coordinator visforce_sim_insertion_trial
       visforce_sim_scenario visforce_motion absl::strings absl::str_format
  LABELS e2e)
target_compile_definitions(job_report_browser_test PRIVATE
  VISFORCE_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
  VISFORCE_ARTIFACT_DIR="${CMAKE_BINARY_DIR}/test-artifacts")

# The MES's Python client against the twin (needs the generated stubs).
visforce_test(mes_client_twin_test
  SOURCES mes_client_twin_test.cc
  DEPS visforce_tests_twin_processes visforce_tests_browser visforce_coordinator
       visforce_api_proto gRPC::grpc++ absl::strings
  LABELS e2e
  RUN_SERIAL)
target_compile_definitions(mes_client_twin_test PRIVATE
  VISFORCE_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
  VISFORCE_PYTHON_STUBS_DIR="${CMAKE_BINARY_DIR}/clients/python"
  VISFORCE_ARTIFACT_DIR="${CMAKE_BINARY_DIR}/test-artifacts")
add_dependencies(mes_client_twin_test visforce_python_stubs
  visforce-cellsim visforce-tracking visforce-calibration visforce-metrology
  visforce-planning visforce-motion visforce-coordinator)
