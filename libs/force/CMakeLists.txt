visforce_library(visforce_force
  SOURCES payload.cc
  HEADERS payload.h
  DEPS visforce_geometry Eigen3::Eigen absl::status absl::statusor
       absl::strings absl::str_format)

visforce_test(force_test
  SOURCES payload_test.cc
  DEPS visforce_force)
