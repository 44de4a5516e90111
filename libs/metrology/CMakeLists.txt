# The probe's procedures (paper §3.2), pure: pivot coverage, the tip frame
# by frame, dwell detection and the measured point with its uncertainty.
visforce_library(visforce_metrology
  SOURCES pivot_coverage.cc probe_samples.cc dwell.cc point_measurement.cc
  HEADERS pivot_coverage.h probe_samples.h dwell.h point_measurement.h
  DEPS visforce_geometry Eigen3::Eigen absl::status absl::statusor
       absl::strings absl::str_format)

visforce_test(metrology_test
  SOURCES pivot_coverage_test.cc probe_samples_test.cc dwell_test.cc
          point_measurement_test.cc
  DEPS visforce_metrology visforce_calibration)
