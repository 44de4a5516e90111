visforce_library(visforce_sensor_service
  SOURCES sensor_service.cc
  HEADERS sensor_service.h
  DEPS visforce_service_options_proto visforce_api_proto visforce_service_kit
       visforce_force visforce_drivers_netft visforce_geometry_proto
       visforce_sample_time)

add_executable(visforce-sensor main.cc)
target_compile_options(visforce-sensor PRIVATE ${VISFORCE_WARNINGS})
target_link_libraries(visforce-sensor PRIVATE visforce_sensor_service)

visforce_test(sensor_service_test
  SOURCES sensor_service_test.cc
  DEPS visforce_sensor_service visforce_service_kit_client)
