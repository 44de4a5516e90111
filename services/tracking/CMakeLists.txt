visforce_library(visforce_tracking_service
  SOURCES tracking_service.cc
  HEADERS tracking_service.h
  DEPS visforce_service_options_proto visforce_api_proto visforce_service_kit
       visforce_tracking visforce_drivers_natnet visforce_geometry_proto
       visforce_sample_time)

add_executable(visforce-tracking main.cc)
target_compile_options(visforce-tracking PRIVATE ${VISFORCE_WARNINGS})
target_link_libraries(visforce-tracking PRIVATE visforce_tracking_service)

visforce_test(tracking_service_test
  SOURCES tracking_service_test.cc
  DEPS visforce_tracking_service visforce_service_kit_client)
