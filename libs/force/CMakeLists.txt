visforce_library(visforce_force
  SOURCES payload.cc wrench_window.cc
  HEADERS payload.h wrench_window.h
  DEPS visforce_geometry Eigen3::Eigen absl::status absl::statusor
       absl::strings absl::str_format absl::function_ref)

visforce_test(force_test
  SOURCES payload_test.cc wrench_window_test.cc
  DEPS visforce_force)
