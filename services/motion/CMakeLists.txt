visforce_library(visforce_motion_service
  SOURCES device_streams.cc motion_service.cc
  HEADERS device_streams.h motion_service.h
  DEPS visforce_service_options_proto visforce_api_proto visforce_service_kit
       visforce_motion visforce_drivers_rsi visforce_drivers_rsi_kuka_frame
       visforce_geometry_proto visforce_sample_time)

add_executable(visforce-motion main.cc)
target_compile_options(visforce-motion PRIVATE ${VISFORCE_WARNINGS})
target_link_libraries(visforce-motion PRIVATE visforce_motion_service)

visforce_test(motion_service_test
  SOURCES motion_service_test.cc
  DEPS visforce_motion_service visforce_sim_wire visforce_sim_scenario
       visforce_service_kit_client)
target_compile_definitions(motion_service_test PRIVATE
  VISFORCE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
