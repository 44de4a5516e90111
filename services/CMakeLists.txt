# Options messages of every service binary, one library (the cell twin's
# are sim/'s).
visforce_proto_library(visforce_service_options_proto
  PROTOS services/tracking/tracking_options.proto
         services/sensor/sensor_options.proto
         services/calibration/calibration_options.proto
         services/metrology/metrology_options.proto
         services/planning/planning_options.proto
         services/motion/motion_options.proto
         services/coordinator/coordinator_options.proto
  IMPORT_DIRS ${PROJECT_SOURCE_DIR} ${PROJECT_SOURCE_DIR}/protos
  DEPS visforce_server_options_proto visforce_api_proto)

add_subdirectory(common)
add_subdirectory(tracking)
add_subdirectory(sensor)
add_subdirectory(calibration)
add_subdirectory(metrology)
add_subdirectory(planning)
add_subdirectory(motion)
add_subdirectory(coordinator)
