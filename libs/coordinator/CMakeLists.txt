# The assembly job as a pure state machine, the go/no-go before contact and
# the job report (no gRPC: the coordinator service drives them).
visforce_library(visforce_coordinator
  SOURCES job_machine.cc go_no_go.cc job_report.cc insert_setup.cc
  HEADERS job_machine.h go_no_go.h job_report.h insert_setup.h
  DEPS visforce_geometry visforce_api_proto_messages Eigen3::Eigen
       absl::status absl::statusor absl::strings absl::str_format absl::time)

visforce_test(coordinator_lib_test
  SOURCES job_machine_test.cc go_no_go_test.cc job_report_test.cc
          insert_setup_test.cc
  DEPS visforce_coordinator)
