visforce_library(visforce_planning_service
  SOURCES planning_service.cc hand_eye_source.cc
  HEADERS planning_service.h hand_eye_source.h
  DEPS visforce_tool_source visforce_service_options_proto visforce_api_proto visforce_service_kit
       visforce_registration visforce_kinematics visforce_trajectory
       visforce_geometry_proto absl::time)

add_executable(visforce-planning main.cc)
target_compile_options(visforce-planning PRIVATE ${VISFORCE_WARNINGS})
target_link_libraries(visforce-planning PRIVATE visforce_planning_service)

visforce_test(planning_service_test
  SOURCES planning_service_test.cc
  DEPS visforce_planning_service gRPC::grpc++)
