visforce_library(visforce_geometry
  SOURCES rotation.cc transform.cc kuka.cc average.cc statistics.cc
  HEADERS rotation.h transform.h kuka.h average.h spatial.h statistics.h
  DEPS Eigen3::Eigen absl::status absl::statusor absl::strings)

visforce_test(geometry_test
  SOURCES rotation_test.cc transform_test.cc kuka_test.cc average_test.cc
          statistics_test.cc
  DEPS visforce_geometry)

# proto <-> Eigen for the geometry types, the one place for these conversions.
visforce_library(visforce_geometry_proto
  SOURCES proto_conversions.cc
  HEADERS proto_conversions.h
  DEPS visforce_geometry visforce_api_proto_messages)

visforce_test(geometry_proto_test
  SOURCES proto_conversions_test.cc
  DEPS visforce_geometry_proto)
