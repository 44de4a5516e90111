# Benchmarks and accuracy harnesses (not tests: scripts/bench runs them),
# every one here, built into build/bench/.

# OpenCV (Debian: libopencv-dev, which carries OpenCVConfig.cmake) adds its
# hand-eye solvers as comparison rows; without it the bench still builds.
find_package(OpenCV QUIET COMPONENTS core calib3d)

# Hand-eye accuracy and solve time against the truth (and OpenCV's).
visforce_bench(hand_eye_bench
  SOURCES hand_eye_bench.cc
  DEPS visforce_calibration visforce_geometry Eigen3::Eigen absl::status
       absl::statusor absl::strings absl::str_format)
if(OpenCV_FOUND)
  message(STATUS "hand_eye_bench: OpenCV ${OpenCV_VERSION} rows enabled")
  target_compile_definitions(hand_eye_bench PRIVATE VISFORCE_HAVE_OPENCV=1)
  target_link_libraries(hand_eye_bench PRIVATE opencv_core opencv_calib3d)
else()
  message(STATUS "hand_eye_bench: OpenCV not found, its rows are left out")
endif()

# The twin's physics alone in lockstep, with contact: simulated seconds per
# wall second.
visforce_bench(physics_bench
  SOURCES physics_bench.cc
  DEPS visforce_sim_physics)

# Lockstep speed of the whole twin with motion's RSI control, with contact.
visforce_bench(lockstep_bench
  SOURCES lockstep_bench.cc
  DEPS visforce_sim_lockstep visforce_sim_scenario visforce_motion)

# Regularity of the emulated KUKA controller's RSI telegrams in real time.
visforce_bench(rsi_interval_bench
  SOURCES rsi_interval_bench.cc
  DEPS visforce_sim_wire)

# Memory and time of the largest accepted solver requests (issue 13).
visforce_bench(solver_limits_bench
  SOURCES solver_limits_bench.cc
  DEPS visforce_calibration visforce_registration visforce_geometry
       Eigen3::Eigen absl::status absl::statusor)

# Time and memory of the largest bounded requests: DefineRigidBody and a
# List page (issue 13).
visforce_bench(request_limits_bench
  SOURCES request_limits_bench.cc
  DEPS visforce_tracking_service visforce_calibration_store
       visforce_geometry_proto gRPC::grpc++ absl::strings)

# Monte-Carlo insertion on the lockstep twin (issue 9 §5): seated share,
# time to seat, peak contact wrench.
visforce_bench(insertion_bench
  SOURCES insertion_bench.cc
  DEPS visforce_sim_insertion_trial visforce_sim_scenario visforce_geometry
       visforce_kinematics absl::str_format Threads::Threads)

# Per-call cost of TLS and of the client-certificate check (issue 12).
visforce_bench(tls_bench
  SOURCES tls_bench.cc
  DEPS visforce_service_kit visforce_service_kit_client visforce_api_proto
       gRPC::grpc++)
