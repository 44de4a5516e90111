# visforce-metrology: the probe procedures (libs/metrology) on tracking's
# pose stream, calibration's tip records and solver, and the SQLite store of
# point sets.
visforce_library(visforce_point_set_store
  SOURCES point_set_store.cc
  HEADERS point_set_store.h
  DEPS visforce_api_proto visforce_store SQLite::SQLite3 absl::status
       absl::statusor absl::strings absl::synchronization absl::time)

visforce_library(visforce_metrology_service
  SOURCES metrology_service.cc remote_services.cc
  HEADERS metrology_service.h remote_services.h
  DEPS visforce_point_set_store visforce_service_options_proto
       visforce_api_proto visforce_service_kit visforce_metrology
       visforce_geometry_proto gRPC::grpc++ absl::synchronization absl::time)

add_executable(visforce-metrology main.cc)
target_compile_options(visforce-metrology PRIVATE ${VISFORCE_WARNINGS})
target_link_libraries(visforce-metrology PRIVATE visforce_metrology_service)

# In-process against a scripted tracking and the real calibration service.
visforce_test(metrology_service_test
  SOURCES metrology_service_test.cc point_set_store_test.cc
  DEPS visforce_metrology_service visforce_calibration_service
       visforce_service_kit_client SQLite::SQLite3 gRPC::grpc++)

# The probe procedures on the twin's tracker model and operator, over seeds.
visforce_test(probe_accuracy_test
  SOURCES probe_accuracy_test.cc
  DEPS visforce_metrology visforce_calibration visforce_sim_physics
       visforce_sim_devices visforce_sim_probe_motion visforce_sim_scenario)
target_compile_definitions(probe_accuracy_test PRIVATE
  VISFORCE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
