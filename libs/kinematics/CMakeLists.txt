# KUKA KR 210 R2700 kinematics: FK, all-solution IK, reachability, Jacobian.
visforce_library(visforce_kinematics
  SOURCES kr210.cc
  HEADERS kr210.h
  DEPS visforce_geometry Eigen3::Eigen absl::status absl::statusor
       absl::strings)

visforce_test(kinematics_test
  SOURCES kr210_test.cc
  DEPS visforce_kinematics)
