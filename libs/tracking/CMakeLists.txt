visforce_library(visforce_tracking
  SOURCES pose_window.cc link_monitor.cc
  HEADERS pose_window.h link_monitor.h
  DEPS visforce_geometry Eigen3::Eigen absl::function_ref absl::status
       absl::statusor
       absl::strings absl::str_format)

visforce_test(tracking_test
  SOURCES pose_window_test.cc link_monitor_test.cc
  DEPS visforce_tracking)
