# What more than one service needs and that talks gRPC (so not libs/): the
# robot tool from its owner, visforce-motion.
visforce_library(visforce_tool_source
  SOURCES tool_source.cc
  HEADERS tool_source.h
  DEPS visforce_api_proto visforce_service_kit visforce_geometry_proto
       visforce_geometry absl::status absl::statusor absl::strings
       absl::str_format absl::time)
