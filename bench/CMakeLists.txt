# Benchmarks and accuracy harnesses (not tests: run them by hand).

# OpenCV (Debian: libopencv-dev, which carries OpenCVConfig.cmake) adds its
# hand-eye solvers as comparison rows; without it the bench still builds.
find_package(OpenCV QUIET COMPONENTS core calib3d)

add_executable(hand_eye_bench hand_eye_bench.cc)
target_include_directories(hand_eye_bench PRIVATE ${PROJECT_SOURCE_DIR})
target_compile_options(hand_eye_bench PRIVATE ${VISFORCE_WARNINGS})
target_link_libraries(hand_eye_bench PRIVATE visforce_calibration
  visforce_geometry Eigen3::Eigen absl::status absl::statusor absl::strings
  absl::str_format)
if(OpenCV_FOUND)
  message(STATUS "hand_eye_bench: OpenCV ${OpenCV_VERSION} rows enabled")
  target_compile_definitions(hand_eye_bench PRIVATE VISFORCE_HAVE_OPENCV=1)
  target_link_libraries(hand_eye_bench PRIVATE opencv_core opencv_calib3d)
else()
  message(STATUS "hand_eye_bench: OpenCV not found, its rows are left out")
endif()

# Memory and time of the largest accepted solver requests (issue 13).
add_executable(solver_limits_bench solver_limits_bench.cc)
target_include_directories(solver_limits_bench PRIVATE ${PROJECT_SOURCE_DIR})
target_compile_options(solver_limits_bench PRIVATE ${VISFORCE_WARNINGS})
target_link_libraries(solver_limits_bench PRIVATE visforce_calibration
  visforce_registration visforce_geometry Eigen3::Eigen absl::status
  absl::statusor)
