visforce_library(visforce_metrology_service
  SOURCES metrology_service.cc
  HEADERS metrology_service.h
  DEPS visforce_service_options_proto visforce_api_proto visforce_service_kit)

add_executable(visforce-metrology main.cc)
target_compile_options(visforce-metrology PRIVATE ${VISFORCE_WARNINGS})
target_link_libraries(visforce-metrology PRIVATE visforce_metrology_service)

# The probe procedures on the twin's tracker model and operator, over seeds.
visforce_test(probe_accuracy_test
  SOURCES probe_accuracy_test.cc
  DEPS visforce_metrology visforce_calibration visforce_sim_physics
       visforce_sim_devices visforce_sim_probe_motion visforce_sim_scenario)
target_compile_definitions(probe_accuracy_test PRIVATE
  VISFORCE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
